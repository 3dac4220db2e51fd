//! Criterion benches of the per-cycle cost of the MLC and LLC laws (being written).
fn main() {}
