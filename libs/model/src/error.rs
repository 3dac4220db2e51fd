//! The one error type of the crate: every defect of a robot description names the file, the
//! element and what is wrong.

use std::path::PathBuf;

/// What can go wrong while loading or validating a robot description.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{}: cannot read the file", file.display())]
    Io {
        /// the file
        file: PathBuf,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
    /// The URDF is not well-formed URDF.
    #[error("{}: not a valid URDF document", file.display())]
    UrdfParse {
        /// the file
        file: PathBuf,
        /// the parser's error
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// The TOML does not match the expected schema.
    #[error("{}: not a valid tendon/motor description", file.display())]
    TomlParse {
        /// the file
        file: PathBuf,
        /// the parser's error
        #[source]
        source: toml::de::Error,
    },
    /// A link named by the description is not in the URDF.
    #[error("{file}: {element}: link `{link}` does not exist")]
    MissingLink {
        /// the file
        file: String,
        /// the element that names the link
        element: String,
        /// the link name
        link: String,
    },
    /// No joint path leads from `from` to `to`.
    #[error("{file}: chain `{chain}`: no kinematic chain from link `{from}` to link `{to}`")]
    MissingChain {
        /// the file
        file: String,
        /// which chain (arm, tool, finger name)
        chain: String,
        /// base link
        from: String,
        /// end link
        to: String,
    },
    /// A chain has the wrong number of moving joints.
    #[error("{file}: chain `{chain}`: {found} revolute joints, expected {expected}")]
    WrongJointCount {
        /// the file
        file: String,
        /// which chain
        chain: String,
        /// what the model needs
        expected: usize,
        /// what the file has
        found: usize,
    },
    /// A joint type the model does not handle (only revolute and fixed are).
    #[error("{file}: joint `{joint}`: unsupported type {kind}")]
    UnsupportedJoint {
        /// the file
        file: String,
        /// the joint
        joint: String,
        /// its type
        kind: String,
    },
    /// A joint limit is inconsistent.
    #[error("{file}: joint `{joint}`: bad limit: {reason}")]
    BadLimit {
        /// the file
        file: String,
        /// the joint
        joint: String,
        /// what is wrong
        reason: String,
    },
    /// A link's mass or inertia is not physical.
    #[error("{file}: link `{link}`: bad inertial: {reason}")]
    BadInertia {
        /// the file
        file: String,
        /// the link
        link: String,
        /// what is wrong
        reason: String,
    },
    /// A tendon or motor matrix has the wrong shape.
    #[error(
        "{file}: finger `{finger}`: matrix {matrix} is {rows}x{cols}, expected {exp_rows}x{exp_cols}"
    )]
    TendonShape {
        /// the file
        file: String,
        /// the finger
        finger: String,
        /// which matrix (`a`, `b`)
        matrix: String,
        /// rows found
        rows: usize,
        /// columns found
        cols: usize,
        /// rows expected
        exp_rows: usize,
        /// columns expected
        exp_cols: usize,
    },
    /// A tendon or motor matrix is rank deficient.
    #[error(
        "{file}: finger `{finger}`: matrix {matrix} has rank {rank}, needs full column rank {needed}"
    )]
    TendonRank {
        /// the file
        file: String,
        /// the finger
        finger: String,
        /// which matrix
        matrix: String,
        /// numerical rank found
        rank: usize,
        /// rank needed
        needed: usize,
    },
    /// ker+(A^T) ∩ span(B) of (4.80)-(4.81) is empty for the T1-T4 subsystem.
    #[error("{file}: finger `{finger}`: no strictly positive pretension direction: {reason}")]
    NoPretension {
        /// the file
        file: String,
        /// the finger
        finger: String,
        /// what was found instead
        reason: String,
    },
    /// The tendon routing breaks a structural rule of the DIST-Hand (3.3.2).
    #[error("{file}: finger `{finger}`: {reason}")]
    TendonStructure {
        /// the file
        file: String,
        /// the finger
        finger: String,
        /// the broken rule
        reason: String,
    },
    /// Any other out-of-range value.
    #[error("{file}: {element}: {reason}")]
    BadValue {
        /// the file
        file: String,
        /// the element or field
        element: String,
        /// what is wrong
        reason: String,
    },
    /// The command line was malformed (the `handarm-model` CLI).
    #[error("usage: {message}")]
    Usage {
        /// what is wrong, with the usage text
        message: String,
    },
}

impl ModelError {
    /// Exit code of the `handarm-model` CLI for this error: 2 for usage, 1 for an invalid
    /// description.
    pub fn exit_code(&self) -> u8 {
        match self {
            ModelError::Usage { .. } => 2,
            _ => 1,
        }
    }
}
