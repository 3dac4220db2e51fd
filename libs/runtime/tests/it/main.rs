//! The integration tests of this crate, linked as one test binary (one link instead of
//! 2; nextest still runs every test in its own process). Each module was one
//! test file; a new test file goes here as a module.

mod common;
mod lockstep;
mod ports;
mod processes;
