//! iceoryx2 plumbing, executors, watchdogs for every handarm process.
//!
//! The controller binaries are written against this small API:
//!
//! - [`Args`]: the shared command line (`--domain`, `--clock realtime|lockstep`, `--rate`,
//!   `--rt`, `--log-format`, ...), to `#[command(flatten)]` into a binary's clap struct;
//!   [`init_tracing`] sets up logging from it (`RUST_LOG` filter).
//! - [`Process`]: joins the domain (cleaning up what dead nodes left behind, so a run after a
//!   `kill -9` starts clean), installs SIGINT/SIGTERM handlers ([`StopFlag`]), watches
//!   `system/estop`, publishes `status/<process>` at 10 Hz, and [`Process::run`]s a cycle
//!   function `FnMut(&Tick, &mut Health) -> Result<Flow, RuntimeError>` under the executor
//!   `--clock` selects: [`RealtimeExecutor`] (absolute CLOCK_MONOTONIC deadlines) or a
//!   [`LockstepParticipant`]. plant-sim drives lockstep runs with a [`LockstepMaster`];
//!   [`Fused`] runs the participants as nodes of the master's own process instead.
//! - [`Runtime`]: the iceoryx2 node of the domain and the typed port factories:
//!   [`Publisher`] (never blocks, stamps and numbers samples) and [`Subscriber`] (drains to
//!   the newest usable sample; [`InputKind`] sets the lockstep pick rule: sensors at or
//!   before t_k, peer controllers strictly before t_k). A process that runs several nodes
//!   on one runtime turns on [`Runtime::deliver_in_process`]: its samples go from node to
//!   node without iceoryx2, which carries only what other processes subscribe to.
//! - [`Tap`] ([`Runtime::tap`]): sees every sample of a topic in order (buffer [`TAP_BUFFER`]),
//!   counting lost ones by sequence gaps: for the recorder, never for a control loop.
//! - [`Input`]: a subscriber with a freshness bound, NaN/Inf check ([`Finite`]) and optional
//!   range check; a failed check latches SAFE in [`Health`].
//! - [`Clock`] / [`Tick`]: time is passed in, never read from a global, so the same cycle
//!   function runs under both executors and in unit tests ([`ManualClock`]).
//!
//! Stamps: every sample carries `header.stamp_ns` in the run's time base (CLOCK_MONOTONIC in
//! real-time mode, t_k in lockstep); a subscriber keeps the newest by stamp, so a topic's
//! stamps must not go back.
//!
//! Domain isolation: service names are `<domain>/<path>` (built by
//! [`handarm_msgs::ServiceNames`]) and the iceoryx2 file prefix is `hdm.<domain>.`, so
//! concurrent runs neither see each other nor share files in `/dev/shm`.

mod args;
mod clock;
mod domain_lock;
mod doorbell;
mod error;
pub mod fused;
pub mod llc;
mod lockstep;
mod logging;
mod node;
mod ports;
mod process;
mod realtime;
mod safety;
mod signals;
mod stats;
mod tap;

pub use args::{Args, LogFormat};
pub use clock::{
    Clock, ClockMode, ManualClock, MonotonicClock, Tick, monotonic_ns, sleep_until_ns,
};
pub use domain_lock::{LAUNCHER_PID_ENV, LauncherLock, check_launcher};
pub use error::RuntimeError;
pub use fused::{ESTOP_SOURCE, Fused, NodeEnd, NodeFailure, NodeState};
pub use lockstep::{LockstepMaster, LockstepParticipant};
pub use logging::{QuietStderr, eprint_quiet, init_tracing, print_quiet};
pub use node::{
    Cleanup, HISTORY, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS, Runtime, SUBSCRIBER_BUFFER,
    clean_domain, domain_config, domain_files, remove_dead_nodes, shm_prefix,
};
pub use ports::{InputKind, Publisher, Subscriber};
pub use process::{Process, RunSummary, STATS_WINDOW, STATUS_PERIOD_NS};
pub use realtime::{Flow, RealtimeExecutor, RtGranted, RtOptions, apply_rt, idle_thread};
pub use safety::{Finite, Health, Input, NO_INPUT, RangeCheck, is_fresh};
pub use signals::StopFlag;
pub use stats::{CycleStats, Summary, Window};
pub use tap::{AnyPublisher, AnyTap, TAP_BUFFER, Tap};
