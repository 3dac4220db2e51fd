//! The lockstep run loop: plant-sim as the clock master ([`LockstepMaster`]). It waits for
//! the expected participants before tick 0, then per tick publishes the sensors, rings the
//! participants due, runs the state-only half of the next step while they compute, and
//! integrates once every ack is in. A task that is over holds the clock; the run ends on a
//! signal, at `--duration`, or when every participant has said bye.

use std::time::{Duration, Instant};

use handarm_runtime::{CycleStats, LockstepMaster, Process, STATS_WINDOW, StopFlag, monotonic_ns};

use super::EndReason;
use super::cli::{Cli, Setup};
use super::connected::ConnectedPlant;
use crate::PlantError;

/// Waits for the expected lockstep participants (names, or a count) before tick 0.
fn wait_registration(
    master: &mut LockstepMaster,
    cli: &Cli,
    stop: &StopFlag,
) -> Result<(), PlantError> {
    let timeout = Duration::from_millis(cli.register_timeout_ms);
    if !cli.expect.is_empty() {
        let names: Vec<&str> = cli.expect.iter().map(String::as_str).collect();
        return master.wait_for(&names, timeout, stop).map_err(Into::into);
    }
    let start = Instant::now();
    loop {
        master.wait_for(&[], timeout, stop)?;
        let have = master.participants();
        if have.len() >= cli.participants || stop.is_set() {
            tracing::info!(participants = ?have, "lockstep participants registered");
            return Ok(());
        }
        if start.elapsed() > timeout {
            return Err(PlantError::Registration {
                expected: cli.participants,
                registered: have.len(),
                names: have,
                missing: Vec::new(),
                timeout_ms: cli.register_timeout_ms,
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Runs the lockstep clock until a signal, `--duration`, or the last participant's bye.
pub(super) fn run(
    cli: &Cli,
    setup: &Setup,
    p: &mut Process,
    world: &mut ConnectedPlant,
) -> Result<EndReason, PlantError> {
    let stop = p.stop_flag().clone();
    let tick_ns = (1e9 / f64::from(setup.tick_hz)).round() as u64;
    let mut master = LockstepMaster::new(p.runtime(), tick_ns, cli.rt.lockstep_timeout())?;
    master.set_spin(Duration::from_micros(cli.lockstep_spin_us));
    wait_registration(&mut master, cli, &stop)?;
    let had_participants = !master.participants().is_empty();
    let mut stats = CycleStats::new(STATS_WINDOW);
    let wall = Instant::now();
    let end = loop {
        if stop.is_set() {
            break EndReason::Signal;
        }
        if setup.tick_limit.is_some_and(|n| world.ticks() >= n) {
            break EndReason::Duration;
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
        // the state-only half of the tick's first step runs while the controllers compute
        let (_, prepared) = master.step_with(|| {
            let t0 = monotonic_ns();
            world.prepare().map(|()| monotonic_ns() - t0)
        })?;
        let prepared = prepared?;
        let acked = monotonic_ns();
        // byes that came with or after the acks of tick k
        master.poll()?;
        if had_participants && master.participant_count() == 0 {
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
