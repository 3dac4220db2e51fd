//! Placeholder replaced below once the full plant exists.
fn main() {}
