//! The integration tests of this crate, linked as one test binary (one link instead of
//! 5; nextest still runs every test in its own process). Each module was one
//! test file; a new test file goes here as a module.

mod arm_reach;
mod common;
mod grasp_force;
mod process_cycle;
mod reachability;
mod sequencer_loop;
mod task_bounds;
mod task_file;
