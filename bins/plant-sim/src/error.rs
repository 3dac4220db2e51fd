//! The one error type of the plant crate.

use std::path::PathBuf;

/// Everything that can go wrong building or loading a plant.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// A scene file could not be read from disk.
    #[error("cannot read scene file {path}")]
    SceneRead {
        /// the file
        path: PathBuf,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
    /// A scene file is not valid TOML or does not match the schema (unknown or missing field).
    #[error("scene {origin}: {message}")]
    SceneParse {
        /// file name, or `<string>`
        origin: String,
        /// the TOML decoder's message (names the line and the field)
        message: String,
    },
    /// A scene value is out of range.
    #[error("scene {origin}: field `{field}` = {value}: {reason}")]
    SceneValue {
        /// file name, or `<string>`
        origin: String,
        /// dotted path of the offending field, e.g. `object.mass`
        field: String,
        /// the value as written
        value: String,
        /// what is wrong with it
        reason: &'static str,
    },
    /// The robot model does not fit the plant (wrong number of joints, bad tendon data, ...).
    #[error("robot model: {what}")]
    Model {
        /// what is wrong
        what: String,
    },
    /// The mass matrix lost positive definiteness (the model or the state is broken).
    #[error("mass matrix not positive definite at joint {joint} (pivot {pivot})")]
    NotPositiveDefinite {
        /// the joint index of the failing pivot
        joint: usize,
        /// the pivot value
        pivot: f64,
    },
    /// The robot description could not be loaded.
    #[error("cannot load the robot description")]
    RobotLoad(#[from] handarm_model::ModelError),
    /// The process plumbing (iceoryx2, lockstep, signals) failed.
    #[error("runtime")]
    Runtime(#[from] handarm_runtime::RuntimeError),
    /// The scene's tick rate and the command line disagree.
    #[error(
        "scene {scene}: [sim] tick_hz = {scene_hz} but {flag} is {given_hz} Hz: they must agree"
    )]
    TickRate {
        /// the scene file
        scene: PathBuf,
        /// `[sim] tick_hz`
        scene_hz: u32,
        /// the command-line flag, `--tick-rate` or `--rate`
        flag: &'static str,
        /// its value
        given_hz: f64,
    },
    /// A command-line value is out of range.
    #[error("argument {flag} = {value}: {reason}")]
    Argument {
        /// the flag
        flag: &'static str,
        /// the value as given
        value: String,
        /// what is wrong with it
        reason: &'static str,
    },
    /// The expected lockstep participants did not all register in time.
    #[error(
        "lockstep: {registered} of {expected} participants registered within {timeout_ms} ms (registered: {names:?}, missing: {missing:?})"
    )]
    Registration {
        /// how many were expected
        expected: usize,
        /// how many registered
        registered: usize,
        /// the names that registered
        names: Vec<String>,
        /// the expected names that did not register (with `--expect`)
        missing: Vec<String>,
        /// how long plant-sim waited
        timeout_ms: u64,
    },
    /// The task file's `[verdict]` bounds cannot be used.
    #[error("task file {path}: {what}")]
    TaskFile {
        /// the file
        path: PathBuf,
        /// what is wrong (field, value, allowed range)
        what: String,
    },
    /// The run summary could not be written.
    #[error("cannot write the run summary {path}")]
    SummaryWrite {
        /// the file
        path: PathBuf,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
}
