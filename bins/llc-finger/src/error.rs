//! The one error enum of the llc-finger crate.

use std::path::PathBuf;

/// Everything that stops llc-finger from starting or running. Cycle-level faults (stale or
/// invalid inputs, a failing law) never end up here: they latch SAFE instead.
#[derive(Debug, thiserror::Error)]
pub enum LlcFingerError {
    /// The `--config` file cannot be read.
    #[error("cannot read config file {file}")]
    ConfigRead {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The `--config` file is not valid TOML or does not match the schema (unknown field,
    /// wrong type).
    #[error("config {origin}: invalid")]
    ConfigParse {
        /// File name, or `<string>`.
        origin: String,
        /// The TOML decoder's error (names the line and the field).
        #[source]
        source: toml::de::Error,
    },
    /// A config value is out of range.
    #[error("config {origin}: field `{field}` = {value}: {reason}")]
    ConfigValue {
        /// File name, or `<string>`.
        origin: String,
        /// Dotted path of the field, e.g. `safety.joint_state_max_age_ms`.
        field: &'static str,
        /// The value as read.
        value: String,
        /// What is wrong with it.
        reason: &'static str,
    },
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
    /// The runtime failed (domain, ports, executor).
    #[error("runtime")]
    Runtime(#[from] handarm_runtime::RuntimeError),
}
