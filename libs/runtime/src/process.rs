//! The frame of every handarm process: runtime, signals, `system/estop`, `status/<process>`
//! at 10 Hz, and the choice of executor from `--clock`.

use crate::lockstep::LockstepParticipant;
use crate::node::Runtime;
use crate::ports::{InputKind, Publisher, Subscriber};
use crate::realtime::{Flow, RealtimeExecutor, RtOptions, apply_rt};
use crate::safety::{Health, NO_INPUT};
use crate::stats::CycleStats;
use crate::{Args, ClockMode, RuntimeError, StopFlag, Tick};
use handarm_msgs::codes::{ClockModeCode, EstopCause, ProcessState, SafeReason};
use handarm_msgs::{EStop, FixedName, ProcessStatus};

/// Status samples go out every 100 ms of the run's clock (10 Hz).
pub const STATUS_PERIOD_NS: u64 = 100_000_000;
/// Timing windows hold this many cycles (enough for 10 Hz reports up to 40 kHz).
pub const STATS_WINDOW: usize = 4096;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSummary {
    /// Cycles run.
    pub cycles: u64,
    /// Deadlines missed (real-time).
    pub overruns: u64,
    /// SAFE reason and input at the end, if latched.
    pub safe: Option<(SafeReason, u32)>,
}

/// How a process watches `system/estop`.
enum EstopWatch {
    /// through its own port
    Port(Box<Subscriber<EStop>>),
    /// through its own port, opened at the first check (a runtime with in-process delivery,
    /// whose nodes an executor usually watches: [`Process::leave_estop_to_executor`])
    Later,
    /// the executor that drives its cycles checks it
    Executor,
}

/// One handarm process: its [`Runtime`], stop flag, health, and the status/estop plumbing.
///
/// ```no_run
/// # fn main() -> Result<(), handarm_runtime::RuntimeError> {
/// use handarm_runtime::{Args, Flow, InputKind, Input, Process};
/// use handarm_msgs::{ArmJointState, ArmJointVelRef};
/// let args = Args::with_domain("handarm");
/// let mut p = Process::new("llc-arm", &args)?;
/// let names = p.runtime().names().clone();
/// let sub = p.runtime().subscriber::<ArmJointState>(&names.arm_joint_state(), InputKind::Sensor)?;
/// let mut joints = Input::new(sub, 0, 10_000_000);
/// let mut out = p.runtime().publisher::<ArmJointVelRef>(&names.arm_joint_vel_ref())?;
/// p.run(500.0, |tick, health| {
///     let q = joints.read(tick, health)?.copied();
///     let cmd = match q {
///         Some(_) if !health.is_safe() => ArmJointVelRef::default(), // the control law here
///         _ => ArmJointVelRef::default(),                          // SAFE: zero velocity
///     };
///     out.publish_at(tick, cmd)?;
///     Ok(Flow::Continue)
/// })?;
/// # Ok(()) }
/// ```
pub struct Process {
    // Ports first: fields drop in order, and the runtime must go last (its drop checks
    // whether it was the domain's last node).
    status: Publisher<ProcessStatus>,
    estop: EstopWatch,
    estop_pub: Option<Publisher<EStop>>,
    rt: Runtime,
    args: Args,
    stop: StopFlag,
    name: FixedName,
    health: Health,
    last_status_ns: Option<u64>,
    state: ProcessState,
    /// lockstep: acks each tick as it begins ([`Process::observe_lockstep`])
    observer: bool,
}

impl std::fmt::Debug for Process {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Process")
            .field("rt", &self.rt)
            .field("state", &self.state)
            .finish()
    }
}

impl Process {
    /// Joins `args.domain` as `name` (cleaning up dead nodes first), installs SIGINT/SIGTERM
    /// handlers, opens `status/<name>` and `system/estop`.
    pub fn new(name: &str, args: &Args) -> Result<Self, RuntimeError> {
        // The handlers first: a SIGTERM while the node is being created (a Ctrl-C at start-up)
        // must only set the flag, never end the process with half a node record on disk.
        let stop = StopFlag::from_signals()?;
        let rt = Runtime::new(&args.domain, name)?;
        Self::on_runtime(name, args, &rt, stop)
    }

    /// One node `name` of a process that runs several ([`crate::fused`]): its
    /// `status/<name>` and `system/estop` ports on the shared runtime `rt`, stopped by the
    /// shared `stop` flag. Everything else is as [`Process::new`].
    pub fn on_runtime(
        name: &str,
        args: &Args,
        rt: &Runtime,
        stop: StopFlag,
    ) -> Result<Self, RuntimeError> {
        let rt = rt.clone();
        let names = rt.names().clone();
        let status = rt.publisher::<ProcessStatus>(&names.status(name))?;
        let estop = if rt.delivers_in_process() {
            EstopWatch::Later
        } else {
            EstopWatch::Port(Box::new(
                rt.subscriber::<EStop>(&names.system_estop(), InputKind::Sensor)?,
            ))
        };
        Ok(Self {
            rt,
            args: args.clone(),
            stop,
            name: FixedName::new(name),
            status,
            estop,
            estop_pub: None,
            health: Health::new(),
            last_status_ns: None,
            state: ProcessState::Starting,
            observer: false,
        })
    }

    /// The runtime: service names and port factories.
    pub fn runtime(&self) -> &Runtime {
        &self.rt
    }

    /// The process name (`status/<name>`).
    pub fn name(&self) -> &str {
        self.name.as_str()
    }

    /// The arguments the process was started with.
    pub fn args(&self) -> &Args {
        &self.args
    }

    /// The stop flag (set by SIGINT/SIGTERM).
    pub fn stop_flag(&self) -> &StopFlag {
        &self.stop
    }

    /// The health record (latched SAFE, clamp count).
    pub fn health(&mut self) -> &mut Health {
        &mut self.health
    }

    /// Raises `system/estop`: every process of the domain latches SAFE, this one included.
    pub fn raise_estop(&mut self, cause: EstopCause, now_ns: u64) -> Result<(), RuntimeError> {
        if self.estop_pub.is_none() {
            self.estop_pub = Some(
                self.rt
                    .publisher::<EStop>(&self.rt.names().system_estop())?,
            );
        }
        let sample = EStop {
            source: self.name,
            cause: cause.code(),
            ..Default::default()
        };
        if let Some(p) = self.estop_pub.as_mut() {
            p.publish(now_ns, sample)?;
        }
        self.health.trip(SafeReason::Estop, NO_INPUT);
        Ok(())
    }

    /// Runs `f` at `rate_hz` under the executor `--clock` selects, until `f` says
    /// [`Flow::Stop`], a signal arrives, or (lockstep) the master goes away. Before each
    /// cycle `system/estop` is checked; after it, status is published when 100 ms of the
    /// run's clock have passed.
    pub fn run<F>(&mut self, rate_hz: f64, mut f: F) -> Result<RunSummary, RuntimeError>
    where
        F: FnMut(&Tick, &mut Health) -> Result<Flow, RuntimeError>,
    {
        let period_ns = (1e9 / rate_hz).round() as u64;
        if self.args.rt {
            let granted = apply_rt(RtOptions {
                priority: self.args.rt_priority,
                cpu: self.args.cpu,
            });
            tracing::info!(?granted, "--rt applied");
        }
        self.start();
        let summary = match self.args.clock {
            ClockMode::Realtime => {
                let mut ex = RealtimeExecutor::new(rate_hz, STATS_WINDOW);
                let stop = self.stop.clone();
                ex.run(&stop, |tick, stats| {
                    let flow = self.cycle(tick, stats, period_ns, &mut f)?;
                    Ok(flow)
                })?;
                let stats = ex.stats();
                RunSummary {
                    cycles: stats.cycles,
                    overruns: stats.overruns,
                    safe: self.health.safe_reason(),
                }
            }
            ClockMode::Lockstep => {
                let period_ticks = self.args.period_ticks(rate_hz)?;
                let mut part =
                    LockstepParticipant::new(&self.rt, period_ticks, self.args.lockstep_timeout())?;
                part.expect_tick_ns(self.args.tick_ns());
                let mut stats = CycleStats::new(STATS_WINDOW);
                let stop = self.stop.clone();
                let result = (|| {
                    while let Some(clock) = part.next_tick(&stop)? {
                        let tick = part.tick_of(&clock);
                        if self.observer {
                            part.ack(&clock)?;
                        }
                        let flow = self.lockstep_cycle(&tick, &mut stats, &mut f)?;
                        if !self.observer {
                            part.ack(&clock)?;
                        }
                        if flow == Flow::Stop {
                            break;
                        }
                    }
                    Ok::<_, RuntimeError>(())
                })();
                if let Err(e) = &result {
                    self.health.trip(SafeReason::LockstepFault, NO_INPUT);
                    tracing::error!(error = %e, "lockstep failed");
                }
                // Bye on every exit path, so the master does not wait for us.
                let bye = part.bye();
                result?;
                bye?;
                RunSummary {
                    cycles: stats.cycles,
                    overruns: 0,
                    safe: self.health.safe_reason(),
                }
            }
        };
        self.finish(period_ns, summary)
    }

    /// Makes this process a lockstep observer: nothing its cycles publish is read by
    /// another process's cycle (a recorder), so [`Process::run`] acks each tick as the tick
    /// begins, before the cycle, and the master goes on while the cycle runs. The master
    /// still waits for the ack of its next due tick, which comes only once this cycle is
    /// done: a cycle never overlaps the next, and what an observer drains at a tick is at
    /// most two of its periods of samples. No effect in real time.
    pub fn observe_lockstep(&mut self) {
        self.observer = true;
    }

    /// Leaves the `system/estop` check before each cycle to the executor that drives
    /// [`Process::lockstep_cycle`] (an in-process executor checks it once per tick for all
    /// its nodes and latches SAFE in each due node, [`Health::trip`], before its cycle);
    /// the process's own `system/estop` port closes.
    pub fn leave_estop_to_executor(&mut self) {
        self.estop = EstopWatch::Executor;
    }

    /// Marks the process running (the state its status reports). [`Process::run`] calls
    /// it; so does an executor that drives [`Process::lockstep_cycle`] itself.
    pub fn start(&mut self) {
        self.state = ProcessState::Running;
    }

    /// The end of a run: marks the process stopping and publishes its last status (stamped
    /// just after the last one in lockstep, now in real time) with `summary`'s cycle count.
    /// Returns `summary`.
    pub fn finish(
        &mut self,
        period_ns: u64,
        summary: RunSummary,
    ) -> Result<RunSummary, RuntimeError> {
        self.state = ProcessState::Stopping;
        // Stamp in the run's time base: just after the last status (lockstep) or now.
        let now = match self.args.clock {
            ClockMode::Realtime => crate::clock::monotonic_ns(),
            ClockMode::Lockstep => self.last_status_ns.map_or(0, |t| t + 1),
        };
        self.publish_status(now, period_ns, &mut CycleStats::new(1), summary.cycles)?;
        Ok(summary)
    }

    /// One lockstep cycle at `tick` (its `dt_ns` the process's period): `system/estop`
    /// checked, `f` run, status published when due, the compute time and the cycle counted
    /// in `stats`. What a lockstep participant runs when its tick is due, whether the tick
    /// came from the doorbell board ([`Process::run`]) or from an in-process executor
    /// ([`crate::fused`]).
    pub fn lockstep_cycle<F>(
        &mut self,
        tick: &Tick,
        stats: &mut CycleStats,
        f: &mut F,
    ) -> Result<Flow, RuntimeError>
    where
        F: FnMut(&Tick, &mut Health) -> Result<Flow, RuntimeError> + ?Sized,
    {
        self.lockstep_cycle_from(crate::clock::monotonic_ns(), tick, stats, f)
            .map(|(flow, _)| flow)
    }

    /// [`Process::lockstep_cycle`] begun at `started_ns` (CLOCK_MONOTONIC, read by the
    /// caller, e.g. where the previous node's cycle ended); returns the flow and when the
    /// cycle ended, so that an executor running several nodes reads the clock once between
    /// two of them.
    pub fn lockstep_cycle_from<F>(
        &mut self,
        started_ns: u64,
        tick: &Tick,
        stats: &mut CycleStats,
        f: &mut F,
    ) -> Result<(Flow, u64), RuntimeError>
    where
        F: FnMut(&Tick, &mut Health) -> Result<Flow, RuntimeError> + ?Sized,
    {
        let flow = self.cycle(tick, stats, tick.dt_ns, f)?;
        let ended = crate::clock::monotonic_ns();
        stats.compute.record(ended.saturating_sub(started_ns));
        stats.cycles += 1;
        Ok((flow, ended))
    }

    fn cycle<F>(
        &mut self,
        tick: &Tick,
        stats: &mut CycleStats,
        period_ns: u64,
        f: &mut F,
    ) -> Result<Flow, RuntimeError>
    where
        F: FnMut(&Tick, &mut Health) -> Result<Flow, RuntimeError> + ?Sized,
    {
        self.check_estop()?;
        let flow = f(tick, &mut self.health)?;
        self.report(tick, stats, period_ns)?;
        Ok(flow)
    }

    /// Latches SAFE if a `system/estop` sample has arrived (unless an executor watches it).
    fn check_estop(&mut self) -> Result<(), RuntimeError> {
        if matches!(self.estop, EstopWatch::Later) {
            let service = self.rt.names().system_estop();
            self.estop = EstopWatch::Port(Box::new(
                self.rt.subscriber::<EStop>(&service, InputKind::Sensor)?,
            ));
        }
        if let EstopWatch::Port(estop) = &mut self.estop
            && estop.latest()?.is_some()
        {
            self.health.trip(SafeReason::Estop, NO_INPUT);
        }
        Ok(())
    }

    /// Publishes `status/<process>` if 100 ms of the run's clock passed since the last one
    /// (the first cycle always publishes). Executors call this; a clock master calls it
    /// itself once per tick.
    pub fn supervise(
        &mut self,
        tick: &Tick,
        stats: &mut CycleStats,
        period_ns: u64,
    ) -> Result<(), RuntimeError> {
        // a clock master drives its own loop: its first supervised tick means it runs
        if self.state == ProcessState::Starting {
            self.state = ProcessState::Running;
        }
        self.check_estop()?;
        self.report(tick, stats, period_ns)
    }

    /// Publishes the status if it is due (a cycle's end; the estop was checked before it).
    fn report(
        &mut self,
        tick: &Tick,
        stats: &mut CycleStats,
        period_ns: u64,
    ) -> Result<(), RuntimeError> {
        let due = self
            .last_status_ns
            .is_none_or(|last| tick.t_ns >= last + STATUS_PERIOD_NS);
        if due {
            self.last_status_ns = Some(tick.t_ns);
            let cycles = stats.cycles;
            self.publish_status(tick.t_ns, period_ns, stats, cycles)?;
            stats.clear_windows();
        }
        Ok(())
    }

    fn publish_status(
        &mut self,
        now_ns: u64,
        period_ns: u64,
        stats: &mut CycleStats,
        cycles: u64,
    ) -> Result<(), RuntimeError> {
        let (state, reason, input) = match self.health.safe_reason() {
            Some((r, i)) if self.state == ProcessState::Running => (ProcessState::Safe, r, i),
            Some((r, i)) => (self.state, r, i),
            None => (self.state, SafeReason::None, NO_INPUT),
        };
        let p = stats.period.summary();
        let l = stats.lateness.summary();
        let c = stats.compute.summary();
        let s = ProcessStatus {
            process: self.name,
            state: state.code(),
            safe_reason: reason.code(),
            safe_input: input,
            clock_mode: ClockModeCode::from(self.args.clock).code(),
            cycle_count: cycles,
            nominal_period_ns: period_ns,
            period_p50_ns: p.p50,
            period_p99_ns: p.p99,
            period_max_ns: p.max,
            lateness_p50_ns: l.p50,
            lateness_p99_ns: l.p99,
            lateness_max_ns: l.max,
            compute_p50_ns: c.p50,
            compute_p99_ns: c.p99,
            compute_max_ns: c.max,
            overruns: stats.overruns,
            clamp_count: self.health.clamp_count(),
            stale_mask: self.health.stale_mask(),
            ..Default::default()
        };
        self.status.publish(now_ns, s)?;
        Ok(())
    }
}
