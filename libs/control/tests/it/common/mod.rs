//! Helpers shared by the control-law tests (seeded proptest, random rotations, and the
//! [`fixtures`] the benches share).
#![allow(dead_code)]

pub(crate) mod fixtures;

use nalgebra::{Rotation3, Unit, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};

/// A deterministic proptest configuration: fixed ChaCha seed, nothing written to the tree.
pub(crate) fn config(cases: u32, seed: u64) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(seed),
        ..Config::default()
    }
}

/// A vector with components in [-m, m].
pub(crate) fn vec3(m: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-m..m, -m..m, -m..m).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// A unit axis, roughly uniform on the sphere.
pub(crate) fn axis() -> impl Strategy<Value = Unit<Vector3<f64>>> {
    vec3(1.0)
        .prop_filter("axis too short", |v| v.norm() > 0.1)
        .prop_map(Unit::new_normalize)
}

/// A random rotation (axis-angle with angle in [0, pi]).
pub(crate) fn rotation() -> impl Strategy<Value = Rotation3<f64>> {
    (axis(), 0.0..std::f64::consts::PI).prop_map(|(a, t)| Rotation3::from_axis_angle(&a, t))
}
