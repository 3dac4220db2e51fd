//! The process shell of a low-level controller (LLC): two guarded inputs (the joint state and
//! the goal), one law, two outputs (the joint velocity command and the end-effector state).
//! `llc-arm` ((4.33), (4.53)-(4.57)) and `llc-finger` ((4.58)-(4.59)) are each an
//! [`LlcTask`] (their law on the robot description) plus a few lines; the ports, the cycle,
//! the command-line files, the config checks and the process life cycle are here, once.
//!
//! - [`LlcTask`]: what a controller is, in the manner of a task with default no-op hooks:
//!   its topics, its pure step, how its outputs become messages. Everything else defaults.
//! - [`LlcShell`]: the ports of a task and [`LlcShell::cycle`], the function the executor
//!   runs: read input 0 ([`JOINT_STATE`]) and input 1 ([`GOAL`]) through their freshness and
//!   validity guards, step the law, count clamps, publish the command (always: zero when
//!   holding or SAFE) and the state (when the task has one).
//! - [`LlcFiles`]: the files every LLC's command line names (robot description,
//!   `--config`), to `#[command(flatten)]` next to [`Args`].
//! - [`LlcConfig`]: an LLC's `--config` file. The binary decodes it (its schema); reading
//!   it, refusing a zero freshness bound and turning the bounds into [`Freshness`] are here.
//!   Its errors are [`RuntimeError::ConfigRead`], [`RuntimeError::ConfigParse`] and
//!   [`RuntimeError::ConfigValue`].
//! - [`llc_config!`](crate::llc_config): an LLC's `[safety]` table (the same four fields,
//!   the goal's under the binary's own name) and the [`LlcConfig`] of the config holding it,
//!   declared in the binary (which has serde) and written here once.
//! - [`run_llc`]: what an LLC's `run` does: logging, the config, set-up (model, law); with
//!   `--check` it stops there, otherwise it joins the domain and runs the loop until
//!   SIGINT/SIGTERM or the lockstep master leaves.
//!
//! Time is passed in ([`Tick`]), never read from a global.

use std::fmt::Debug;
use std::path::{Path, PathBuf};

use handarm_msgs::{ServiceNames, Stamped};
use iceoryx2::prelude::ZeroCopySend;

use crate::{
    Args, ClockMode, Finite, Flow, Health, Input, InputKind, Process, Publisher, RangeCheck,
    RunSummary, Runtime, RuntimeError, Tick,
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
    /// faults. A law with state between cycles (llc-finger's force loop) keeps it in `self`.
    fn step(
        &mut self,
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

/// The files an LLC's command line names, to `#[command(flatten)]` next to [`Args`].
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct LlcFiles {
    /// Robot URDF (chains, tool offset, limits); default: the shipped robots/handarm.urdf.
    #[arg(long)]
    pub robot_urdf: Option<PathBuf>,
    /// Tendon/motor TOML beside the URDF (names the chain end links); default: the shipped
    /// robots/handarm.toml.
    #[arg(long)]
    pub robot_tendons: Option<PathBuf>,
    /// Gains and safety thresholds (TOML, see the binary's `config/default.toml`); defaults
    /// if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

impl LlcFiles {
    /// The URDF and the tendon TOML to load: each as given, else the robot description's
    /// shipped one (`handarm_model::shipped_urdf` and `shipped_toml`, passed in).
    pub fn robot_or(
        &self,
        shipped_urdf: impl FnOnce() -> PathBuf,
        shipped_tendons: impl FnOnce() -> PathBuf,
    ) -> (PathBuf, PathBuf) {
        (
            self.robot_urdf.clone().unwrap_or_else(shipped_urdf),
            self.robot_tendons.clone().unwrap_or_else(shipped_tendons),
        )
    }
}

/// What a config decoder gives when the text does not fit (it names the line and the field).
pub type DecodeError = Box<dyn std::error::Error + Send + Sync>;

/// The freshness part of an LLC's `[safety]` table as written: ms of the run's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FreshnessMs {
    /// Bound on the age of the joint state ([`LlcConfig::JOINT_STATE_MAX_AGE_FIELD`]).
    pub joint_state_max_age_ms: u64,
    /// Bound on the age of the goal ([`LlcConfig::GOAL_MAX_AGE_FIELD`]).
    pub goal_max_age_ms: u64,
    /// How long after the first cycle an input may still be missing before SAFE latches.
    pub startup_grace_ms: u64,
}

impl From<FreshnessMs> for Freshness {
    fn from(ms: FreshnessMs) -> Self {
        const NS_PER_MS: u64 = 1_000_000;
        Self {
            joint_state_max_age_ns: ms.joint_state_max_age_ms * NS_PER_MS,
            goal_max_age_ns: ms.goal_max_age_ms * NS_PER_MS,
            startup_grace_ns: ms.startup_grace_ms * NS_PER_MS,
        }
    }
}

/// An LLC's `--config` file: `[law]` (the control crate's configuration of its law) and
/// `[safety]` (freshness bounds, start-up grace, the binary's own thresholds). The binary
/// decodes it ([`LlcConfig::decode`]: its schema, unknown fields refused); reading the file,
/// refusing a zero freshness bound and the [`Freshness`] of the shell are the same for every
/// LLC and written here once.
pub trait LlcConfig: Default + Sized {
    /// Dotted name of the joint state's freshness bound in the file.
    const JOINT_STATE_MAX_AGE_FIELD: &'static str = "safety.joint_state_max_age_ms";
    /// Dotted name of the goal's freshness bound in the file, e.g.
    /// `safety.palm_goal_max_age_ms`.
    const GOAL_MAX_AGE_FIELD: &'static str;

    /// Decodes a config text.
    fn decode(text: &str) -> Result<Self, DecodeError>;

    /// The freshness bounds and the start-up grace as written.
    fn freshness_ms(&self) -> FreshnessMs;

    /// The binary's own checks, after the freshness bounds passed (default: none).
    fn check(&self, _origin: &str) -> Result<(), RuntimeError> {
        Ok(())
    }

    /// Decodes and checks a config text; `origin` (file name, or `<string>`) names it in
    /// errors. A freshness bound must be > 0 (a zero bound would make every sample stale).
    fn parse(text: &str, origin: &str) -> Result<Self, RuntimeError> {
        let config = Self::decode(text).map_err(|source| RuntimeError::ConfigParse {
            origin: origin.to_owned(),
            source,
        })?;
        let ms = config.freshness_ms();
        let bounds = [
            (Self::JOINT_STATE_MAX_AGE_FIELD, ms.joint_state_max_age_ms),
            (Self::GOAL_MAX_AGE_FIELD, ms.goal_max_age_ms),
        ];
        if let Some((field, value)) = bounds.into_iter().find(|(_, v)| *v == 0) {
            return Err(RuntimeError::ConfigValue {
                origin: origin.to_owned(),
                field,
                value: value.to_string(),
                reason: "must be > 0",
            });
        }
        config.check(origin)?;
        Ok(config)
    }

    /// Reads and [`parse`](LlcConfig::parse)s `path`, or the defaults when `None`.
    fn load(path: Option<&Path>) -> Result<Self, RuntimeError> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path).map_err(|source| RuntimeError::ConfigRead {
            file: path.to_owned(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The freshness bounds of the shell, ns.
    fn freshness(&self) -> Freshness {
        self.freshness_ms().into()
    }
}

/// Declares an LLC's `[safety]` table and implements [`LlcConfig`] for the config that holds
/// it in its field `safety`; the config must implement `serde::Deserialize` and [`Default`].
/// Every LLC's table has the same four fields, all `u64`, all optional (unknown fields are
/// refused, naming them):
///
/// - `joint_state_max_age_ms`: the joint state's freshness bound (default and doc given);
/// - the goal's freshness bound, under the name given after `goal` (default and doc given);
///   it is [`LlcConfig::GOAL_MAX_AGE_FIELD`] as `safety.<name>`;
/// - `startup_grace_ms`: the start-up grace, default 2000, the same for every LLC;
/// - `joint_range_margin_mrad`: how far beyond its URDF limit a measured joint angle may be
///   before it is out of range (default and doc given).
///
/// [`LlcConfig::decode`] is `toml::from_str` and [`LlcConfig::check`] is the function
/// after `check` (`fn(&Config, origin: &str) -> Result<(), RuntimeError>`), if one is
/// given. The expansion names `::serde` and `::toml`: the calling crate depends on both.
///
/// ```ignore
/// handarm_runtime::llc_config! {
///     config Config, check Config::check_law;
///     /// Safety thresholds of this LLC.
///     pub struct Safety {
///         /// freshness bound of the joint state, ms (default 10).
///         joint_state_max_age_ms = 10,
///         /// freshness bound of the goal, ms (default 50).
///         goal goal_max_age_ms = 50,
///         /// joint range margin, mrad (default 100).
///         joint_range_margin_mrad = 100,
///     }
/// }
/// ```
#[macro_export]
macro_rules! llc_config {
    (
        config $config:ty $(, check $check:path)?;
        $(#[$meta:meta])*
        $vis:vis struct $safety:ident {
            $(#[$joint_state_meta:meta])*
            joint_state_max_age_ms = $joint_state:expr,
            $(#[$goal_meta:meta])*
            goal $goal:ident = $goal_default:expr,
            $(#[$margin_meta:meta])*
            joint_range_margin_mrad = $margin:expr $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(
            ::core::fmt::Debug,
            ::core::clone::Clone,
            ::core::marker::Copy,
            ::core::cmp::PartialEq,
            ::core::cmp::Eq,
            ::serde::Deserialize,
        )]
        #[serde(deny_unknown_fields, default)]
        $vis struct $safety {
            $(#[$joint_state_meta])*
            pub joint_state_max_age_ms: u64,
            $(#[$goal_meta])*
            pub $goal: u64,
            /// how long after the first cycle an input may still be missing before SAFE
            /// latches, ms of the run's clock (default 2000; simulated time in lockstep).
            pub startup_grace_ms: u64,
            $(#[$margin_meta])*
            pub joint_range_margin_mrad: u64,
        }

        impl ::core::default::Default for $safety {
            fn default() -> Self {
                Self {
                    joint_state_max_age_ms: $joint_state,
                    $goal: $goal_default,
                    startup_grace_ms: 2000,
                    joint_range_margin_mrad: $margin,
                }
            }
        }

        impl $crate::llc::LlcConfig for $config {
            const GOAL_MAX_AGE_FIELD: &'static str =
                ::core::concat!("safety.", ::core::stringify!($goal));

            fn decode(text: &str) -> ::core::result::Result<Self, $crate::llc::DecodeError> {
                ::core::result::Result::Ok(::toml::from_str(text)?)
            }

            fn freshness_ms(&self) -> $crate::llc::FreshnessMs {
                $crate::llc::FreshnessMs {
                    joint_state_max_age_ms: self.safety.joint_state_max_age_ms,
                    goal_max_age_ms: self.safety.$goal,
                    startup_grace_ms: self.safety.startup_grace_ms,
                }
            }

            $(
                fn check(&self, origin: &str) -> ::core::result::Result<(), $crate::RuntimeError> {
                    $check(self, origin)
                }
            )?
        }
    };
}

/// What an LLC's `run` does: set up logging from `args`, load the `--config` of `files`
/// ([`LlcConfig::load`]), then `setup` (robot description, law: its errors are the
/// caller's). With `--check` it stops there: in lockstep it also checks that the rate fits
/// the tick rate, then says `<name>: inputs valid` on stderr and returns without joining the
/// domain (nothing is created). Otherwise it joins the domain as `name`, opens the ports and
/// runs at `--rate` (else `default_rate_hz`) until SIGINT/SIGTERM or the lockstep master
/// leaves.
pub fn run_llc<C, T, E>(
    name: &str,
    args: &Args,
    files: &LlcFiles,
    default_rate_hz: f64,
    setup: impl FnOnce(&C) -> Result<T, E>,
) -> Result<RunSummary, E>
where
    C: LlcConfig,
    T: LlcTask,
    E: From<RuntimeError>,
{
    crate::init_tracing(args.log_format)?;
    let (config, core, rate) = load_llc(args, files, default_rate_hz, setup)?;
    if args.check {
        crate::eprint_quiet(format_args!("{name}: inputs valid\n"));
        return Ok(RunSummary {
            cycles: 0,
            overruns: 0,
            safe: None,
        });
    }
    let mut process = Process::new(name, args)?;
    let mut llc = LlcShell::new(process.runtime(), core, config.freshness())?;
    tracing::info!(process = name, rate_hz = rate, clock = ?args.clock, domain = %args.domain, "LLC running");
    let summary = process.run(rate, |tick, health| llc.cycle(tick, health))?;
    tracing::info!(process = name, cycles = summary.cycles, safe = ?summary.safe, "LLC stopped");
    Ok(summary)
}

/// An LLC as a node of a process that runs several ([`crate::fused`]): its process frame
/// (`status/<name>`, `system/estop`) and its shell on the shared runtime, and its rate.
pub struct LlcNode<T: LlcTask> {
    /// The node's process frame on the shared runtime.
    pub process: Process,
    /// The ports and the law: [`LlcShell::cycle`] is what runs each period.
    pub shell: LlcShell<T>,
    /// The cycle rate, Hz (`--rate`, else the binary's default).
    pub rate_hz: f64,
}

impl<T: LlcTask + Debug> Debug for LlcNode<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LlcNode")
            .field("process", &self.process)
            .field("shell", &self.shell)
            .field("rate_hz", &self.rate_hz)
            .finish()
    }
}

/// What [`run_llc`] does up to joining the domain, then the node on `rt` instead of a
/// process of its own: the same config, set-up and checks, the same shell.
pub fn llc_node<C, T, E>(
    name: &str,
    args: &Args,
    files: &LlcFiles,
    default_rate_hz: f64,
    rt: &Runtime,
    stop: crate::StopFlag,
    setup: impl FnOnce(&C) -> Result<T, E>,
) -> Result<LlcNode<T>, E>
where
    C: LlcConfig,
    T: LlcTask,
    E: From<RuntimeError>,
{
    let (config, core, rate_hz) = load_llc(args, files, default_rate_hz, setup)?;
    let process = Process::on_runtime(name, args, rt, stop)?;
    let shell = LlcShell::new(process.runtime(), core, config.freshness())?;
    Ok(LlcNode {
        process,
        shell,
        rate_hz,
    })
}

/// The config of `files` ([`LlcConfig::load`]), then `setup` on it, and the rate (which, in
/// lockstep, must fit the tick rate).
fn load_llc<C, T, E>(
    args: &Args,
    files: &LlcFiles,
    default_rate_hz: f64,
    setup: impl FnOnce(&C) -> Result<T, E>,
) -> Result<(C, T, f64), E>
where
    C: LlcConfig,
    E: From<RuntimeError>,
{
    let config = C::load(files.config.as_deref())?;
    let core = setup(&config)?;
    let rate = args.rate_or(default_rate_hz);
    if args.clock == ClockMode::Lockstep {
        args.period_ticks(rate)?;
    }
    Ok((config, core, rate))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use handarm_msgs::{ArmJointState, ArmJointVelRef, PalmGoal, PalmState};

    /// A config of three numbers: the two bounds and the grace, ms; a grace over 10 s is the
    /// binary's own refusal.
    #[derive(Debug, PartialEq)]
    struct Numbers(FreshnessMs);

    impl Default for Numbers {
        fn default() -> Self {
            Self::decode("10 50 2000").expect("three numbers")
        }
    }

    impl LlcConfig for Numbers {
        const GOAL_MAX_AGE_FIELD: &'static str = "safety.goal_max_age_ms";

        fn decode(text: &str) -> Result<Self, DecodeError> {
            let v = text
                .split_whitespace()
                .map(str::parse)
                .collect::<Result<Vec<u64>, _>>()?;
            let [joint_state_max_age_ms, goal_max_age_ms, startup_grace_ms] = v[..] else {
                return Err(format!("{} numbers, not 3", v.len()).into());
            };
            Ok(Self(FreshnessMs {
                joint_state_max_age_ms,
                goal_max_age_ms,
                startup_grace_ms,
            }))
        }

        fn freshness_ms(&self) -> FreshnessMs {
            self.0
        }

        fn check(&self, origin: &str) -> Result<(), RuntimeError> {
            match self.0.startup_grace_ms {
                0..=10_000 => Ok(()),
                v => Err(RuntimeError::ConfigValue {
                    origin: origin.to_owned(),
                    field: "safety.startup_grace_ms",
                    value: v.to_string(),
                    reason: "must be <= 10000",
                }),
            }
        }
    }

    #[test]
    fn a_zero_freshness_bound_is_refused_naming_the_field() {
        let e = Numbers::parse("0 50 100", "a.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "config a.toml: field `safety.joint_state_max_age_ms` = 0: must be > 0"
        );
        let e = Numbers::parse("10 0 100", "b.toml").unwrap_err();
        assert!(
            matches!(e, RuntimeError::ConfigValue { field: "safety.goal_max_age_ms", ref origin, .. } if origin == "b.toml"),
            "{e:?}"
        );
    }

    #[test]
    fn the_binarys_own_check_runs_after_the_bounds() {
        let e = Numbers::parse("10 50 20000", "c.toml").unwrap_err();
        assert!(e.to_string().contains("safety.startup_grace_ms"), "{e}");
        let e = Numbers::parse("0 50 20000", "c.toml").unwrap_err();
        assert!(e.to_string().contains("joint_state_max_age_ms"), "{e}");
    }

    #[test]
    fn a_decoder_error_names_the_origin_and_keeps_the_decoders_message() {
        let e = Numbers::parse("10 50", "d.toml").unwrap_err();
        assert_eq!(e.to_string(), "config d.toml: invalid");
        let source = std::error::Error::source(&e).expect("the decoder's error");
        assert_eq!(source.to_string(), "2 numbers, not 3");
    }

    #[test]
    fn load_names_an_unreadable_file_and_defaults_without_one() {
        let missing = Path::new("/nonexistent/llc.toml");
        let e = Numbers::load(Some(missing)).unwrap_err();
        assert!(
            matches!(&e, RuntimeError::ConfigRead { file, .. } if file == missing),
            "{e:?}"
        );
        assert!(e.to_string().contains("/nonexistent/llc.toml"), "{e}");
        assert_eq!(Numbers::load(None).unwrap(), Numbers::default());
    }

    #[test]
    fn freshness_is_the_bounds_in_ns() {
        let f = Numbers::parse("7 60 1500", "e").unwrap().freshness();
        assert_eq!(
            f,
            Freshness {
                joint_state_max_age_ns: 7_000_000,
                goal_max_age_ns: 60_000_000,
                startup_grace_ns: 1_500_000_000,
            }
        );
    }

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        files: LlcFiles,
    }

    #[test]
    fn llc_files_take_the_three_flags_and_fall_back_to_the_shipped_robot() {
        let shipped = || (PathBuf::from("u.urdf"), PathBuf::from("t.toml"));
        let c = Cli::parse_from(["x"]);
        assert_eq!(c.files, LlcFiles::default());
        assert_eq!(c.files.robot_or(|| shipped().0, || shipped().1), shipped());
        let c = Cli::parse_from([
            "x",
            "--robot-urdf",
            "a.urdf",
            "--robot-tendons",
            "a.toml",
            "--config",
            "c.toml",
        ]);
        assert_eq!(c.files.config, Some(PathBuf::from("c.toml")));
        assert_eq!(
            c.files.robot_or(|| shipped().0, || shipped().1),
            (PathBuf::from("a.urdf"), PathBuf::from("a.toml"))
        );
    }

    /// An LLC that holds: enough of a task for [`run_llc`].
    #[derive(Debug)]
    struct Still;

    impl LlcTask for Still {
        type JointState = ArmJointState;
        type Goal = PalmGoal;
        type Command = ArmJointVelRef;
        type State = PalmState;
        type Outputs = ();

        fn topics(&self, names: &ServiceNames) -> LlcTopics {
            let topic = |path: &str| format!("{}/still/{path}", names.domain());
            LlcTopics {
                joint_state_kind: InputKind::Peer,
                joint_state: topic("q"),
                goal: topic("goal"),
                command: topic("q_dot"),
                state: topic("pose"),
            }
        }

        fn step(&mut self, _: Option<ArmJointState>, _: Option<PalmGoal>, _: f64, _: &mut Health) {}

        fn command(&self, _: &()) -> ArmJointVelRef {
            ArmJointVelRef::default()
        }

        fn state(&self, _: &()) -> Option<PalmState> {
            None
        }
    }

    /// `--check`: the config is loaded and set-up runs, then `run_llc` returns at once
    /// without joining the domain (a joining run would never return here).
    #[test]
    fn check_returns_after_set_up_without_joining_the_domain() {
        let domain = format!("t{}-llccheck", std::process::id());
        let file = std::env::temp_dir().join(format!("{domain}.cfg"));
        std::fs::write(&file, "20 60 100").unwrap();
        let mut args = Args::with_domain(&domain);
        args.check = true;
        args.clock = ClockMode::Lockstep;
        let files = LlcFiles {
            config: Some(file.clone()),
            ..LlcFiles::default()
        };
        let mut seen = None;
        let summary = run_llc(&domain, &args, &files, 500.0, |c: &Numbers| {
            seen = Some(c.freshness());
            Ok::<_, RuntimeError>(Still)
        });
        let _ = std::fs::remove_file(&file);
        assert_eq!(summary.unwrap().cycles, 0);
        assert_eq!(seen.map(|f| f.goal_max_age_ns), Some(60_000_000));
        assert_eq!(crate::domain_files(&domain), Vec::<String>::new());
    }
}
