//! The one error type of the replay.

use std::path::PathBuf;

use handarm_msgs::ros2::EncodingError;
use handarm_runtime::RuntimeError;

/// What can go wrong in a replay; each names the file, the option or the topic.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording cannot be read.
    #[error("reading the recording {path}")]
    Read {
        /// the file
        path: PathBuf,
        /// why
        source: std::io::Error,
    },
    /// The file is not MCAP.
    #[error("{path} is not an MCAP recording: {what}")]
    NotMcap {
        /// the file
        path: PathBuf,
        /// what it looks like
        what: String,
    },
    /// The file is MCAP but damaged or cut short.
    #[error("the recording {path} is damaged or cut short: {what}")]
    Damaged {
        /// the file
        path: PathBuf,
        /// what the reader found
        what: String,
    },
    /// `--topics` names a topic the recording has no data channel of.
    #[error("--topics: {topic} is not a data topic of {path}; its data topics: {known}")]
    UnknownTopic {
        /// the file
        path: PathBuf,
        /// the value given
        topic: String,
        /// the recording's data topics, comma-separated
        known: String,
    },
    /// A selected channel carries a payload type this build does not know (another version).
    #[error(
        "{path}: channel {topic} carries {type_name}, which this build does not know \
         (it publishes {known})"
    )]
    UnknownType {
        /// the file
        path: PathBuf,
        /// the channel
        topic: String,
        /// its `type` metadata
        type_name: String,
        /// the type this build has for the topic, or "no such topic"
        known: String,
    },
    /// A recorded message does not decode as its channel's type.
    #[error("{path}: message {index} of {topic} is not CDR of its type")]
    BadMessage {
        /// the file
        path: PathBuf,
        /// the channel
        topic: String,
        /// its index in the channel (from 0)
        index: u64,
        /// what the decoder found
        source: EncodingError,
    },
    /// The selected topics hold no message.
    #[error("{path}: the topics to replay ({topics}) hold no message")]
    NothingToReplay {
        /// the file
        path: PathBuf,
        /// the selection, comma-separated
        topics: String,
    },
    /// `/sim/clock` selected for a lockstep replay.
    #[error(
        "--topics: /sim/clock cannot be replayed with --clock lockstep: the replay is the \
         clock master and publishes its own"
    )]
    ClockTopic,
    /// `--rate` given.
    #[error("--rate {rate}: a replay takes its timing from the recording; leave --rate out")]
    Rate {
        /// the value given
        rate: f64,
    },
    /// `--expect` without lockstep.
    #[error("--expect {names}: only a lockstep replay (--clock lockstep) waits for participants")]
    ExpectInRealtime {
        /// the names given
        names: String,
    },
    /// Another process already publishes a topic the replay would publish.
    #[error(
        "{topic}: {others} other publisher(s) in domain {domain} already; a replay does not \
         publish a topic another process publishes (leave it out of --topics)"
    )]
    AlreadyPublished {
        /// the topic
        topic: String,
        /// how many publishers besides the replay's
        others: usize,
        /// the domain
        domain: String,
    },
    /// Writing the capture failed.
    #[error("writing the capture {path}: {what}")]
    Capture {
        /// the file
        path: PathBuf,
        /// what failed
        what: String,
    },
    /// The runtime (domain, ports, lockstep) failed.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}
