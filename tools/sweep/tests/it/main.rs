//! The sweep's integration tests: one binary, one module per part.

mod classify;
mod common;
mod config;
mod edit;
mod end_to_end;
mod expand;
mod expect;
mod interrupt;
mod map;
mod outputs;
