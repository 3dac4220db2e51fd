//! The real-time run loop: [`Process::run`] on absolute deadlines at the tick rate; each
//! cycle reads the newest commands, integrates up to the wall-clock time (at most
//! [`MAX_CATCHUP_TICKS`] ticks, the rest dropped and counted, so that an overloaded machine
//! slows the world down instead of spiralling) and publishes the sensors. With
//! `--wait-for-commands` the world holds still until every actuator has been commanded.

use handarm_runtime::{Flow, Process};

use super::EndReason;
use super::cli::{POWER_ON_TIMEOUT_NS, Setup};
use super::connected::ConnectedPlant;
use crate::PlantError;

/// Real-time mode: at most this many ticks are integrated per cycle; time beyond is dropped.
pub const MAX_CATCHUP_TICKS: u64 = 5;

/// Runs on wall-clock deadlines until a signal or `--duration`.
pub(super) fn run(
    setup: &Setup,
    p: &mut Process,
    world: &mut ConnectedPlant,
) -> Result<EndReason, PlantError> {
    let tick_ns = (1e9 / f64::from(setup.tick_hz)).round() as u64;
    let mut t0: Option<u64> = None;
    let mut dropped: u64 = 0;
    let mut failure: Option<PlantError> = None;
    let mut reached = false;
    let mut first_ns: Option<u64> = None;
    p.run(f64::from(setup.tick_hz), |tick, _health| {
        let first = *first_ns.get_or_insert(tick.t_ns);
        let step = (|| {
            world.read_commands(tick)?;
            if t0.is_none() {
                let all = world.all_commands_seen();
                let waited = tick.t_ns.saturating_sub(first);
                if !setup.wait_for_commands || all || waited > POWER_ON_TIMEOUT_NS {
                    if setup.wait_for_commands {
                        if all {
                            tracing::info!(
                                waited_ms = waited / 1_000_000,
                                "every actuator commanded: the world starts"
                            );
                        } else {
                            tracing::warn!(
                                waited_ms = waited / 1_000_000,
                                "not every actuator commanded: the world starts anyway"
                            );
                        }
                    }
                    t0 = Some(tick.t_ns);
                }
            }
            if let Some(start) = t0
                && !world.task_over()
            {
                let due = (tick.t_ns - start) / tick_ns;
                let behind = due.saturating_sub(world.ticks() + dropped);
                let mut n = behind.min(MAX_CATCHUP_TICKS);
                if let Some(limit) = setup.tick_limit {
                    n = n.min(limit.saturating_sub(world.ticks()));
                }
                if behind > MAX_CATCHUP_TICKS {
                    dropped += behind - MAX_CATCHUP_TICKS;
                    tracing::debug!(dropped, "behind wall-clock time: simulated time dropped");
                }
                for _ in 0..n {
                    world.advance()?;
                }
            }
            world.publish(tick.t_ns)
        })();
        if let Err(e) = step {
            failure = Some(e);
            return Ok(Flow::Stop);
        }
        reached = setup.tick_limit.is_some_and(|n| world.ticks() >= n);
        Ok(if reached { Flow::Stop } else { Flow::Continue })
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    if dropped > 0 {
        tracing::warn!(
            dropped_ticks = dropped,
            "simulation fell behind wall-clock time"
        );
    }
    Ok(if reached {
        EndReason::Duration
    } else {
        EndReason::Signal
    })
}
