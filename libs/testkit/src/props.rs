//! Property-test set-up shared by the controllers' tests: a fixed-seed proptest
//! configuration, postures within a chain's joint limits, the shipped robot parsed once.

use handarm_model::{HandArm, JointLimit};
use nalgebra::SVector;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};

/// 256 cases from the fixed `seed` and nothing persisted: a failure reproduces on every
/// machine.
pub fn config(seed: u64) -> Config {
    Config {
        cases: 256,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(seed),
        ..Config::default()
    }
}

/// A fraction of a joint's range, often within a few mrad of either limit (where the
/// position guard matters).
pub fn fraction() -> impl Strategy<Value = f64> {
    prop_oneof![0.0..=1.0f64, 0.0..0.003f64, 0.997..=1.0f64]
}

/// The point of [lower, upper] of each joint at the fractions `f` (0 the lower limit, 1 the
/// upper; outside [0, 1] is past a limit).
pub fn within<const N: usize>(limits: &[JointLimit; N], f: &[f64]) -> SVector<f64, N> {
    SVector::from_fn(|i, _| limits[i].lower + f[i] * (limits[i].upper - limits[i].lower))
}

/// The shipped robot, parsed once for all cases.
pub fn shipped() -> &'static HandArm {
    static MODEL: std::sync::OnceLock<HandArm> = std::sync::OnceLock::new();
    MODEL.get_or_init(|| HandArm::load_shipped().unwrap())
}
