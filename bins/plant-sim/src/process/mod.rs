//! The `plant-sim` process around the [`Plant`]: command line, topics, both clock modes, the
//! actuator watchdogs, and the run summary `plant-sim.json` (docs/DESIGN.md, "Run
//! summaries and verdicts").
//!
//! Each tick k (the scene's `[sim] tick_hz`, 1 kHz; 10 integration steps of 0.1 ms each):
//! 1. publish `arm/joint_state`, `hw/finger/<i>/sensors` and `sim/truth`, stamped t_k;
//! 2. lockstep: [`LockstepMaster::step`] publishes `sim/clock` k and waits for the acks of
//!    the participants due at k (a missing ack within `--lockstep-timeout-ms` is a fault
//!    naming them); real-time: the loop runs on absolute deadlines ([`Process::run`]);
//! 3. read `arm/joint_vel_ref`, `hw/finger/<i>/motor_cmd` (stamped at or before t_k: the
//!    commands computed from the sensors of t_k) and `task/state` (only `grasp_closed`, as
//!    [`PlantInputs::open`]);
//! 4. integrate to t_(k+1) (lockstep), or to the wall-clock time (real-time: at most
//!    [`MAX_CATCHUP_TICKS`] per cycle; the rest is dropped and counted, so an overloaded
//!    machine slows the simulation down instead of spiralling).
//!
//! Watchdogs ([`CommandWatch`]): a command older than [`COMMAND_MAX_AGE_NS`], never received,
//! or with a NaN/Inf is not applied: the PUMA servo is commanded zero joint velocity and the
//! finger motors zero duty, as amplifiers with a watchdog would. plant-sim is the world: it
//! never goes SAFE; stale commands are counted and logged once per transition.
//!
//! End of a run (orderly: SIGINT/SIGTERM, `--duration` reached, every lockstep participant
//! gone): `<run-dir>/plant-sim.json` ([`RunSummary`]). When `task/state` reports the task
//! `Done` (or `Failed`) the simulation freezes at that tick (no more ticks, no more
//! integration) until the launcher stops it, so that the summary does not depend on how
//! fast the other processes are stopped: two lockstep runs give identical bytes.
//!
//! Frames: the scene's world frame (z up); with the thesis scene it is the arm base frame
//! (frame 0).
//!
//! Modules, one concern each: `cli` (the command line and the checked set-up), `watchdog`
//! (the command watchdog), `summary` (the run's extremes and `plant-sim.json`), `connected`
//! (the plant on its topics: one tick's publish, read, advance), `lockstep` and `realtime`
//! (the two run loops; [`run_fused`] is the lockstep loop with the other nodes in the same
//! process).
//!
//! [`Plant`]: crate::Plant
//! [`PlantInputs::open`]: crate::PlantInputs::open
//! [`LockstepMaster::step`]: handarm_runtime::LockstepMaster::step

mod cli;
mod connected;
mod lockstep;
mod realtime;
mod summary;
mod verdict;
mod watchdog;

use handarm_runtime::{ClockMode, Fused, Process};

pub use cli::{COMMAND_MAX_AGE_NS, Cli, POWER_ON_TIMEOUT_NS, Setup};
pub use connected::ConnectedPlant;
pub use lockstep::FAILURE_GRACE_NS;
pub use realtime::MAX_CATCHUP_TICKS;
pub use summary::{PoseJson, RunExtremes, RunSummary, SUMMARY_FILE, support_target, write_summary};
pub use verdict::{
    Check, LoadedGrasp, LoadedGraspFigures, TaskView, TruthVerdict, VerdictBounds, judge,
};
pub use watchdog::{CommandWatch, Verdict};

use crate::PlantError;

/// Process name: `status/plant-sim`, logs.
pub const PROCESS_NAME: &str = "plant-sim";

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndReason {
    /// SIGINT/SIGTERM.
    Signal,
    /// `--duration` reached.
    Duration,
    /// Every lockstep participant said bye.
    ParticipantsLeft,
    /// One-process mode: `task/state` reported the task over.
    TaskOver,
    /// One-process mode: a node failed (see [`Fused::failures`]) and the others had their
    /// grace to latch SAFE.
    NodeFailed,
    /// `--check`: the inputs were loaded and validated, nothing was run.
    Checked,
}

/// Runs the `plant-sim` process until an orderly stop; writes `plant-sim.json` into
/// `--run-dir`. A lockstep fault (a participant not acking in time) is an error naming it.
///
/// With `--check` it loads and validates the robot, the scene and the rates, builds the
/// plant once (the initial posture against the joint limits), says `plant-sim: inputs
/// valid` on stderr and returns [`EndReason::Checked`] without joining the domain.
pub fn run(cli: &Cli) -> Result<EndReason, PlantError> {
    let setup = Setup::load(cli)?;
    if cli.rt.check {
        crate::Plant::new(&setup.model, &setup.scene)?;
        handarm_runtime::eprintln_quiet!("{PROCESS_NAME}: inputs valid");
        return Ok(EndReason::Checked);
    }
    handarm_runtime::init_tracing(cli.rt.log_format)?;
    let mut p = Process::new(PROCESS_NAME, &cli.rt)?;
    let mut world = ConnectedPlant::new(&setup, p.runtime())?;
    drive(cli, &setup, &mut p, &mut world, None)
}

/// The plant as the clock master of a process that runs every node of a lockstep run
/// ([`Fused`], the one-process mode): what [`run`] does, on the process frame `p` (from
/// [`Process::on_runtime`]) and the world `world` (its ports on `p`'s runtime), with the
/// nodes of `fused` run in each tick where a lockstep master waits for the acks. The run
/// ends with the task ([`EndReason::TaskOver`]), after a node's failure
/// ([`EndReason::NodeFailed`]), on a signal or at `--duration`; `plant-sim.json` is written
/// as by [`run`].
pub fn run_fused(
    cli: &Cli,
    setup: &Setup,
    p: &mut Process,
    world: &mut ConnectedPlant,
    fused: &mut Fused<'_>,
) -> Result<EndReason, PlantError> {
    if cli.rt.clock != ClockMode::Lockstep {
        return Err(PlantError::Argument {
            flag: "--clock",
            value: "realtime".into(),
            reason: "the one-process mode runs in simulated time only (--clock lockstep)",
        });
    }
    drive(cli, setup, p, world, Some(fused))
}

/// The run loop of the clock mode, then the watchdog counts and the summary.
fn drive(
    cli: &Cli,
    setup: &Setup,
    p: &mut Process,
    world: &mut ConnectedPlant,
    fused: Option<&mut Fused<'_>>,
) -> Result<EndReason, PlantError> {
    let end = match cli.rt.clock {
        ClockMode::Lockstep => lockstep::run(cli, setup, p, world, fused)?,
        ClockMode::Realtime => realtime::run(setup, p, world)?,
    };
    for w in world.watches() {
        if w.bad_ticks() > 0 {
            tracing::info!(
                input = w.name(),
                ticks_not_applied = w.bad_ticks(),
                non_finite = w.non_finite(),
                transitions = w.transitions(),
                "command watchdog"
            );
        }
    }
    if let Some(dir) = &cli.run_dir {
        let path = write_summary(dir, &world.summary())?;
        tracing::info!(path = %path.display(), "run summary written");
    }
    Ok(end)
}
