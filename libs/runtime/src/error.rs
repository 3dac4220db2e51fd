//! The one error enum of the runtime.

use std::time::Duration;

/// Everything that can go wrong in the runtime. iceoryx2's own errors are carried as their
/// debug text (`what`), next to the service they concern.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The domain cannot name services.
    #[error("invalid domain: {0}")]
    Domain(#[from] handarm_msgs::DomainError),
    /// A name is not a valid iceoryx2 service, node or file name.
    #[error("invalid name {name:?}: {what}")]
    Name {
        /// The name.
        name: String,
        /// What is wrong with it.
        what: String,
    },
    /// Creating the iceoryx2 node (or cleaning up dead nodes) failed.
    #[error("iceoryx2 node {node:?}: {what}")]
    Node {
        /// The node (process) name.
        node: String,
        /// The iceoryx2 error.
        what: String,
    },
    /// Opening or creating a service failed (e.g. a peer with another payload layout).
    #[error("service {service:?}: cannot open or create: {what}")]
    Service {
        /// The full service name.
        service: String,
        /// The iceoryx2 error.
        what: String,
    },
    /// Creating a port (publisher, subscriber, listener, notifier) failed.
    #[error("service {service:?}: cannot create {port}: {what}")]
    Port {
        /// The full service name.
        service: String,
        /// Which kind of port.
        port: &'static str,
        /// The iceoryx2 error.
        what: String,
    },
    /// Sending, receiving or notifying on a port failed.
    #[error("service {service:?}: {op} failed: {what}")]
    Io {
        /// The full service name.
        service: String,
        /// `send`, `receive`, `notify`, `wait`.
        op: &'static str,
        /// The iceoryx2 error.
        what: String,
    },
    /// The domain lock file could not be opened or locked.
    #[error("domain lock {path}: {what}")]
    DomainLock {
        /// The lock file.
        path: String,
        /// What failed.
        what: String,
    },
    /// Installing the SIGINT/SIGTERM handlers failed.
    #[error("cannot install signal handler for signal {signal}")]
    Signal {
        /// The signal number.
        signal: i32,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Setting up tracing failed (a subscriber was already installed, bad RUST_LOG).
    #[error("cannot set up logging: {what}")]
    Logging {
        /// What failed.
        what: String,
    },
    /// A rate that does not give a whole number of ticks, or is not positive.
    #[error(
        "rate {rate_hz} Hz does not fit tick rate {tick_rate_hz} Hz (period must be a whole number >= 1 of ticks)"
    )]
    Rate {
        /// The process rate.
        rate_hz: f64,
        /// The lockstep tick rate.
        tick_rate_hz: f64,
    },
    /// The lockstep master did not hear from every expected participant in time.
    #[error("lockstep: participants {missing:?} did not register within {timeout:?}")]
    RegisterTimeout {
        /// The names that never registered.
        missing: Vec<String>,
        /// How long the master waited.
        timeout: Duration,
    },
    /// Participants due at a tick did not acknowledge it within the wall-clock timeout.
    #[error("lockstep: participants {missing:?} did not ack tick {tick} within {timeout:?}")]
    AckTimeout {
        /// The tick k.
        tick: u64,
        /// The names of the participants that did not ack.
        missing: Vec<String>,
        /// The wall-clock timeout.
        timeout: Duration,
    },
    /// More lockstep participants registered than the doorbell board has slots.
    #[error("lockstep: participant {name:?} cannot join: the run already has {max} participants")]
    TooManyParticipants {
        /// The participant turned away.
        name: String,
        /// Slots of the board.
        max: usize,
    },
    /// A lockstep participant saw no clock tick for it within the wall-clock timeout.
    #[error(
        "lockstep participant {name:?}: no clock tick within {timeout:?} (last tick served: {last_tick:?})"
    )]
    ClockTimeout {
        /// The participant.
        name: String,
        /// The last tick it served, if any.
        last_tick: Option<u64>,
        /// The wall-clock timeout.
        timeout: Duration,
    },
    /// A lockstep participant's `--tick-rate` is not the master's (its period in ticks would
    /// give another rate than the one asked for): refused before it serves any tick.
    #[error(
        "lockstep participant {name:?}: --tick-rate {tick_rate_hz} Hz, but the clock master ticks at {master_tick_rate_hz} Hz"
    )]
    TickRateMismatch {
        /// The participant.
        name: String,
        /// Its `--tick-rate`, Hz.
        tick_rate_hz: f64,
        /// The master's tick rate (from its tick length on the doorbell board), Hz.
        master_tick_rate_hz: f64,
    },
    /// The domain is run by a launcher that did not start this process (a second launcher,
    /// or a stray process on a live domain): refused before any port is opened.
    #[error(
        "domain {domain:?} is in use by handarm-launch pid {launcher_pid} (lock {path}); use another --domain or stop that run first"
    )]
    DomainInUse {
        /// The domain.
        domain: String,
        /// The running launcher's pid (0 if its lock file names none yet).
        launcher_pid: u32,
        /// The launcher lock file.
        path: String,
    },
    /// A second participant registered under a name already in use.
    #[error("lockstep: participant name {name:?} registered twice (ids {first} and {second})")]
    DuplicateParticipant {
        /// The name.
        name: String,
        /// The id registered first.
        first: u64,
        /// The id registered second.
        second: u64,
    },
    /// The process's cycle function failed.
    #[error("cycle {cycle} failed: {what}")]
    Cycle {
        /// The cycle index.
        cycle: u64,
        /// The failure.
        what: String,
    },
    /// A config file (an LLC's `--config`) cannot be read.
    #[error("cannot read config file {file}")]
    ConfigRead {
        /// The file.
        file: std::path::PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A config text is not valid or does not match its schema (unknown field, wrong type).
    #[error("config {origin}: invalid")]
    ConfigParse {
        /// File name, or `<string>`.
        origin: String,
        /// The decoder's error (names the line and the field).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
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
        /// What is wrong with it (the allowed range).
        reason: &'static str,
    },
}

impl RuntimeError {
    pub(crate) fn io(service: &str, op: &'static str, e: impl std::fmt::Debug) -> Self {
        RuntimeError::Io {
            service: service.to_owned(),
            op,
            what: format!("{e:?}"),
        }
    }
    pub(crate) fn port(service: &str, port: &'static str, e: impl std::fmt::Debug) -> Self {
        RuntimeError::Port {
            service: service.to_owned(),
            port,
            what: format!("{e:?}"),
        }
    }
    pub(crate) fn service(service: &str, e: impl std::fmt::Debug) -> Self {
        RuntimeError::Service {
            service: service.to_owned(),
            what: format!("{e:?}"),
        }
    }
}
