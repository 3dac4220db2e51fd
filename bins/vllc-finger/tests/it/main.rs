//! The integration tests of this crate, linked as one test binary (one link instead of
//! 8; nextest still runs every test in its own process). Each module was one
//! test file; a new test file goes here as a module.
//!
//! The counting allocator counts each thread's own allocations, so the
//! allocation tests are not disturbed by the other tests in this binary.

#[global_allocator]
static A: handarm_testkit::CountingAlloc = handarm_testkit::CountingAlloc;

mod common;

mod alloc;
mod check;
mod configs;
mod dynamixel;
mod joint_sensors;
mod limits;
mod lockstep;
mod plant_loop;
mod process;
