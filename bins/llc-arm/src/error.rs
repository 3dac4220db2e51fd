//! The one error enum of the llc-arm crate.

/// Everything that stops llc-arm from starting or running. Cycle-level faults (stale or
/// invalid inputs, a failing law) never end up here: they latch SAFE instead.
#[derive(Debug, thiserror::Error)]
pub enum LlcArmError {
    /// The robot description (URDF + tendon TOML) cannot be loaded.
    #[error("robot description")]
    Model(#[from] handarm_model::ModelError),
    /// The arm law rejects its configuration (gains, damping, tool offset, limits).
    #[error("arm LLC set-up")]
    Control(#[from] handarm_control::ControlError),
    /// The runtime failed: the `--config` file (cannot be read, decoded, or has a value out
    /// of range), the domain, the ports, the executor.
    #[error(transparent)]
    Runtime(#[from] handarm_runtime::RuntimeError),
}
