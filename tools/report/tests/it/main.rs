//! The report tool's integration tests: one binary, one module per concern.

mod common;
mod crc;
mod motion;
mod report;
