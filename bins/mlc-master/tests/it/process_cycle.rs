//! The process cycle through real ports in one process: the test publishes palm and
//! fingertip states with chosen stamps, runs [`MlcMaster::cycle`] on hand-made ticks and
//! reads the goals, refs and task state. Covers the wait for the first inputs, the outputs,
//! SAFE on a NaN input (frozen goals with zero velocity, the task does not advance), and
//! estop-like latches through `Health`.

use crate::common::*;
use handarm_mlc_master::{MlcMaster, SeqInput, Sequencer, TIP_STATE};
use handarm_msgs::codes::{SafeReason, TaskPhase};
use handarm_msgs::{FingertipRef, FingertipState, Header, PalmGoal, PalmState, Pose, TaskState};
use handarm_runtime::{ClockMode, Flow, Health, InputKind, Publisher, Runtime, Subscriber, Tick};

const MS: u64 = 1_000_000;

struct Rig {
    mlc: MlcMaster,
    health: Health,
    palm: Publisher<PalmState>,
    tips: Vec<Publisher<FingertipState>>,
    goal: Subscriber<PalmGoal>,
    refs: Vec<Subscriber<FingertipRef>>,
    state: Subscriber<TaskState>,
    _rt: Runtime,
}

impl Rig {
    fn new(test: &str) -> Self {
        let rt = Runtime::new(&format!("t{}mlc{test}", std::process::id()), "test").unwrap();
        let seq = Sequencer::new(thesis_task(), None).unwrap();
        let mlc = MlcMaster::new(&rt, seq, 10 * MS, 200 * MS).unwrap();
        let n = rt.names().clone();
        Self {
            mlc,
            health: Health::new(),
            palm: rt.publisher(&n.arm_palm_state()).unwrap(),
            tips: (0..4)
                .map(|i| rt.publisher(&n.finger_tip_state(i)).unwrap())
                .collect(),
            goal: rt
                .subscriber(&n.arm_palm_goal(), InputKind::Sensor)
                .unwrap(),
            refs: (0..4)
                .map(|i| {
                    rt.subscriber(&n.finger_tip_ref(i), InputKind::Sensor)
                        .unwrap()
                })
                .collect(),
            state: rt.subscriber(&n.task_state(), InputKind::Sensor).unwrap(),
            _rt: rt,
        }
    }

    fn feed(&mut self, stamp: u64, x: &SeqInput) {
        self.palm
            .publish(
                stamp,
                PalmState {
                    header: Header::default(),
                    pose: Pose::from(&x.palm),
                    twist: Default::default(),
                },
            )
            .unwrap();
        for (i, p) in self.tips.iter_mut().enumerate() {
            p.publish(
                stamp,
                FingertipState::new(Header::default(), i as u32, &x.tips[i]),
            )
            .unwrap();
        }
    }

    fn cycle(
        &mut self,
        k: u64,
        t_ns: u64,
    ) -> (Option<PalmGoal>, Vec<Option<FingertipRef>>, TaskState) {
        let (flow, out) = self.cycle_flow(k, t_ns);
        assert_eq!(flow, Flow::Continue);
        out
    }

    /// One cycle, whatever flow it returns.
    #[allow(clippy::type_complexity)]
    fn cycle_flow(
        &mut self,
        k: u64,
        t_ns: u64,
    ) -> (
        Flow,
        (Option<PalmGoal>, Vec<Option<FingertipRef>>, TaskState),
    ) {
        let tick = Tick {
            k,
            t_ns,
            dt_ns: 10 * MS,
            mode: ClockMode::Realtime,
        };
        let flow = self.mlc.cycle(&tick, &mut self.health).unwrap();
        let g = self
            .goal
            .latest()
            .unwrap()
            .copied()
            .filter(|g| g.header.stamp_ns == t_ns);
        let r = self
            .refs
            .iter_mut()
            .map(|s| {
                s.latest()
                    .unwrap()
                    .copied()
                    .filter(|r| r.header.stamp_ns == t_ns)
            })
            .collect();
        let s = *self
            .state
            .latest()
            .unwrap()
            .expect("task/state every cycle");
        assert_eq!(s.header.stamp_ns, t_ns);
        (flow, (g, r, s))
    }
}

#[test]
fn waits_for_inputs_then_runs_and_a_nan_freezes_the_goals() {
    let mut r = Rig::new("nan");
    let x0 = initial_state();
    // no inputs yet: only task/state, hand open, not SAFE (grace)
    let (g, refs, s) = r.cycle(0, 100 * MS);
    assert!(g.is_none() && refs.iter().all(Option::is_none));
    assert_eq!(s.phase_kind, TaskPhase::Approach.code());
    assert_eq!(s.grasp_closed, [0; 4]);
    assert!(!r.health.is_safe());
    // inputs: the approach starts, goals go out for every finger
    let mut t = 110 * MS;
    let mut last_goal = None;
    for k in 1..50 {
        r.feed(t - MS, &x0);
        let (g, refs, s) = r.cycle(k, t);
        let g = g.expect("palm goal every cycle");
        assert!(
            refs.iter()
                .enumerate()
                .all(|(i, f)| f.is_some_and(|f| f.finger == i as u32))
        );
        assert_eq!(s.phase_kind, TaskPhase::Approach.code());
        last_goal = Some(g);
        t += 10 * MS;
    }
    let moving = last_goal.unwrap();
    let v: f64 = moving
        .twist
        .linear
        .iter()
        .map(|x| x * x)
        .sum::<f64>()
        .sqrt();
    assert!(v > 1e-3, "the palm goal moves during the approach: {v} m/s");
    // NaN in a fingertip: SAFE, goals frozen with zero velocity, the task does not advance
    let mut bad = x0;
    bad.tips[2].y = f64::NAN;
    r.feed(t - MS, &bad);
    let (flow, (g, refs, s)) = r.cycle_flow(50, t);
    assert_eq!(
        r.health.safe_reason(),
        Some((SafeReason::NonFinite, TIP_STATE + 2))
    );
    assert_eq!(flow, Flow::Stop, "a SAFE latch ends the task at once");
    assert_eq!(s.phase_kind, TaskPhase::Failed.code());
    let failure = r.mlc.sequencer().failure().cloned().expect("a failure");
    assert_eq!(failure.reason, "safe");
    let detail = failure.detail.unwrap_or_default();
    assert!(
        detail.contains("mlc-master") && detail.contains("finger/2/tip_state (from llc-finger-2)"),
        "the failure names the input and its producer: {detail}"
    );
    let g = g.expect("frozen goal republished");
    assert_eq!(g.twist.linear, [0.0; 3]);
    assert_eq!(g.twist.angular, [0.0; 3]);
    assert!(
        refs.iter()
            .all(|f| f.is_some_and(|f| f.velocity == [0.0; 3]))
    );
    let phase_time = s.phase_time;
    for k in 51..60 {
        t += 10 * MS;
        r.feed(t - MS, &x0);
        let (flow, (g2, _, s2)) = r.cycle_flow(k, t);
        assert_eq!(flow, Flow::Stop);
        assert_eq!(g2.unwrap().pose, g.pose, "latched: the goal stays frozen");
        assert_eq!(s2.phase_time, phase_time);
        assert_eq!(s2.phase_kind, TaskPhase::Failed.code());
    }
}

#[test]
fn a_stale_palm_state_latches_safe() {
    let mut r = Rig::new("stale");
    let x0 = initial_state();
    r.feed(MS, &x0);
    r.cycle(0, 2 * MS);
    assert!(!r.health.is_safe());
    // tips keep coming, the palm does not
    for (i, p) in r.tips.iter_mut().enumerate() {
        p.publish(
            20 * MS,
            FingertipState::new(Header::default(), i as u32, &x0.tips[i]),
        )
        .unwrap();
    }
    let (flow, (g, _, s)) = r.cycle_flow(1, 21 * MS);
    assert_eq!(r.health.safe_reason(), Some((SafeReason::StaleInput, 0)));
    assert!(g.is_some_and(|g| g.twist.linear == [0.0; 3]));
    assert_eq!(flow, Flow::Stop, "a SAFE latch ends the task at once");
    assert_eq!(s.phase_kind, TaskPhase::Failed.code());
}

#[test]
fn a_timeout_ends_the_run_with_task_state_failed() {
    let mut r = Rig::new("timeout");
    let x0 = initial_state();
    let mut t = 10 * MS;
    let mut k = 0;
    // the arm never moves: the approach times out after 8 s of the run's clock
    let flow = loop {
        r.feed(t - MS, &x0);
        let tick = Tick {
            k,
            t_ns: t,
            dt_ns: 10 * MS,
            mode: ClockMode::Realtime,
        };
        let flow = r.mlc.cycle(&tick, &mut r.health).unwrap();
        if flow == Flow::Stop || k > 2000 {
            break flow;
        }
        k += 1;
        t += 10 * MS;
    };
    assert_eq!(flow, Flow::Stop);
    assert!((800..=802).contains(&k), "stopped at cycle {k}");
    let s = *r.state.latest().unwrap().unwrap();
    assert_eq!(s.header.stamp_ns, t);
    assert_eq!(s.phase_kind, TaskPhase::Failed.code());
    let f = r.mlc.sequencer().summary().failure.unwrap();
    assert_eq!(
        (f.phase.as_str(), f.reason.as_str()),
        ("approach", "timeout")
    );
    assert!(!r.health.is_safe());
}

#[test]
fn a_safe_latch_below_ends_the_task_at_once_naming_the_process() {
    let mut r = Rig::new("peersafe");
    let x0 = initial_state();
    let n = r._rt.names().clone();
    let mut status = r
        ._rt
        .publisher::<handarm_msgs::ProcessStatus>(&n.status("llc-finger-1"))
        .unwrap();
    let mut t = 10 * MS;
    for k in 0..20 {
        r.feed(t - MS, &x0);
        r.cycle(k, t);
        t += 10 * MS;
    }
    let safe = handarm_msgs::ProcessStatus {
        state: handarm_msgs::codes::ProcessState::Safe.code(),
        safe_reason: SafeReason::StaleInput.code(),
        safe_input: 0,
        ..Default::default()
    };
    status.publish(t - 5 * MS, safe).unwrap();
    r.feed(t - MS, &x0);
    let (flow, (g, _, s)) = r.cycle_flow(20, t);
    assert_eq!(
        flow,
        Flow::Stop,
        "the task ends in the cycle that sees the latch"
    );
    assert_eq!(s.phase_kind, TaskPhase::Failed.code());
    assert!(
        g.is_some_and(|g| g.twist.linear == [0.0; 3] && g.twist.angular == [0.0; 3]),
        "the goals are held still"
    );
    let failure = r.mlc.sequencer().failure().cloned().expect("a failure");
    assert_eq!(failure.reason, "safe");
    assert_eq!(
        failure.detail.as_deref(),
        Some("llc-finger-1 latched SAFE: a stale input (its input 0)")
    );
    assert!(!r.health.is_safe(), "mlc-master itself is not SAFE");
}
