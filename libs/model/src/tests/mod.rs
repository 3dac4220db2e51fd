//! Unit tests (shared helpers here).

use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

mod cli;
mod description;
mod dynamics;
mod kinematics;
mod mass_properties;
mod validation;

/// A seeded runner that writes nothing into the tree.
pub(crate) fn runner(cases: u32) -> TestRunner {
    let cfg = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(cfg, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]))
}
