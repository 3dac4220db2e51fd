//! The process shell of a low-level controller (LLC): two guarded inputs (the joint state and
//! the goal), one law, two outputs (the joint velocity command and the end-effector state).
//! `llc-arm` ((4.33), (4.53)-(4.57)) and `llc-finger` ((4.58)-(4.59)) are each an
//! [`LlcTask`] (their law on the robot description) plus a few lines; the ports, the cycle
//! and the process life cycle are here, once.
//!
//! - [`LlcTask`]: what a controller is, in the manner of a task with default no-op hooks:
//!   its topics, its pure step, how its outputs become messages. Everything else defaults.
//! - [`LlcShell`]: the ports of a task and [`LlcShell::cycle`], the function the executor
//!   runs: read input 0 ([`JOINT_STATE`]) and input 1 ([`GOAL`]) through their freshness and
//!   validity guards, step the law, count clamps, publish the command (always: zero when
//!   holding or SAFE) and the state (when the task has one).
//! - [`run_llc`]: what an LLC's `run` does: logging, set-up (config, model, law), the
//!   process, the loop until SIGINT/SIGTERM or the lockstep master leaves.
//! - [`ConfigError`] and [`load_config`]: reading a `--config` file, the decoder passed in.
//!
//! Time is passed in ([`Tick`]), never read from a global.

use std::fmt::Debug;
use std::path::{Path, PathBuf};

use handarm_msgs::{ServiceNames, Stamped};
use iceoryx2::prelude::ZeroCopySend;

use crate::{
    Args, Finite, Flow, Health, Input, InputKind, Process, Publisher, RangeCheck, RunSummary,
    Runtime, RuntimeError, Tick,
};

/// Input index of the joint state (bit 0 of `stale_mask`, `safe_input` 0).
pub const JOINT_STATE: u32 = 0;
/// Input index of the goal (bit 1 of `stale_mask`, `safe_input` 1).
pub const GOAL: u32 = 1;

/// A message an LLC reads or publishes.
pub trait LlcMessage: Debug + ZeroCopySend + Stamped + Copy + 'static {}
impl<T: Debug + ZeroCopySend + Stamped + Copy + 'static> LlcMessage for T {}

/// The services of one LLC.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LlcTopics {
    /// Input 0: the joint state.
    pub joint_state: String,
    /// How a lockstep cycle picks the joint state (a plant sensor, or a peer controller).
    pub joint_state_kind: InputKind,
    /// Input 1: the goal (from mlc-master, always a peer).
    pub goal: String,
    /// Output: the joint velocity command.
    pub command: String,
    /// Output: the end-effector state.
    pub state: String,
}

/// Freshness bounds and start-up grace of the two inputs, ns of the run's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Freshness {
    /// Bound on the age of the joint state.
    pub joint_state_max_age_ns: u64,
    /// Bound on the age of the goal.
    pub goal_max_age_ns: u64,
    /// How long after the first cycle an input may still be missing before SAFE latches.
    pub startup_grace_ns: u64,
}

/// A low-level controller: its law and how its messages look. Only the topics, the step
/// and the two output messages are its own; the rest has defaults.
pub trait LlcTask {
    /// Input 0.
    type JointState: LlcMessage + Finite;
    /// Input 1.
    type Goal: LlcMessage + Finite;
    /// The command, published every cycle.
    type Command: LlcMessage;
    /// The end-effector state, published when the outputs have one.
    type State: LlcMessage;
    /// What one step gives.
    type Outputs: Debug;

    /// The services, from the domain's names.
    fn topics(&self, names: &ServiceNames) -> LlcTopics;

    /// A range check of the goal beyond finiteness (default: none).
    fn goal_range(&self) -> Option<RangeCheck<Self::Goal>> {
        None
    }

    /// One cycle of the law with period `dt_s` on the inputs the guards let through
    /// (`None`: missing, stale or invalid this cycle); latches SAFE in `health` on its own
    /// faults.
    fn step(
        &self,
        joints: Option<Self::JointState>,
        goal: Option<Self::Goal>,
        dt_s: f64,
        health: &mut Health,
    ) -> Self::Outputs;

    /// The command message of `out` (header left to the publisher).
    fn command(&self, out: &Self::Outputs) -> Self::Command;

    /// The state message of `out`, if there is one this cycle.
    fn state(&self, out: &Self::Outputs) -> Option<Self::State>;

    /// Whether the command of `out` was clamped (counted in `Health`; default: never).
    fn clamped(&self, _out: &Self::Outputs) -> bool {
        false
    }
}

/// The ports and the law of an LLC: [`LlcShell::cycle`] is the function the runtime runs.
pub struct LlcShell<T: LlcTask> {
    core: T,
    joints: Input<T::JointState>,
    goal: Input<T::Goal>,
    command: Publisher<T::Command>,
    state: Publisher<T::State>,
    last: Option<T::Outputs>,
}

impl<T: LlcTask + Debug> Debug for LlcShell<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LlcShell")
            .field("core", &self.core)
            .field("joints", &self.joints)
            .field("goal", &self.goal)
            .field("last", &self.last)
            .finish()
    }
}

impl<T: LlcTask> LlcShell<T> {
    /// Opens the ports of `core` on `rt` (inputs first, then outputs) with the bounds of
    /// `freshness`.
    pub fn new(
        rt: &Runtime,
        core: T,
        freshness: impl Into<Freshness>,
    ) -> Result<Self, RuntimeError> {
        let f = freshness.into();
        let topics = core.topics(rt.names());
        let js = rt.subscriber::<T::JointState>(&topics.joint_state, topics.joint_state_kind)?;
        let goal = rt.subscriber::<T::Goal>(&topics.goal, InputKind::Peer)?;
        let mut goal = Input::new(goal, GOAL, f.goal_max_age_ns);
        if let Some(check) = core.goal_range() {
            goal = goal.with_range(check);
        }
        Ok(Self {
            joints: Input::new(js, JOINT_STATE, f.joint_state_max_age_ns)
                .with_startup_grace(f.startup_grace_ns),
            goal: goal.with_startup_grace(f.startup_grace_ns),
            command: rt.publisher::<T::Command>(&topics.command)?,
            state: rt.publisher::<T::State>(&topics.state)?,
            core,
            last: None,
        })
    }

    /// One cycle: read the guarded inputs, step the law, publish the command (always) and the
    /// state (when there is one), all stamped with the tick.
    pub fn cycle(&mut self, tick: &Tick, health: &mut Health) -> Result<Flow, RuntimeError> {
        let joints = self.joints.read(tick, health)?.copied();
        let goal = self.goal.read(tick, health)?.copied();
        let out = self.core.step(joints, goal, tick.dt_s(), health);
        if self.core.clamped(&out) {
            health.count_clamps(1);
        }
        self.command.publish_at(tick, self.core.command(&out))?;
        if let Some(state) = self.core.state(&out) {
            self.state.publish_at(tick, state)?;
        }
        self.last = Some(out);
        Ok(Flow::Continue)
    }

    /// The outputs of the last cycle.
    pub fn last(&self) -> Option<&T::Outputs> {
        self.last.as_ref()
    }

    /// The law and model part.
    pub fn core(&self) -> &T {
        &self.core
    }
}

/// What an LLC's `run` does: set up logging from `args`, then `setup` (config, robot
/// description, law: its errors are the caller's), join the domain as `name`, open the
/// ports and run at `--rate` (else `default_rate_hz`) until SIGINT/SIGTERM or the lockstep
/// master leaves.
pub fn run_llc<T, E>(
    name: &str,
    args: &Args,
    default_rate_hz: f64,
    setup: impl FnOnce() -> Result<(T, Freshness), E>,
) -> Result<RunSummary, E>
where
    T: LlcTask,
    E: From<RuntimeError>,
{
    crate::init_tracing(args.log_format)?;
    let (core, freshness) = setup()?;
    let mut process = Process::new(name, args)?;
    let mut llc = LlcShell::new(process.runtime(), core, freshness)?;
    let rate = args.rate_or(default_rate_hz);
    tracing::info!(process = name, rate_hz = rate, clock = ?args.clock, domain = %args.domain, "LLC running");
    let summary = process.run(rate, |tick, health| llc.cycle(tick, health))?;
    tracing::info!(process = name, cycles = summary.cycles, safe = ?summary.safe, "LLC stopped");
    Ok(summary)
}

/// A `--config` file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read config file {file}")]
    Read {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid or does not match the schema (unknown field, wrong type).
    #[error("config {origin}: invalid")]
    Parse {
        /// File name, or `<string>`.
        origin: String,
        /// The decoder's error (names the line and the field).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A value is out of range.
    #[error("config {origin}: field `{field}` = {value}: {reason}")]
    Value {
        /// File name, or `<string>`.
        origin: String,
        /// Dotted path of the field, e.g. `safety.joint_state_max_age_ms`.
        field: &'static str,
        /// The value as read.
        value: String,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl ConfigError {
    /// A decoder error of the text from `origin`.
    pub fn parse(
        origin: &str,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Self::Parse {
            origin: origin.to_owned(),
            source: source.into(),
        }
    }
}

/// Reads `path` and decodes it with `parse(text, origin)`, or the defaults when `None`.
pub fn load_config<C: Default>(
    path: Option<&Path>,
    parse: impl FnOnce(&str, &str) -> Result<C, ConfigError>,
) -> Result<C, ConfigError> {
    let Some(path) = path else {
        return Ok(C::default());
    };
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        file: path.to_owned(),
        source,
    })?;
    parse(&text, &path.display().to_string())
}
