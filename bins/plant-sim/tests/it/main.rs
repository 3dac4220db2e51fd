//! The integration tests of this crate, linked as one test binary (one link instead of
//! 3; nextest still runs every test in its own process). Each module was one
//! test file; a new test file goes here as a module.
//!
//! The counting allocator counts each thread's own allocations, so the
//! allocation tests are not disturbed by the other tests in this binary.

#[global_allocator]
static A: handarm_testkit::CountingAlloc = handarm_testkit::CountingAlloc;

mod check;
mod common;
mod no_alloc;
mod plant;
mod process;
mod scene_bounds;
