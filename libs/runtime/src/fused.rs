//! The in-process executor (docs/DESIGN.md, "One-process mode"): the lockstep participants
//! of a run as nodes of one process and one thread, each called directly when its period
//! divides the tick instead of being rung on the doorbell board.
//!
//! Every node keeps what it has in a process of its own: its [`Process`] frame
//! (`status/<name>`, `system/estop`, [`Health`]) on the process's one [`Runtime`], its
//! ports, and the cycle function its process runs; a due node's cycle is
//! [`Process::lockstep_cycle`], the very call a lockstep participant makes when its ring
//! comes. The clock master calls [`Fused::run_tick`] where it would wait for the acks (after
//! it published the sensors stamped t_k, before it reads the commands), so the lockstep's
//! input rules hold unchanged: a node's sensor inputs are at or before t_k, its peer inputs
//! strictly before t_k, and in which order the nodes of one tick run does not matter. They
//! run in the order they were added.
//!
//! A node whose cycle says [`Flow::Stop`] leaves the run (its last status goes out at once);
//! a node whose cycle fails latches SAFE (lockstep fault), leaves the run, and after that
//! tick `system/estop` goes out (cause "process died"), as the launcher raises it when a
//! process dies: the other nodes latch SAFE at their next cycle. [`Fused::failures`] names who failed and why.
//!
//! ```no_run
//! # fn main() -> Result<(), handarm_runtime::RuntimeError> {
//! use handarm_runtime::{Args, ClockMode, Flow, Fused, Process, Runtime, StopFlag};
//! let mut args = Args::with_domain("handarm");
//! args.clock = ClockMode::Lockstep;
//! args.tick_rate = 1000.0;
//! let rt = Runtime::new(&args.domain, "sim-fused")?;
//! let stop = StopFlag::from_signals()?;
//! let mut count = 0u64;
//! let mut fused = Fused::new(&rt, args.tick_ns())?;
//! let p = Process::on_runtime("counter", &args, &rt, stop.clone())?;
//! fused.add(p, 500.0, |_tick, _health| {
//!     count += 1;
//!     Ok(Flow::Continue)
//! })?;
//! for k in 0..10 {
//!     // the clock master publishes the sensors stamped t_k here
//!     fused.run_tick(k)?;
//!     // ... and reads the commands stamped <= t_k, integrates to t_(k+1)
//! }
//! fused.finish()?;
//! # Ok(()) }
//! ```

use crate::ports::{InputKind, Publisher, Subscriber};
use crate::process::{Process, RunSummary, STATS_WINDOW};
use crate::safety::{Health, NO_INPUT};
use crate::stats::CycleStats;
use crate::{ClockMode, Flow, Runtime, RuntimeError, Tick};
use handarm_msgs::codes::{EstopCause, SafeReason};
use handarm_msgs::{EStop, FixedName};

/// The name the in-process executor raises `system/estop` under.
pub const ESTOP_SOURCE: &str = "sim-fused";

/// A node's cycle function: what its process runs each period.
type Cycle<'a> = Box<dyn FnMut(&Tick, &mut Health) -> Result<Flow, RuntimeError> + 'a>;

/// Where a node is in the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeState {
    /// Due at every multiple of its period.
    Running,
    /// Its cycle said [`Flow::Stop`] (or the run ended): it has left.
    Stopped,
    /// Its cycle failed: it has left, SAFE latched.
    Failed,
}

struct Node<'a> {
    process: Process,
    name: String,
    period: u64,
    period_ns: u64,
    stats: CycleStats,
    cycle: Cycle<'a>,
    state: NodeState,
    busy_ns: u64,
}

/// A node whose cycle failed: the error its process would have exited with.
#[derive(Debug)]
pub struct NodeFailure {
    /// The node.
    pub name: String,
    /// The tick of the failing cycle.
    pub tick: u64,
    /// The error.
    pub error: RuntimeError,
}

/// What a node's run came to: its name, how it left, and its summary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeEnd {
    /// The node.
    pub name: String,
    /// How it left.
    pub state: NodeState,
    /// Cycles, SAFE reason.
    pub summary: RunSummary,
    /// Wall-clock time spent in its cycles (with the estop check and its status), ns.
    pub busy_ns: u64,
}

/// The in-process participants of a lockstep run, in their order.
pub struct Fused<'a> {
    nodes: Vec<Node<'a>>,
    failures: Vec<NodeFailure>,
    estop: Publisher<EStop>,
    /// `system/estop`, watched once per tick for every node
    estop_in: Subscriber<EStop>,
    dt_ns: u64,
}

impl std::fmt::Debug for Fused<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fused")
            .field("dt_ns", &self.dt_ns)
            .field(
                "nodes",
                &self
                    .nodes
                    .iter()
                    .map(|n| (&n.name, n.period, n.state))
                    .collect::<Vec<_>>(),
            )
            .field("failures", &self.failures)
            .finish()
    }
}

impl<'a> Fused<'a> {
    /// An executor for a clock of tick length `dt_ns`, raising `system/estop` on `rt` when a
    /// node fails.
    pub fn new(rt: &Runtime, dt_ns: u64) -> Result<Self, RuntimeError> {
        let estop = rt.names().system_estop();
        Ok(Self {
            nodes: Vec::new(),
            failures: Vec::new(),
            estop: rt.publisher::<EStop>(&estop)?,
            estop_in: rt.subscriber::<EStop>(&estop, InputKind::Sensor)?,
            dt_ns,
        })
    }

    /// Adds a node after the ones added before: its process frame (from
    /// [`Process::on_runtime`]) and the cycle function its process would run at `rate_hz`.
    /// The rate must give a whole number of ticks ([`crate::Args::period_ticks`] of the
    /// node's own arguments), and the node's `--tick-rate` must be the clock's, as a
    /// lockstep participant's ([`RuntimeError::TickRateMismatch`]).
    pub fn add(
        &mut self,
        mut process: Process,
        rate_hz: f64,
        cycle: impl FnMut(&Tick, &mut Health) -> Result<Flow, RuntimeError> + 'a,
    ) -> Result<(), RuntimeError> {
        let name = process.name().to_owned();
        let args = process.args();
        let period = u64::from(args.period_ticks(rate_hz)?);
        if args.tick_ns() != self.dt_ns {
            return Err(RuntimeError::TickRateMismatch {
                name,
                tick_rate_hz: 1e9 / args.tick_ns().max(1) as f64,
                master_tick_rate_hz: 1e9 / self.dt_ns.max(1) as f64,
            });
        }
        process.start();
        // checked once per tick for every node (run_tick), before the due nodes' cycles
        process.leave_estop_to_executor();
        self.nodes.push(Node {
            process,
            name,
            period,
            period_ns: period * self.dt_ns,
            stats: CycleStats::new(STATS_WINDOW),
            cycle: Box::new(cycle),
            state: NodeState::Running,
            busy_ns: 0,
        });
        Ok(())
    }

    /// The nodes' names, in their order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.nodes.iter().map(|n| n.name.as_str())
    }

    /// Whether a node of this name runs here.
    pub fn contains(&self, name: &str) -> bool {
        self.nodes.iter().any(|n| n.name == name)
    }

    /// How many nodes are still running.
    pub fn running(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.state == NodeState::Running)
            .count()
    }

    /// The nodes whose cycle failed, in the order they failed.
    pub fn failures(&self) -> &[NodeFailure] {
        &self.failures
    }

    /// Runs tick `k`: the cycle of every running node whose period divides `k`, in order,
    /// each with the [`Tick`] a lockstep participant gets (t_k = k dt, dt its period).
    /// `system/estop` is checked once, before the first cycle: a sample latches SAFE in each
    /// due node before its cycle, as its process checks it before each cycle. A node's
    /// failure is not this call's error (see the module docs); the error is a failure to
    /// read or raise `system/estop` or to publish a leaving node's last status.
    pub fn run_tick(&mut self, k: u64) -> Result<(), RuntimeError> {
        let t_ns = k * self.dt_ns;
        let mut failed = false;
        let estop = self.estop_in.latest()?.is_some();
        let mut now = crate::clock::monotonic_ns();
        for node in &mut self.nodes {
            if node.state != NodeState::Running || !k.is_multiple_of(node.period) {
                continue;
            }
            let tick = Tick {
                k,
                t_ns,
                dt_ns: node.period_ns,
                mode: ClockMode::Lockstep,
            };
            if estop {
                node.process.health().trip(SafeReason::Estop, NO_INPUT);
            }
            let started = now;
            let result =
                node.process
                    .lockstep_cycle_from(started, &tick, &mut node.stats, &mut *node.cycle);
            let result = match result {
                Ok((flow, ended)) => {
                    now = ended;
                    Ok(flow)
                }
                Err(e) => {
                    now = crate::clock::monotonic_ns();
                    Err(e)
                }
            };
            node.busy_ns += now.saturating_sub(started);
            match result {
                Ok(Flow::Continue) => {}
                Ok(Flow::Stop) => {
                    node.state = NodeState::Stopped;
                    let s = summary(node);
                    node.process.finish(node.period_ns, s)?;
                }
                Err(error) => {
                    // what a participant's process does on a failed cycle: SAFE, then leave
                    node.process
                        .health()
                        .trip(SafeReason::LockstepFault, NO_INPUT);
                    tracing::error!(node = %node.name, tick = k, error = %error, "node failed");
                    node.state = NodeState::Failed;
                    self.failures.push(NodeFailure {
                        name: node.name.clone(),
                        tick: k,
                        error,
                    });
                    failed = true;
                }
            }
        }
        if failed {
            // what the launcher does when a process dies; after the tick, so that every
            // other node sees it from the next tick on, whatever its place in the order
            self.estop.publish(
                t_ns,
                EStop {
                    source: FixedName::new(ESTOP_SOURCE),
                    cause: EstopCause::ProcessDied.code(),
                    ..Default::default()
                },
            )?;
        }
        Ok(())
    }

    /// Ends the run: every node still running leaves (its last status goes out). Returns how
    /// each node's run ended, in order. The nodes' ports stay open until the executor is
    /// dropped.
    pub fn finish(&mut self) -> Result<Vec<NodeEnd>, RuntimeError> {
        let mut out = Vec::with_capacity(self.nodes.len());
        for node in &mut self.nodes {
            if node.state == NodeState::Running {
                node.state = NodeState::Stopped;
                let s = summary(node);
                node.process.finish(node.period_ns, s)?;
            }
            out.push(NodeEnd {
                name: node.name.clone(),
                state: node.state,
                summary: summary(node),
                busy_ns: node.busy_ns,
            });
        }
        Ok(out)
    }
}

fn summary(node: &mut Node<'_>) -> RunSummary {
    RunSummary {
        cycles: node.stats.cycles,
        overruns: 0,
        safe: node.process.health().safe_reason(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Args, InputKind, StopFlag};
    use handarm_msgs::codes::ProcessState;
    use handarm_msgs::{ArmJointState, ProcessStatus};

    fn lockstep_args(domain: &str) -> Args {
        let mut args = Args::with_domain(domain);
        args.clock = ClockMode::Lockstep;
        args.tick_rate = 1000.0;
        args
    }

    #[test]
    fn nodes_run_when_their_period_divides_the_tick_and_peers_see_only_earlier_samples() {
        let domain = format!("fusedper-{}", std::process::id());
        let args = lockstep_args(&domain);
        let rt = Runtime::new(&domain, "sim-fused").unwrap();
        let stop = StopFlag::new();
        let topic = format!("{domain}/test/q");
        let mut out = rt.publisher::<ArmJointState>(&topic).unwrap();
        let mut peer = rt
            .subscriber::<ArmJointState>(&topic, InputKind::Peer)
            .unwrap();
        let mut fast_ticks = Vec::new();
        let mut seen = Vec::new();
        {
            let mut fused = Fused::new(&rt, args.tick_ns()).unwrap();
            // the producer at 1 kHz publishes its tick's sample; the consumer at 500 Hz,
            // added after it, runs after it in the same tick and still sees t_(k-1)
            let p = Process::on_runtime("fast", &args, &rt, stop.clone()).unwrap();
            fused
                .add(p, 1000.0, |tick, _| {
                    fast_ticks.push(tick.k);
                    out.publish_at(tick, ArmJointState::default())?;
                    Ok(Flow::Continue)
                })
                .unwrap();
            let p = Process::on_runtime("slow", &args, &rt, stop.clone()).unwrap();
            fused
                .add(p, 500.0, |tick, _| {
                    let stamp = peer.read(tick)?.map(|s| s.header.stamp_ns);
                    seen.push((tick.k, tick.dt_ns, stamp));
                    Ok(if tick.k == 4 {
                        Flow::Stop
                    } else {
                        Flow::Continue
                    })
                })
                .unwrap();
            for k in 0..7 {
                fused.run_tick(k).unwrap();
            }
            assert_eq!(fused.running(), 1);
            let ends = fused.finish().unwrap();
            assert_eq!(ends[0].summary.cycles, 7);
            assert_eq!(ends[1].summary.cycles, 3);
            assert_eq!(ends[1].state, NodeState::Stopped);
        }
        assert_eq!(fast_ticks, (0..7).collect::<Vec<_>>());
        assert_eq!(
            seen,
            [
                (0, 2_000_000, None),
                (2, 2_000_000, Some(1_000_000)),
                (4, 2_000_000, Some(3_000_000))
            ]
        );
    }

    #[test]
    fn a_failing_node_latches_safe_leaves_and_raises_estop_for_the_others() {
        let domain = format!("fusedfail-{}", std::process::id());
        let args = lockstep_args(&domain);
        let rt = Runtime::new(&domain, "sim-fused").unwrap();
        let stop = StopFlag::new();
        let mut status = rt
            .subscriber::<ProcessStatus>(&rt.names().status("other"), InputKind::Sensor)
            .unwrap();
        let mut other_safe = Vec::new();
        {
            let mut fused = Fused::new(&rt, args.tick_ns()).unwrap();
            let p = Process::on_runtime("broken", &args, &rt, stop.clone()).unwrap();
            fused
                .add(p, 1000.0, |tick, _| {
                    if tick.k == 2 {
                        return Err(RuntimeError::Cycle {
                            cycle: tick.k,
                            what: "law diverged".into(),
                        });
                    }
                    Ok(Flow::Continue)
                })
                .unwrap();
            let p = Process::on_runtime("other", &args, &rt, stop.clone()).unwrap();
            fused
                .add(p, 1000.0, |_, health| {
                    other_safe.push(health.is_safe());
                    Ok(Flow::Continue)
                })
                .unwrap();
            for k in 0..5 {
                fused.run_tick(k).unwrap();
            }
            assert_eq!(fused.failures().len(), 1);
            let f = &fused.failures()[0];
            assert_eq!((f.name.as_str(), f.tick), ("broken", 2));
            assert!(f.error.to_string().contains("law diverged"), "{}", f.error);
            assert_eq!(fused.running(), 1);
            let ends = fused.finish().unwrap();
            assert_eq!(ends[0].state, NodeState::Failed);
            assert_eq!(ends[0].summary.cycles, 2);
            assert_eq!(
                ends[0].summary.safe,
                Some((SafeReason::LockstepFault, NO_INPUT))
            );
            assert_eq!(ends[1].summary.safe, Some((SafeReason::Estop, NO_INPUT)));
            // its last status says so (read while its publisher is there)
            let last = status.latest().unwrap().copied().expect("a status");
            assert_eq!(last.state, ProcessState::Stopping.code());
            assert_eq!(last.safe_reason, SafeReason::Estop.code());
        }
        // the other node ran in tick 2 before the estop went out, SAFE from tick 3 on
        assert_eq!(other_safe, [false, false, false, true, true]);
    }

    #[test]
    fn a_node_with_another_tick_rate_is_refused() {
        let domain = format!("fusedrate-{}", std::process::id());
        let mut args = lockstep_args(&domain);
        let rt = Runtime::new(&domain, "sim-fused").unwrap();
        let mut fused = Fused::new(&rt, args.tick_ns()).unwrap();
        args.tick_rate = 2000.0;
        let p = Process::on_runtime("other-rate", &args, &rt, StopFlag::new()).unwrap();
        let err = fused.add(p, 500.0, |_, _| Ok(Flow::Continue)).unwrap_err();
        assert!(
            matches!(err, RuntimeError::TickRateMismatch { .. }),
            "{err}"
        );
        let p =
            Process::on_runtime("bad-rate", &lockstep_args(&domain), &rt, StopFlag::new()).unwrap();
        let err = fused.add(p, 300.0, |_, _| Ok(Flow::Continue)).unwrap_err();
        assert!(matches!(err, RuntimeError::Rate { .. }), "{err}");
    }
}
