//! The `llc-arm` binary as a process: the test plays plant-sim (a kinematic arm that follows
//! `arm/joint_vel_ref` exactly) and mlc-master (a static palm goal, sent once the first
//! palm state arrived), under both executors.

use handarm_model::HandArm;
use handarm_msgs::codes::{EstopCause, ProcessState, SafeReason};
use handarm_msgs::{
    ArmJointState, ArmJointVelRef, EStop, FixedName, Header, PalmGoal, PalmState, Pose,
    ProcessStatus, Twist,
};
use handarm_runtime::{InputKind, LockstepMaster, Runtime, StopFlag, monotonic_ns};
use handarm_testkit::process::{ChildGuard, domain_files, unique_domain};
use nalgebra::{Vector3, Vector6};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_llc-arm");
const T: Duration = Duration::from_secs(10);

fn q0() -> Vector6<f64> {
    Vector6::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2)
}

/// A reachable palm goal at rest: the palm pose at q0 + (0.05, -0.1, 0.1, 0.05, -0.05, 0.1)
/// (about 3 cm and 0.15 rad from the start).
fn goal(model: &HandArm) -> PalmGoal {
    let q = q0() + Vector6::new(0.05, -0.1, 0.1, 0.05, -0.05, 0.1);
    PalmGoal {
        header: Header::default(),
        pose: Pose::from(&model.palm_chain().fk(&q)),
        twist: Twist::default(),
    }
}

/// Distance of the palm at `q` from the goal, m.
fn palm_error(model: &HandArm, q: &Vector6<f64>, goal: &PalmGoal) -> f64 {
    let p = model.palm_chain().fk(q);
    (p.translation.vector - Vector3::from(goal.pose.position)).norm()
}

struct Ports {
    js: handarm_runtime::Publisher<ArmJointState>,
    goal: handarm_runtime::Publisher<PalmGoal>,
    cmd: handarm_runtime::Subscriber<ArmJointVelRef>,
    palm: handarm_runtime::Subscriber<PalmState>,
    status: handarm_runtime::Subscriber<ProcessStatus>,
}

fn ports(rt: &Runtime) -> Ports {
    let n = rt.names();
    Ports {
        js: rt.publisher(&n.arm_joint_state()).unwrap(),
        goal: rt.publisher(&n.arm_palm_goal()).unwrap(),
        cmd: rt
            .subscriber(&n.arm_joint_vel_ref(), InputKind::Sensor)
            .unwrap(),
        palm: rt
            .subscriber(&n.arm_palm_state(), InputKind::Sensor)
            .unwrap(),
        status: rt
            .subscriber(&n.status("llc-arm"), InputKind::Sensor)
            .unwrap(),
    }
}

/// Real time: the loop closes through the process and converges; when the joint state
/// stops, llc-arm latches SAFE (stale input 0) and commands zero; SIGTERM ends it cleanly
/// and the run leaves no file.
#[test]
fn realtime_tracks_then_goes_safe_when_the_joint_state_stops() {
    let d = unique_domain("armrt");
    // a looser freshness bound than the default, so that a loaded test machine does not trip
    // it while the loop runs; also exercises --config
    let cfg = std::env::temp_dir().join(format!("{d}.toml"));
    std::fs::write(&cfg, "[safety]\njoint_state_max_age_ms = 60\n").unwrap();
    let model = HandArm::load_shipped().unwrap();
    {
        let rt = Runtime::new(&d, "test-plant").unwrap();
        let mut p = ports(&rt);
        let cfg_arg = cfg.display().to_string();
        let mut child = ChildGuard::spawn(
            EXE,
            &["--domain", &d, "--rate", "500", "--config", &cfg_arg],
        );
        let mut q = q0();
        let mut qd = Vector6::zeros();
        let mut goal: Option<PalmGoal> = None;
        let mut tracking_since: Option<Instant> = None;
        let started = Instant::now();
        let mut last = monotonic_ns();
        let mut last_goal = 0;
        while tracking_since.is_none_or(|t| t.elapsed() < Duration::from_millis(1500)) {
            assert!(started.elapsed() < T, "no palm_state from llc-arm");
            let now = monotonic_ns();
            if let Some(c) = p.cmd.latest().unwrap() {
                qd = c.q_dot_ref_vec();
            }
            q += qd * ((now - last) as f64 * 1e-9);
            last = now;
            p.js.publish(now, ArmJointState::new(Header::default(), &q, &qd))
                .unwrap();
            if goal.is_none()
                && let Some(s) = p.palm.latest().unwrap()
            {
                // the first palm state is the forward kinematics of the still arm
                let expected = model.palm_chain().fk(&q0());
                assert!(
                    (Vector3::from(s.pose.position) - expected.translation.vector).norm() < 1e-9
                );
                goal = Some(self::goal(&model));
                tracking_since = Some(Instant::now());
            }
            if let Some(g) = goal
                && now - last_goal >= 10_000_000
            {
                p.goal.publish(now, g).unwrap();
                last_goal = now;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let goal = goal.unwrap();
        let err = palm_error(&model, &q, &goal);
        let start = palm_error(&model, &q0(), &goal);
        assert!(
            err < 1e-3,
            "palm error after 1.5 s: {err} m (started at {start} m)"
        );
        let s = *p.status.latest().unwrap().expect("status/llc-arm");
        assert_eq!(
            s.state,
            ProcessState::Running.code(),
            "SAFE while tracking: {s:?}"
        );
        assert_eq!(s.nominal_period_ns, 2_000_000);

        // the plant stops; the goal keeps coming
        let stopped = monotonic_ns();
        let deadline = Instant::now() + T;
        let safe = loop {
            let now = monotonic_ns();
            if now - last_goal >= 10_000_000 {
                p.goal.publish(now, goal).unwrap();
                last_goal = now;
            }
            if let Some(s) = p.status.latest().unwrap()
                && s.state == ProcessState::Safe.code()
            {
                break *s;
            }
            assert!(Instant::now() < deadline, "llc-arm never reported SAFE");
            std::thread::sleep(Duration::from_millis(1));
        };
        assert_eq!(safe.safe_reason, SafeReason::StaleInput.code());
        assert_eq!(safe.safe_input, 0, "input 0 is arm/joint_state");
        assert_eq!(safe.stale_mask & 1, 1);
        // status comes at 10 Hz: SAFE shows within the bound + one status period + slack
        let shown = monotonic_ns() - stopped;
        assert!(
            shown < 1_000_000_000,
            "SAFE shown {shown} ns after the stop"
        );
        std::thread::sleep(Duration::from_millis(20));
        let c = *p.cmd.latest().unwrap().unwrap();
        assert!(
            c.header.stamp_ns > stopped + 60_000_000,
            "a command after the latch"
        );
        assert_eq!(c.q_dot_ref, [0.0; 6], "SAFE commands zero");

        child.term();
        assert!(child.wait(T).success(), "SIGTERM is an orderly stop");
    }
    let _ = std::fs::remove_file(&cfg);
    assert_eq!(
        domain_files(&d),
        Vec::<String>::new(),
        "the run left files behind"
    );
}

/// Every command of a run: (stamp, q_dot_ref bits).
type Commands = Vec<(u64, [u64; 6])>;

/// One lockstep run of `ticks` 1 ms ticks (llc-arm every 2nd): returns every command
/// (stamp, q_dot bits) and the final joint angles.
fn lockstep_run(model: &HandArm, d: &str, ticks: u64) -> (Commands, Vector6<f64>, PalmGoal) {
    let rt = Runtime::new(d, "test-plant").unwrap();
    let mut p = ports(&rt);
    let common = [
        "--domain",
        d,
        "--clock",
        "lockstep",
        "--tick-rate",
        "1000",
        "--rate",
        "500",
    ];
    let mut child = ChildGuard::spawn(EXE, &common);
    let stop = StopFlag::new();
    let mut master = LockstepMaster::new(&rt, 1_000_000, Duration::from_secs(3)).unwrap();
    master.wait_for(&["llc-arm"], T, &stop).unwrap();
    let mut q = q0();
    let mut qd = Vector6::zeros();
    let mut goal: Option<PalmGoal> = None;
    let mut cmds = Vec::new();
    for k in 0..ticks {
        let tick = master.tick();
        p.js.publish_at(&tick, ArmJointState::new(Header::default(), &q, &qd))
            .unwrap();
        if let Some(g) = goal
            && k % 10 == 0
        {
            p.goal.publish_at(&tick, g).unwrap();
        }
        master.step().unwrap();
        if goal.is_none() {
            goal = p.palm.latest().unwrap().map(|_| self::goal(model));
        }
        if let Some(c) = p.cmd.read(&tick).unwrap() {
            if cmds.last().is_none_or(|(s, _)| *s != c.header.stamp_ns) {
                cmds.push((c.header.stamp_ns, c.q_dot_ref.map(f64::to_bits)));
            }
            qd = c.q_dot_ref_vec();
        }
        q += qd * tick.dt_s();
    }
    drop(master);
    child.term();
    assert!(
        child.wait(T).success(),
        "llc-arm exits cleanly after SIGTERM"
    );
    (cmds, q, goal.expect("a palm state arrived"))
}

/// Lockstep: one command per 2 ticks stamped t_k, the loop converges, and two runs give
/// bit-identical commands.
#[test]
fn lockstep_closed_loop_is_deterministic() {
    let model = HandArm::load_shipped().unwrap();
    let (a, qa, ga) = lockstep_run(&model, &unique_domain("armls-a"), 2000);
    assert_eq!(a.len(), 1000, "one command per llc-arm period");
    for (i, (stamp, _)) in a.iter().enumerate() {
        assert_eq!(*stamp, i as u64 * 2_000_000);
    }
    assert!(
        a.iter()
            .any(|(_, v)| v.iter().any(|b| f64::from_bits(*b).abs() > 1e-3))
    );
    let err = palm_error(&model, &qa, &ga);
    let start = palm_error(&model, &q0(), &ga);
    assert!(
        err < 1e-5,
        "palm error after 2 s: {err} m (started at {start} m)"
    );
    let (b, qb, _) = lockstep_run(&model, &unique_domain("armls-b"), 2000);
    assert_eq!(a, b, "two lockstep runs differ");
    assert_eq!(qa, qb);
}

/// `system/estop` latches SAFE (reason Estop) and the commands go to zero.
#[test]
fn estop_latches_safe_and_zero_commands() {
    let d = unique_domain("armestop");
    let model = HandArm::load_shipped().unwrap();
    let rt = Runtime::new(&d, "test-plant").unwrap();
    let mut p = ports(&rt);
    let mut estop = rt.publisher::<EStop>(&rt.names().system_estop()).unwrap();
    let _child = ChildGuard::spawn(EXE, &["--domain", &d]);
    let g = goal(&model);
    let started = Instant::now();
    let mut raised: Option<u64> = None;
    let mut moving = false;
    loop {
        assert!(started.elapsed() < T, "no SAFE after the estop");
        let now = monotonic_ns();
        p.js.publish(
            now,
            ArmJointState::new(Header::default(), &q0(), &Vector6::zeros()),
        )
        .unwrap();
        p.goal.publish(now, g).unwrap();
        if let Some(c) = p.cmd.latest().unwrap() {
            if raised.is_none() && c.q_dot_ref_vec().norm() > 1e-3 {
                moving = true;
                let e = EStop {
                    source: FixedName::new("test"),
                    cause: EstopCause::Operator.code(),
                    ..Default::default()
                };
                estop.publish(now, e).unwrap();
                raised = Some(now);
            }
            if let Some(t) = raised
                && c.header.stamp_ns > t + 10_000_000
                && let Some(s) = p.status.latest().unwrap()
                && s.state == ProcessState::Safe.code()
            {
                assert_eq!(s.safe_reason, SafeReason::Estop.code());
                assert_eq!(c.q_dot_ref, [0.0; 6], "SAFE commands zero");
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(moving, "the arm tracked before the estop");
}

/// A broken config file fails at once with a message naming the file and the field.
#[test]
fn a_bad_config_fails_at_start_naming_the_problem() {
    let d = unique_domain("armcfg");
    let cfg = std::env::temp_dir().join(format!("{d}.toml"));
    std::fs::write(&cfg, "[law]\ngamma = 5.0\n[safty]\n").unwrap();
    let out = std::process::Command::new(EXE)
        .args(["--domain", &d, "--config", &cfg.display().to_string()])
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&cfg);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&cfg.display().to_string()) && err.contains("safty"),
        "{err}"
    );
}
