//! The one error enum of the llc-arm crate.

use handarm_runtime::llc::ConfigError;

/// Everything that stops llc-arm from starting or running. Cycle-level faults (stale or
/// invalid inputs, a failing law) never end up here: they latch SAFE instead.
#[derive(Debug, thiserror::Error)]
pub enum LlcArmError {
    /// The `--config` file cannot be read, decoded, or has a value out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The robot description (URDF + tendon TOML) cannot be loaded.
    #[error("robot description")]
    Model(#[from] handarm_model::ModelError),
    /// The arm law rejects its configuration (gains, damping, tool offset, limits).
    #[error("arm LLC set-up")]
    Control(#[from] handarm_control::ControlError),
    /// The runtime failed (domain, ports, executor).
    #[error("runtime")]
    Runtime(#[from] handarm_runtime::RuntimeError),
}
