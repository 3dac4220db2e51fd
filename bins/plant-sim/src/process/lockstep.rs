//! The lockstep run loop: plant-sim as the clock master ([`LockstepMaster`]). It waits for
//! the expected participants before tick 0, then per tick publishes the sensors, rings the
//! participants due, runs the state-only half of the next step while they compute, and
//! integrates once every ack is in. A task that is over holds the clock; the run ends on a
//! signal, at `--duration`, or when every participant has said bye.
//!
//! With an in-process executor ([`Fused`]: the one-process mode) the same loop runs the
//! nodes in it where it waits for the acks, beside the participants of other processes
//! (the recorder) that still come through the board; the nodes in it are not waited for
//! at registration. A task that is over then ends the run ([`EndReason::TaskOver`]), and so
//! does a node's failure, once the others had [`FAILURE_GRACE_NS`] to latch SAFE and say so
//! ([`EndReason::NodeFailed`]).

use std::time::{Duration, Instant};

use handarm_runtime::{
    CycleStats, Fused, LockstepMaster, Process, STATS_WINDOW, STATUS_PERIOD_NS, StopFlag,
    monotonic_ns,
};

use super::EndReason;
use super::cli::{Cli, Setup};
use super::connected::ConnectedPlant;
use crate::PlantError;

/// After a node of the in-process executor failed, the run goes on this long (simulated
/// time) so that the others latch SAFE on the estop and report it on their status, as the
/// launcher gives the survivors a moment when a process dies: two status periods.
pub const FAILURE_GRACE_NS: u64 = 2 * STATUS_PERIOD_NS;

/// Waits for the expected lockstep participants (names, or a count) before tick 0; those
/// that run in `fused` are there already.
fn wait_registration(
    master: &mut LockstepMaster,
    cli: &Cli,
    stop: &StopFlag,
    fused: Option<&Fused<'_>>,
) -> Result<(), PlantError> {
    let timeout = Duration::from_millis(cli.register_timeout_ms);
    let inside = |name: &str| fused.is_some_and(|f| f.contains(name));
    if !cli.expect.is_empty() {
        let names: Vec<&str> = cli
            .expect
            .iter()
            .map(String::as_str)
            .filter(|n| !inside(n))
            .collect();
        return master.wait_for(&names, timeout, stop).map_err(Into::into);
    }
    let expected = cli
        .participants
        .saturating_sub(fused.map_or(0, |f| f.names().count()));
    let start = Instant::now();
    loop {
        master.wait_for(&[], timeout, stop)?;
        let have = master.participants();
        if have.len() >= expected || stop.is_set() {
            tracing::info!(participants = ?have, "lockstep participants registered");
            return Ok(());
        }
        if start.elapsed() > timeout {
            return Err(PlantError::Registration {
                expected,
                registered: have.len(),
                names: have,
                missing: Vec::new(),
                timeout_ms: cli.register_timeout_ms,
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Runs the lockstep clock until a signal, `--duration`, or the last participant's bye;
/// with `fused`, its nodes run in each tick where the acks are awaited (module docs).
pub(super) fn run(
    cli: &Cli,
    setup: &Setup,
    p: &mut Process,
    world: &mut ConnectedPlant,
    mut fused: Option<&mut Fused<'_>>,
) -> Result<EndReason, PlantError> {
    let stop = p.stop_flag().clone();
    let tick_ns = (1e9 / f64::from(setup.tick_hz)).round() as u64;
    let mut master = LockstepMaster::new(p.runtime(), tick_ns, cli.rt.lockstep_timeout())?;
    master.set_spin(Duration::from_micros(cli.lockstep_spin_us));
    wait_registration(&mut master, cli, &stop, fused.as_deref())?;
    let had_participants =
        !master.participants().is_empty() || fused.as_ref().is_some_and(|f| f.running() > 0);
    let mut stats = CycleStats::new(STATS_WINDOW);
    let wall = Instant::now();
    let end = loop {
        if stop.is_set() {
            break EndReason::Signal;
        }
        if setup.tick_limit.is_some_and(|n| world.ticks() >= n) {
            break EndReason::Duration;
        }
        if let Some(f) = fused.as_deref() {
            if world.task_over() {
                break EndReason::TaskOver;
            }
            let k = master.tick().k;
            if f.failures()
                .first()
                .is_some_and(|e| (k - e.tick) * tick_ns >= FAILURE_GRACE_NS)
            {
                break EndReason::NodeFailed;
            }
        }
        if world.task_over() {
            // Hold the clock; keep draining the acks so byes are seen.
            master.wait_for(&[], cli.rt.lockstep_timeout(), &stop)?;
            if had_participants && master.participant_count() == 0 {
                break EndReason::ParticipantsLeft;
            }
            std::thread::sleep(Duration::from_millis(10));
            continue;
        }
        let tick = master.tick();
        // compute = publishing + reading + integrating, not the wait for the acks
        let started = monotonic_ns();
        world.publish(tick.t_ns)?;
        let published = monotonic_ns();
        // the state-only half of the tick's first step runs while the controllers compute;
        // the in-process nodes compute here
        let (_, (prepared, ran)) = master.step_with(|| {
            let t0 = monotonic_ns();
            let prepared = world.prepare().map(|()| monotonic_ns() - t0);
            let ran = match fused.as_deref_mut() {
                Some(f) => f.run_tick(tick.k),
                None => Ok(()),
            };
            (prepared, ran)
        })?;
        let prepared = prepared?;
        ran?;
        let acked = monotonic_ns();
        // byes that came with or after the acks of tick k
        master.poll()?;
        let inside = fused.as_deref().map_or(0, Fused::running);
        if had_participants && master.participant_count() == 0 && inside == 0 {
            // Everyone left. Tick k counts only if the last leaver served it.
            if master.last_bye_tick().is_some_and(|last| last >= tick.k) {
                world.read_commands(&tick)?;
                world.advance()?;
            }
            break EndReason::ParticipantsLeft;
        }
        world.read_commands(&tick)?;
        world.advance()?;
        stats
            .compute
            .record(published - started + prepared + (monotonic_ns() - acked));
        stats.cycles += 1;
        p.supervise(&tick, &mut stats, tick_ns)?;
    };
    let secs = wall.elapsed().as_secs_f64();
    let sim = world.plant().time();
    tracing::info!(
        ticks = world.ticks(),
        sim_s = sim,
        wall_s = secs,
        rtf = sim / secs.max(1e-9),
        ?end,
        "lockstep run ended"
    );
    Ok(end)
}
