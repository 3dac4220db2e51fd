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
}
