//! The `llc-finger` binary as a process: the test plays vllc-finger (a kinematic finger that
//! follows `finger/<i>/joint_vel_ref` exactly) and mlc-master (a static contact-point ref,
//! sent once the first tip state arrived), under both executors.

use handarm_model::HandArm;
use handarm_msgs::codes::{ProcessState, SafeReason};
use handarm_msgs::{
    FingerJointState, FingerJointVelRef, FingertipRef, FingertipState, Header, ProcessStatus,
};
use handarm_runtime::{InputKind, LockstepMaster, Runtime, StopFlag, monotonic_ns};
use handarm_testkit::process::{ChildGuard, domain_files, unique_domain};
use nalgebra::{Vector3, Vector4};
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_llc-finger");
const T: Duration = Duration::from_secs(10);
/// The middle finger.
const I: usize = 2;

fn q0() -> Vector4<f64> {
    Vector4::new(0.0, 0.2, 0.3, 0.2)
}

/// A reachable contact-point ref at rest: the tip at q0 + (0.1, 0.2, 0.15, 0.1).
fn reference(model: &HandArm) -> FingertipRef {
    let q = q0() + Vector4::new(0.1, 0.2, 0.15, 0.1);
    let x = model.fingers[I].fk(&q).translation.vector;
    FingertipRef::new(Header::default(), I as u32, &x, &Vector3::zeros())
}

/// Distance of the tip at `q` from the ref, m.
fn tip_error(model: &HandArm, q: &Vector4<f64>, r: &FingertipRef) -> f64 {
    (model.fingers[I].fk(q).translation.vector - r.position_vec()).norm()
}

struct Ports {
    js: handarm_runtime::Publisher<FingerJointState>,
    tip_ref: handarm_runtime::Publisher<FingertipRef>,
    cmd: handarm_runtime::Subscriber<FingerJointVelRef>,
    tip: handarm_runtime::Subscriber<FingertipState>,
    status: handarm_runtime::Subscriber<ProcessStatus>,
}

fn ports(rt: &Runtime) -> Ports {
    let n = rt.names();
    Ports {
        js: rt.publisher(&n.finger_joint_state(I)).unwrap(),
        tip_ref: rt.publisher(&n.finger_tip_ref(I)).unwrap(),
        cmd: rt
            .subscriber(&n.finger_joint_vel_ref(I), InputKind::Sensor)
            .unwrap(),
        tip: rt
            .subscriber(&n.finger_tip_state(I), InputKind::Sensor)
            .unwrap(),
        status: rt
            .subscriber(&n.status("llc-finger-2"), InputKind::Sensor)
            .unwrap(),
    }
}

fn joint_state(q: &Vector4<f64>, qd: &Vector4<f64>) -> FingerJointState {
    FingerJointState::new(Header::default(), I as u32, q, qd)
}

/// Real time: the loop closes through the process and converges; when the joint state
/// stops, llc-finger latches SAFE (stale input 0) and commands zero; SIGTERM ends it cleanly
/// and the run leaves no file.
#[test]
fn realtime_tracks_then_goes_safe_when_the_joint_state_stops() {
    let d = unique_domain("fgrrt");
    // a looser freshness bound than the default, so that a loaded test machine does not trip
    // it while the loop runs; also exercises --config
    let cfg = std::env::temp_dir().join(format!("{d}.toml"));
    std::fs::write(&cfg, "[safety]\njoint_state_max_age_ms = 60\n").unwrap();
    let model = HandArm::load_shipped().unwrap();
    {
        let rt = Runtime::new(&d, "test-vllc").unwrap();
        let mut p = ports(&rt);
        let cfg_arg = cfg.display().to_string();
        let args = [
            "--domain", &d, "--finger", "2", "--rate", "500", "--config", &cfg_arg,
        ];
        let mut child = ChildGuard::spawn(EXE, &args);
        let mut q = q0();
        let mut qd = Vector4::zeros();
        let mut r: Option<FingertipRef> = None;
        let mut tracking_since: Option<Instant> = None;
        let started = Instant::now();
        let mut last = monotonic_ns();
        let mut last_ref = 0;
        while tracking_since.is_none_or(|t| t.elapsed() < Duration::from_millis(1000)) {
            assert!(started.elapsed() < T, "no tip_state from llc-finger");
            let now = monotonic_ns();
            if let Some(c) = p.cmd.latest().unwrap() {
                assert_eq!(c.finger, I as u32);
                qd = c.q_dot_ref_vec();
            }
            q += qd * ((now - last) as f64 * 1e-9);
            last = now;
            p.js.publish(now, joint_state(&q, &qd)).unwrap();
            if r.is_none()
                && let Some(s) = p.tip.latest().unwrap()
            {
                // the first tip state is the forward kinematics of the still finger
                let expected = model.fingers[I].fk(&q0()).translation.vector;
                assert!((s.position_vec() - expected).norm() < 1e-12);
                r = Some(reference(&model));
                tracking_since = Some(Instant::now());
            }
            if let Some(x) = r
                && now - last_ref >= 10_000_000
            {
                p.tip_ref.publish(now, x).unwrap();
                last_ref = now;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let r = r.unwrap();
        let err = tip_error(&model, &q, &r);
        let start = tip_error(&model, &q0(), &r);
        assert!(start > 5e-3);
        assert!(
            err < 1e-4,
            "tip error after 1 s: {err} m (started at {start} m)"
        );
        let s = *p.status.latest().unwrap().expect("status/llc-finger-2");
        assert_eq!(
            s.state,
            ProcessState::Running.code(),
            "SAFE while tracking: {s:?}"
        );

        // vllc-finger stops; the ref keeps coming
        let stopped = monotonic_ns();
        let deadline = Instant::now() + T;
        let safe = loop {
            let now = monotonic_ns();
            if now - last_ref >= 10_000_000 {
                p.tip_ref.publish(now, r).unwrap();
                last_ref = now;
            }
            if let Some(s) = p.status.latest().unwrap()
                && s.state == ProcessState::Safe.code()
            {
                break *s;
            }
            assert!(Instant::now() < deadline, "llc-finger never reported SAFE");
            std::thread::sleep(Duration::from_millis(1));
        };
        assert_eq!(safe.safe_reason, SafeReason::StaleInput.code());
        assert_eq!(safe.safe_input, 0, "input 0 is finger/2/joint_state");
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
        assert_eq!(c.q_dot_ref, [0.0; 4], "SAFE commands zero");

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
type Commands = Vec<(u64, [u64; 4])>;

/// One lockstep run of `ticks` 1 ms ticks (llc-finger every 2nd): every command and the
/// final joint angles.
fn lockstep_run(model: &HandArm, d: &str, ticks: u64) -> (Commands, Vector4<f64>) {
    let rt = Runtime::new(d, "test-vllc").unwrap();
    let mut p = ports(&rt);
    let args = [
        "--domain",
        d,
        "--clock",
        "lockstep",
        "--tick-rate",
        "1000",
        "--rate",
        "500",
        "--finger",
        "2",
    ];
    let mut child = ChildGuard::spawn(EXE, &args);
    let stop = StopFlag::new();
    let mut master = LockstepMaster::new(&rt, 1_000_000, Duration::from_secs(3)).unwrap();
    master.wait_for(&["llc-finger-2"], T, &stop).unwrap();
    let mut q = q0();
    let mut qd = Vector4::zeros();
    let mut r: Option<FingertipRef> = None;
    let mut cmds = Vec::new();
    for k in 0..ticks {
        let tick = master.tick();
        // vllc-finger is a peer: llc-finger sees this sample from its next cycle on
        p.js.publish_at(&tick, joint_state(&q, &qd)).unwrap();
        if let Some(x) = r
            && k % 10 == 0
        {
            p.tip_ref.publish_at(&tick, x).unwrap();
        }
        master.step().unwrap();
        if r.is_none() {
            r = p.tip.latest().unwrap().map(|_| reference(model));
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
        "llc-finger exits cleanly after SIGTERM"
    );
    (cmds, q)
}

/// Lockstep: one command per 2 ticks stamped t_k, the loop converges, and two runs give
/// bit-identical commands.
#[test]
fn lockstep_closed_loop_is_deterministic() {
    let model = HandArm::load_shipped().unwrap();
    let (a, qa) = lockstep_run(&model, &unique_domain("fgrls-a"), 1000);
    assert_eq!(a.len(), 500, "one command per llc-finger period");
    for (i, (stamp, _)) in a.iter().enumerate() {
        assert_eq!(*stamp, i as u64 * 2_000_000);
    }
    let r = reference(&model);
    let err = tip_error(&model, &qa, &r);
    assert!(err < 1e-5, "tip error after 1 s: {err} m");
    let (b, qb) = lockstep_run(&model, &unique_domain("fgrls-b"), 1000);
    assert_eq!(a, b, "two lockstep runs differ");
    assert_eq!(qa, qb);
}

/// A finger index past the hand fails at once, naming the argument.
#[test]
fn a_fifth_finger_is_refused() {
    let out = std::process::Command::new(EXE)
        .args(["--domain", &unique_domain("fgr5"), "--finger", "4"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--finger"), "{err}");
}
