//! The launcher on the bus: raises `system/estop` when a child dies, follows `status/<name>`
//! of every child and `task/state` of mlc-master to show progress (phase, simulated time,
//! real-time factor), and keeps the last loop statistics of every process for the summary.
//!
//! The monitor only reads newest samples; it is no lockstep participant, so it never slows
//! or changes a run.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use handarm_msgs::codes::{EstopCause, ProcessState, SafeReason, TaskPhase};
use handarm_msgs::{EStop, FixedName, ProcessStatus, TaskState};
use handarm_runtime::{InputKind, Publisher, Runtime, Subscriber, monotonic_ns};
use serde::Serialize;

use crate::LaunchError;
use crate::supervisor::RunHooks;

/// How often the progress line is printed.
const PROGRESS_EVERY: Duration = Duration::from_secs(2);

/// Between raising estop and stopping the survivors.
const ESTOP_GRACE: Duration = Duration::from_millis(250);

/// Loop statistics of one process, as last reported on `status/<name>`, with the worst
/// lateness p99 over the whole run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LoopStats {
    /// cycles run
    pub cycles: u64,
    /// nominal rate, Hz
    pub nominal_hz: f64,
    /// achieved rate from the median period, Hz (real-time) or the nominal one (lockstep)
    pub achieved_hz: f64,
    /// worst window lateness p99 seen, microseconds
    pub lateness_p99_us: f64,
    /// worst window lateness max seen, microseconds
    pub lateness_max_us: f64,
    /// worst window compute-time p99 seen, microseconds
    pub compute_p99_us: f64,
    /// deadlines missed
    pub overruns: u64,
    /// commands clamped to limits
    pub clamps: u64,
    /// last state: running, safe, ...
    pub state: String,
    /// SAFE reason, if latched
    pub safe_reason: Option<String>,
}

struct Watched {
    name: String,
    sub: Subscriber<ProcessStatus>,
    stats: LoopStats,
    seen: bool,
}

/// Progress of the task as last seen on `task/state`.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    /// phase index and kind name
    pub phase: Option<(u32, String)>,
    /// simulated time since the first task/state sample, s
    pub sim_time_s: f64,
}

/// The launcher's bus participant.
pub struct Monitor {
    // Ports before the runtime: the runtime must drop last.
    estop: Publisher<EStop>,
    task: Subscriber<TaskState>,
    watched: Vec<Watched>,
    _rt: Runtime,
    first_stamp: Option<u64>,
    started: Instant,
    last_print: Instant,
    progress: Progress,
    echo: bool,
    /// end the run when task/state says the task is done or failed (a host of a split run
    /// without mlc-master)
    ends_with_task: bool,
    task_ended: bool,
}

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Monitor")
            .field("processes", &self.watched.len())
            .finish()
    }
}

fn phase_name(code: u32) -> String {
    match TaskPhase::try_from(code) {
        Ok(p) => format!("{p:?}").to_lowercase(),
        Err(_) => format!("phase code {code}"),
    }
}

impl Monitor {
    /// Joins `domain` as `launcher` (cleaning what dead nodes of an earlier run left) and
    /// subscribes to the status of every named process.
    pub fn new(domain: &str, processes: &[String], echo: bool) -> Result<Monitor, LaunchError> {
        let bus = |e: handarm_runtime::RuntimeError| LaunchError::Bus {
            what: e.to_string(),
        };
        let rt = Runtime::new(domain, "launcher").map_err(bus)?;
        let names = rt.names().clone();
        let estop = rt.publisher::<EStop>(&names.system_estop()).map_err(bus)?;
        let task = rt
            .subscriber::<TaskState>(&names.task_state(), InputKind::Sensor)
            .map_err(bus)?;
        let mut watched = Vec::new();
        for p in processes {
            let sub = rt
                .subscriber::<ProcessStatus>(&names.status(p), InputKind::Sensor)
                .map_err(bus)?;
            watched.push(Watched {
                name: p.clone(),
                sub,
                stats: LoopStats::default(),
                seen: false,
            });
        }
        Ok(Monitor {
            estop,
            task,
            watched,
            _rt: rt,
            first_stamp: None,
            started: Instant::now(),
            last_print: Instant::now(),
            progress: Progress::default(),
            echo,
            ends_with_task: false,
            task_ended: false,
        })
    }

    /// Drains every subscription, updating loop statistics and progress.
    pub fn update(&mut self) {
        for w in &mut self.watched {
            // A bus error here only costs a progress update; the supervisor decides the run.
            let Ok(Some(s)) = w.sub.latest() else {
                continue;
            };
            let s = *s;
            w.seen = true;
            let st = &mut w.stats;
            st.cycles = s.cycle_count;
            st.nominal_hz = if s.nominal_period_ns > 0 {
                1e9 / s.nominal_period_ns as f64
            } else {
                0.0
            };
            st.achieved_hz = if s.period_p50_ns > 0 {
                1e9 / s.period_p50_ns as f64
            } else {
                st.nominal_hz
            };
            st.lateness_p99_us = st.lateness_p99_us.max(s.lateness_p99_ns as f64 / 1e3);
            st.lateness_max_us = st.lateness_max_us.max(s.lateness_max_ns as f64 / 1e3);
            st.compute_p99_us = st.compute_p99_us.max(s.compute_p99_ns as f64 / 1e3);
            st.overruns = s.overruns;
            st.clamps = s.clamp_count;
            st.state = ProcessState::try_from(s.state)
                .map(|p| format!("{p:?}").to_lowercase())
                .unwrap_or_else(|_| format!("state code {}", s.state));
            st.safe_reason = match SafeReason::try_from(s.safe_reason) {
                Ok(SafeReason::None) => None,
                Ok(r) => Some(format!("{r:?}")),
                Err(_) => Some(format!("reason code {}", s.safe_reason)),
            };
        }
        if let Ok(Some(t)) = self.task.latest() {
            let stamp = t.header.stamp_ns;
            let first = *self.first_stamp.get_or_insert(stamp);
            self.progress.sim_time_s = stamp.saturating_sub(first) as f64 / 1e9;
            self.progress.phase = Some((t.phase_index, phase_name(t.phase_kind)));
            self.task_ended = TaskPhase::try_from(t.phase_kind).is_ok_and(|p| p.is_end());
        }
    }

    /// From now on the run ends when `task/state` says the task is done or failed (a host
    /// of a split run whose task runs on the other host).
    pub fn end_with_the_task(&mut self) {
        self.ends_with_task = true;
    }

    /// Progress as last seen.
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// Loop statistics of every process that reported at least once, by name.
    pub fn loop_stats(&self) -> BTreeMap<String, LoopStats> {
        self.watched
            .iter()
            .filter(|w| w.seen)
            .map(|w| (w.name.clone(), w.stats.clone()))
            .collect()
    }

    /// Processes whose status reports SAFE, with the reason.
    pub fn safe_processes(&self) -> Vec<(String, String)> {
        self.watched
            .iter()
            .filter_map(|w| {
                w.stats
                    .safe_reason
                    .as_ref()
                    .map(|r| (w.name.clone(), r.clone()))
            })
            .collect()
    }

    fn print_progress(&mut self) {
        let wall = self.started.elapsed().as_secs_f64();
        let p = &self.progress;
        let phase = p
            .phase
            .as_ref()
            .map(|(i, n)| format!("phase {} {n}", i + 1))
            .unwrap_or_else(|| "waiting for mlc-master".into());
        let rtf = if wall > 0.0 { p.sim_time_s / wall } else { 0.0 };
        crate::say!(
            "{phase}, t_sim {:.2} s, wall {:.1} s, real-time factor {:.2}x",
            p.sim_time_s,
            wall,
            rtf
        );
    }

    /// Wall-clock time since the monitor started, s.
    pub fn wall_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

impl RunHooks for Monitor {
    fn poll(&mut self) {
        self.update();
        if self.echo && self.last_print.elapsed() >= PROGRESS_EVERY {
            self.last_print = Instant::now();
            self.print_progress();
        }
    }

    fn run_ended(&mut self) -> Option<String> {
        (self.ends_with_task && self.task_ended).then(|| {
            let phase = self.progress.phase.as_ref().map(|(_, n)| n.as_str());
            format!("task/state says the task ended ({})", phase.unwrap_or("?"))
        })
    }

    fn raise_estop(&mut self, reason: &str) {
        crate::say!("raising estop: {reason}");
        let e = EStop {
            source: FixedName::new("launcher"),
            cause: EstopCause::ProcessDied.code(),
            ..Default::default()
        };
        if let Err(err) = self.estop.publish(monotonic_ns(), e) {
            crate::say!("could not publish estop: {err}");
        }
        // Give the survivors time to see it, go SAFE and report it (status is published at
        // 10 Hz) before they are stopped.
        std::thread::sleep(ESTOP_GRACE);
        self.update();
    }
}
