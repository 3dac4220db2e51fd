//! The one error type of the bridge.

use handarm_runtime::RuntimeError;

/// What can go wrong in a bridge; each names the option, the value or the topic.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// `--export`/`--import`/`--exchange` names no topic of the catalog.
    #[error("--{option} {value}: not a topic of the catalog; its topics: {known}")]
    UnknownTopic {
        /// `export`, `import` or `exchange`
        option: &'static str,
        /// the value given
        value: String,
        /// the catalog's path patterns, comma-separated
        known: String,
    },
    /// A topic given twice, in one option or in two of them.
    #[error(
        "--{option} {topic}: already given{also}; a topic is named once, with --export or \
         --import (one direction) or --exchange (both ways, never sent back to the host it \
         came from)"
    )]
    TwiceGiven {
        /// the option of the second mention
        option: &'static str,
        /// the topic
        topic: String,
        /// " with --export"/" with --import"/" with --exchange" when another option had it
        also: &'static str,
    },
    /// Neither `--export` nor `--import`.
    #[error(
        "nothing to carry: give --export TOPIC..., --import TOPIC... and/or --exchange TOPIC..."
    )]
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
    /// In lockstep, `--rate` is not the tick rate.
    #[error(
        "--rate {rate}: in lockstep the bridge runs at the tick rate ({tick_hz} Hz): it is due \
         every tick on the master's host, and its board ticks with the peer's on the other"
    )]
    LockstepRate {
        /// the value given
        rate: f64,
        /// the tick rate (`--tick-rate`)
        tick_hz: f64,
    },
    /// `--expect` without `--clock lockstep`.
    #[error("--expect {value}: a real-time bridge has no lockstep participants to wait for")]
    ExpectInRealTime {
        /// the value given
        value: String,
    },
    /// The lockstep barrier across hosts broke: a tick, ack or ready out of order, or an ack
    /// that did not come.
    #[error("lockstep across hosts: {what}")]
    Barrier {
        /// what happened
        what: String,
    },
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
    /// A `--name` that cannot name a bridge's control key and status topic.
    #[error(
        "--name {value:?}: a bridge's name is 1..=32 characters of A-Z a-z 0-9 - _ (it is \
         the last chunk of its Zenoh control key and its status/<name> topic)"
    )]
    Name {
        /// the value given
        value: String,
    },
    /// A `--stats-file` that cannot be written at exit.
    #[error("--stats-file {path}: {why}")]
    StatsFile {
        /// the value given
        path: std::path::PathBuf,
        /// what is wrong with it
        why: String,
    },
    /// The peer bridge runs under this bridge's own `--name`.
    #[error(
        "the peer bridge is also named {name:?}: give each host's bridge its own --name \
         (heartbeats and byes are told apart by it)"
    )]
    SameName {
        /// the name both bridges have
        name: String,
    },
    /// The peer was seen, then went silent without a bye.
    #[error("peer {peer} lost: {how} (it left without a bye)")]
    PeerLost {
        /// the peer bridge's `--name`
        peer: String,
        /// how it was found lost: no heartbeat for a lease, or its connection closed
        how: String,
        /// how long nothing came from it, ms
        silent_ms: u64,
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
