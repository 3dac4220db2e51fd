//! The one error type of the bridge.

use handarm_runtime::RuntimeError;

/// What can go wrong in a bridge; each names the option, the value or the topic.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// `--export`/`--import` names no topic of the catalog.
    #[error("--{option} {value}: not a topic of the catalog; its topics: {known}")]
    UnknownTopic {
        /// `export` or `import`
        option: &'static str,
        /// the value given
        value: String,
        /// the catalog's path patterns, comma-separated
        known: String,
    },
    /// A topic given twice, or both exported and imported.
    #[error(
        "--{option} {topic}: already given{also}; a topic crosses once, in one direction \
         (a topic both exported and imported would come back to its host)"
    )]
    TwiceGiven {
        /// the option of the second mention
        option: &'static str,
        /// the topic
        topic: String,
        /// " with --export"/" with --import" when the other option had it
        also: &'static str,
    },
    /// Neither `--export` nor `--import`.
    #[error("nothing to carry: give --export TOPIC... and/or --import TOPIC...")]
    NothingToCarry,
    /// Neither `--zenoh-listen` nor `--zenoh-connect`.
    #[error(
        "no Zenoh endpoint: give --zenoh-listen tcp/ADDR:PORT (this host waits for its peer) \
         or --zenoh-connect tcp/ADDR:PORT (it connects to the peer); multicast scouting is off"
    )]
    NoEndpoint,
    /// An endpoint that is not `tcp/ADDR:PORT`.
    #[error(
        "--{option} {value}: not an endpoint of this build; only tcp/ADDR:PORT (e.g. \
         tcp/10.0.0.2:7447) is carried: {why}"
    )]
    Endpoint {
        /// `zenoh-listen` or `zenoh-connect`
        option: &'static str,
        /// the value given
        value: String,
        /// what is wrong with it
        why: &'static str,
    },
    /// `--clock lockstep`.
    #[error(
        "--clock lockstep: the bridge carries real-time runs only; the lockstep tick barrier \
         across hosts is still to come (docs/DESIGN.md \"Across hosts\")"
    )]
    Lockstep,
    /// `--rate` out of its bounds.
    #[error("--rate {rate}: the bridge's poll rate must be within {min}..={max} Hz")]
    Rate {
        /// the value given
        rate: f64,
        /// the lowest allowed
        min: f64,
        /// the highest allowed
        max: f64,
    },
    /// The Zenoh session or one of its ports cannot be made.
    #[error("zenoh: {what}: {why}")]
    Zenoh {
        /// what was being done
        what: String,
        /// Zenoh's error
        why: String,
    },
    /// A frame from the peer is not a bridge frame of this build's wire version.
    #[error("{key}: a frame from the peer is not a bridge frame: {why}")]
    Frame {
        /// the Zenoh key it came on
        key: String,
        /// what is wrong with it
        why: String,
    },
    /// The peer sends another payload type (or version) on a topic than this build has.
    #[error(
        "{key}: the peer sends {got}, this host's topic carries {want}; both hosts must run \
         builds with the same message types"
    )]
    TypeMismatch {
        /// the Zenoh key
        key: String,
        /// the peer's versioned type name
        got: String,
        /// this build's versioned type name
        want: &'static str,
    },
    /// A payload that does not encode or decode as its type.
    #[error("{key}: {what}")]
    Encoding {
        /// the Zenoh key
        key: String,
        /// the encoder's or decoder's error
        what: handarm_msgs::ros2::EncodingError,
    },
    /// The ready file cannot be written.
    #[error("writing the ready file {path}")]
    Ready {
        /// the file
        path: std::path::PathBuf,
        /// why
        source: std::io::Error,
    },
    /// The runtime (domain, ports) failed.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}
