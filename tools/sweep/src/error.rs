//! The one error type of the crate, with the exit code each kind maps to.

use std::path::PathBuf;

/// What can go wrong in a sweep before, while or after its runs.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A file could not be read.
    #[error("cannot read {what} {}", path.display())]
    Read {
        /// what the file is ("sweep file", "launch file", ...)
        what: &'static str,
        /// the file
        path: PathBuf,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
    /// A file is not valid TOML of the expected shape.
    #[error("{what} {}: {message}", path.display())]
    Parse {
        /// what the file is
        what: &'static str,
        /// the file
        path: PathBuf,
        /// what the parser said, with line and column
        message: String,
    },
    /// The sweep file parses but one of its fields is impossible.
    #[error("sweep file {}: {field} = {value}: {allowed}", path.display())]
    Invalid {
        /// the sweep file
        path: PathBuf,
        /// the field, as a path (`matrix[1].axis[0].values`)
        field: String,
        /// the value given, as written
        value: String,
        /// what is allowed instead
        allowed: String,
    },
    /// A target of a setting does not fit the file it names (typo protection).
    #[error("sweep file {}: {setting}: target {target:?}: {what} (in {})", path.display(), file.display())]
    Target {
        /// the sweep file
        path: PathBuf,
        /// where the setting comes from (`axis "mu"`, `matrix "shapes" set`)
        setting: String,
        /// the dotted target
        target: String,
        /// the file the target names (or the launch file when the name is unknown)
        file: PathBuf,
        /// what does not fit
        what: String,
    },
    /// The base launch file cannot be used for a sweep.
    #[error("launch file {}: {what}", path.display())]
    Launch {
        /// the launch file
        path: PathBuf,
        /// what is wrong
        what: String,
    },
    /// The launcher binary is missing.
    #[error(
        "{} not found or not executable (build it with `cargo build --release -p handarm-launch` \
         and the process binaries, or pass --bin-dir)",
        path.display()
    )]
    MissingLauncher {
        /// the path looked at
        path: PathBuf,
    },
    /// A bad command-line value.
    #[error("{flag} {value}: {allowed}")]
    Cli {
        /// the flag
        flag: &'static str,
        /// the value given
        value: String,
        /// what is allowed
        allowed: String,
    },
    /// Any other I/O failure, with what was being done.
    #[error("{what}")]
    Io {
        /// what the sweep was doing
        what: String,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
    /// A success map could not be drawn.
    #[error("drawing {}: {what}", path.display())]
    Plot {
        /// the image
        path: PathBuf,
        /// what plotters said
        what: String,
    },
}

impl SweepError {
    /// The exit code of a sweep that ended with this error ([`crate::exit`]).
    pub fn exit_code(&self) -> u8 {
        match self {
            SweepError::Io { .. } | SweepError::Plot { .. } => crate::exit::OUTPUT,
            _ => crate::exit::BAD_INPUT,
        }
    }

    /// A [`SweepError::Io`] for `what`.
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> SweepError {
        let what = what.into();
        move |source| SweepError::Io { what, source }
    }
}
