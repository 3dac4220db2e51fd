//! The one error enum of the llc-finger crate.

/// Everything that stops llc-finger from starting or running. Cycle-level faults (stale or
/// invalid inputs, a failing law) never end up here: they latch SAFE instead.
#[derive(Debug, thiserror::Error)]
pub enum LlcFingerError {
    /// `--finger` names no finger of the robot description.
    #[error("finger index {finger} out of range (the hand has {fingers} fingers)")]
    Finger {
        /// The index given.
        finger: usize,
        /// Fingers of the hand.
        fingers: usize,
    },
    /// The robot description (URDF + tendon TOML) cannot be loaded.
    #[error("robot description")]
    Model(#[from] handarm_model::ModelError),
    /// The finger law rejects its configuration (gains, damping, joint limits).
    #[error("finger LLC set-up")]
    Control(#[from] handarm_control::ControlError),
    /// The runtime failed: the `--config` file (cannot be read, decoded, or has a value out
    /// of range), the domain, the ports, the executor.
    #[error(transparent)]
    Runtime(#[from] handarm_runtime::RuntimeError),
}
