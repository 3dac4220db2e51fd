//! `llc-finger --finger i`: the low-level controller process of finger i (thesis Section
//! 4.2, (4.58)-(4.59)), a thin shell over [`handarm_control::llc::FingerLlc`].
//!
//! Reads `finger/<i>/joint_state` (peer, from vllc-finger) and `finger/<i>/tip_ref` (peer,
//! from mlc-master: contact-point position and velocity refs, palm frame); publishes
//! `finger/<i>/joint_vel_ref` and `finger/<i>/tip_state` (contact point, palm frame) at
//! 500 Hz by default.
//!
//! - tip_state goes out from the first valid joint state on (mlc-master needs it before it
//!   sends refs).
//! - Before the first tip ref the finger holds (zero joint velocity).
//! - SAFE (stale, missing after the start-up grace, NaN/Inf or out-of-range input, a sample
//!   of another finger, estop, a failing law) is latched: zero joint velocity refs from
//!   then on; tip_state keeps going out while the joint state is valid.
//! - Commands are scaled into the URDF velocity limits (direction kept) and cut at the
//!   position limits; every clamped command is counted (`Health::count_clamps`).
//!
//! Modules: [`config`] (the `--config` TOML), [`law`] (the pure cycle, unit-tested in a
//! kinematic loop), [`LlcFinger`] (ports + the cycle the runtime calls), [`run`] (what
//! `main` does).

pub mod config;
mod error;
mod input;
pub mod law;

use std::path::PathBuf;

use handarm_model::HandArm;
use handarm_msgs::{FingerJointState, FingerJointVelRef, FingertipRef, FingertipState, Header};
use handarm_runtime::{
    Args, Flow, Health, Input, InputKind, Process, Publisher, RunSummary, Runtime, RuntimeError,
    Tick,
};

pub use config::{Config, Safety};
pub use error::LlcFingerError;
pub use input::StartupInput;
pub use law::{
    FingerCore, FingerInputs, FingerOutputs, FingerVector, JOINT_STATE, TIP_REF,
    guard_position_limits,
};

/// Default cycle rate, Hz (DESIGN.md).
pub const DEFAULT_RATE_HZ: f64 = 500.0;

/// Process name of finger `i`: `llc-finger-<i>` (status topic, lockstep participant).
pub fn process_name(finger: usize) -> String {
    format!("llc-finger-{finger}")
}

/// The command line of `llc-finger`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "llc-finger",
    about = "Finger low-level controller (thesis (4.58)-(4.59))"
)]
pub struct Cli {
    /// The shared runtime arguments (`--domain`, `--clock`, `--rate`, ...).
    #[command(flatten)]
    pub rt: Args,
    /// Finger index i (0 thumb, 1 index, 2 middle, 3 ring).
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..4))]
    pub finger: u8,
    /// Robot URDF (finger chains, limits).
    #[arg(long, default_value_os_t = handarm_model::shipped_urdf())]
    pub robot_urdf: PathBuf,
    /// Tendon/motor TOML beside the URDF (names the chain end links).
    #[arg(long, default_value_os_t = handarm_model::shipped_toml())]
    pub robot_tendons: PathBuf,
    /// Gains and safety thresholds (TOML, see `config/default.toml`); defaults if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// The ports and law of finger i: [`LlcFinger::cycle`] is the function the runtime runs.
#[derive(Debug)]
pub struct LlcFinger {
    core: FingerCore,
    joints: StartupInput<FingerJointState>,
    tip_ref: StartupInput<FingertipRef>,
    vel_ref: Publisher<FingerJointVelRef>,
    tip_state: Publisher<FingertipState>,
    last: Option<FingerOutputs>,
}

impl LlcFinger {
    /// Opens the ports of finger `core.finger()` on `rt` with the freshness bounds and
    /// start-up grace of `safety`.
    pub fn new(rt: &Runtime, core: FingerCore, safety: &Safety) -> Result<Self, RuntimeError> {
        let names = rt.names();
        let i = core.finger();
        let ms = 1_000_000;
        let grace = safety.startup_grace_ms * ms;
        let js =
            rt.subscriber::<FingerJointState>(&names.finger_joint_state(i), InputKind::Peer)?;
        let tr = rt.subscriber::<FingertipRef>(&names.finger_tip_ref(i), InputKind::Peer)?;
        Ok(Self {
            joints: StartupInput::new(
                Input::new(js, JOINT_STATE, safety.joint_state_max_age_ms * ms),
                JOINT_STATE,
                grace,
            ),
            tip_ref: StartupInput::new(
                Input::new(tr, TIP_REF, safety.tip_ref_max_age_ms * ms),
                TIP_REF,
                grace,
            ),
            vel_ref: rt.publisher::<FingerJointVelRef>(&names.finger_joint_vel_ref(i))?,
            tip_state: rt.publisher::<FingertipState>(&names.finger_tip_state(i))?,
            core,
            last: None,
        })
    }

    /// One cycle: read the guarded inputs, run the law, publish `finger/<i>/joint_vel_ref`
    /// (always: zero when holding or SAFE) and `finger/<i>/tip_state` (when the joint state
    /// is valid).
    pub fn cycle(&mut self, tick: &Tick, health: &mut Health) -> Result<Flow, RuntimeError> {
        let inputs = FingerInputs {
            joints: self.joints.read(tick, health)?,
            tip_ref: self.tip_ref.read(tick, health)?,
        };
        let out = self.core.step(&inputs, tick.dt_s(), health);
        if out.clamped {
            health.count_clamps(1);
        }
        let i = self.core.finger() as u32;
        self.vel_ref.publish_at(
            tick,
            FingerJointVelRef::new(Header::default(), i, &out.vel_ref),
        )?;
        if let Some(tip) = &out.tip {
            self.tip_state
                .publish_at(tick, FingertipState::new(Header::default(), i, tip))?;
        }
        self.last = Some(out);
        Ok(Flow::Continue)
    }

    /// The outputs of the last cycle.
    pub fn last(&self) -> Option<&FingerOutputs> {
        self.last.as_ref()
    }

    /// The law and model part.
    pub fn core(&self) -> &FingerCore {
        &self.core
    }
}

/// What `main` does: load config and robot, join the domain as `llc-finger-<i>`, run until
/// SIGINT/SIGTERM (or the lockstep master leaves).
pub fn run(cli: &Cli) -> Result<RunSummary, LlcFingerError> {
    handarm_runtime::init_tracing(cli.rt.log_format)?;
    let finger = usize::from(cli.finger);
    let config = Config::load(cli.config.as_deref())?;
    let model = HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?;
    let core = FingerCore::new(&model, finger, &config)?;
    let mut process = Process::new(&process_name(finger), &cli.rt)?;
    let mut llc = LlcFinger::new(process.runtime(), core, &config.safety)?;
    let rate = cli.rt.rate_or(DEFAULT_RATE_HZ);
    tracing::info!(finger, rate_hz = rate, clock = ?cli.rt.clock, domain = %cli.rt.domain, "llc-finger running");
    let summary = process.run(rate, |tick, health| llc.cycle(tick, health))?;
    tracing::info!(finger, cycles = summary.cycles, safe = ?summary.safe, "llc-finger stopped");
    Ok(summary)
}
