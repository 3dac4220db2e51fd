//! The `vllc-finger` process in real-time mode against this test acting as plant-sim and
//! llc-finger: sensors and a velocity reference in, motor commands out; when the sensors
//! stop, `status/vllc-finger-1` reports SAFE (stale sensor input) within the freshness bound.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use handarm_control::vllc::{JointVector, VllcParams};
use handarm_model::HandArm;
use handarm_msgs::codes::{ProcessState, SafeReason};
use handarm_msgs::{FingerJointState, FingerJointVelRef, FingerSensors, MotorCmd, ProcessStatus};
use handarm_runtime::{InputKind, Runtime, clean_domain, monotonic_ns};
use handarm_vllc_finger::Config;

/// Kills (SIGTERM, then SIGKILL) and reaps the child when dropped.
struct ChildGuard(Option<Child>);

impl ChildGuard {
    fn term_and_wait(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let mut c = self.0.take().expect("child");
        // SAFETY: a signal to our own child, by pid.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(st) = c.try_wait().expect("try_wait") {
                return st;
            }
            if Instant::now() > deadline {
                let _ = c.kill();
                let _ = c.wait();
                panic!("vllc-finger did not stop within {timeout:?} of SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Cleans the domain's iceoryx2 files when dropped (declared before the child: drops after).
struct Domain(String);

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = clean_domain(&self.0);
    }
}

fn spawn(domain: &str) -> ChildGuard {
    let urdf = handarm_model::shipped_urdf();
    let tendons = handarm_model::shipped_toml();
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/vllc-finger.toml");
    let child = Command::new(env!("CARGO_BIN_EXE_vllc-finger"))
        .args(["--domain", domain, "--clock", "realtime", "--finger", "1"])
        .arg("--robot-urdf")
        .arg(&urdf)
        .arg("--robot-tendons")
        .arg(&tendons)
        .arg("--config")
        .arg(&config)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn vllc-finger");
    ChildGuard(Some(child))
}

#[test]
fn commands_flow_and_stale_sensors_latch_safe_within_the_bound() {
    let domain = Domain(format!("t{}-vllcproc", std::process::id()));
    let mut child = spawn(&domain.0);
    let rt = Runtime::new(&domain.0, "test-plant").expect("runtime");
    let names = rt.names().clone();
    let mut sensors = rt
        .publisher::<FingerSensors>(&names.hw_finger_sensors(1))
        .unwrap();
    let mut refs = rt
        .publisher::<FingerJointVelRef>(&names.finger_joint_vel_ref(1))
        .unwrap();
    let mut cmds = rt
        .subscriber::<MotorCmd>(&names.hw_finger_motor_cmd(1), InputKind::Sensor)
        .unwrap();
    let mut joints = rt
        .subscriber::<FingerJointState>(&names.finger_joint_state(1), InputKind::Sensor)
        .unwrap();
    let mut status = rt
        .subscriber::<ProcessStatus>(&names.status("vllc-finger-1"), InputKind::Sensor)
        .unwrap();

    // wait for the process to cycle
    let t0 = Instant::now();
    while status.latest().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no status from vllc-finger-1"
        );
        std::thread::sleep(Duration::from_millis(2));
    }

    // the law's expected motion term for the reference
    let model = HandArm::load_shipped().unwrap();
    let t = &model.tendons[1];
    let params =
        VllcParams::new(t.a, t.b, t.stiffness, t.pretension, Config::default().law).unwrap();
    let q = JointVector::new(0.0, 0.2, 0.3, 0.3);
    let alpha = params.motor_per_joint() * q; // taut: no pretension term
    let q_dot_ref = JointVector::new(0.1, -0.2, 0.3, 0.1);
    let want_ref = params.motor_velocity_ref(&q_dot_ref);

    let sample = FingerSensors {
        finger: 1,
        joint_angles: q.into(),
        motor_angles: alpha.into(),
        ..Default::default()
    };
    let vel_ref = FingerJointVelRef {
        finger: 1,
        q_dot_ref: q_dot_ref.into(),
        ..Default::default()
    };
    let mut got_cmd = None;
    let mut got_joints = None;
    let started = Instant::now();
    while started.elapsed() < Duration::from_millis(400) {
        let now = monotonic_ns();
        sensors.publish(now, sample).unwrap();
        refs.publish(now, vel_ref).unwrap();
        if let Some(c) = cmds.latest().unwrap() {
            got_cmd = Some(*c);
        }
        if let Some(j) = joints.latest().unwrap() {
            got_joints = Some(*j);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let c = got_cmd.expect("no motor_cmd from vllc-finger-1");
    assert_eq!(c.finger, 1);
    for m in 0..5 {
        assert!(
            (c.velocity_ref[m] - want_ref[m]).abs() < 1e-9,
            "motor {m}: velocity ref {} vs B+ A q_dot_ref {}",
            c.velocity_ref[m],
            want_ref[m]
        );
        // motors at rest, reference non-zero: the PID drives towards it, within the duty range
        assert!(c.voltage[m].abs() <= 1.0);
        assert!(
            c.voltage[m] * want_ref[m] >= 0.0,
            "motor {m} driven the wrong way: {c:?}"
        );
    }
    let j = got_joints.expect("no joint_state from vllc-finger-1");
    assert_eq!(j.q, <[f64; 4]>::from(q));
    let st = *status.latest().unwrap().unwrap();
    assert_eq!(st.state, ProcessState::Running.code(), "{st:?}");

    // the plant goes quiet; the reference keeps coming
    let last_sensor = Instant::now();
    let bound = Duration::from_secs_f64(Config::default().safety.sensor_max_age_s);
    let safe_at = loop {
        refs.publish(monotonic_ns(), vel_ref).unwrap();
        if let Some(s) = status.latest().unwrap()
            && s.state == ProcessState::Safe.code()
        {
            assert_eq!(s.safe_reason, SafeReason::StaleInput.code(), "{s:?}");
            assert_eq!(s.safe_input, 0, "the sensor input is input 0: {s:?}");
            assert_eq!(s.stale_mask & 1, 1, "{s:?}");
            break last_sensor.elapsed();
        }
        assert!(
            last_sensor.elapsed() < Duration::from_secs(3),
            "status never reported SAFE"
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    // latched after the bound; reported at the next 10 Hz status sample, plus scheduling slack
    assert!(
        safe_at >= bound,
        "SAFE {safe_at:?} after the last sample, before the bound {bound:?}"
    );
    assert!(
        safe_at <= bound + Duration::from_millis(100 + 50),
        "SAFE only {safe_at:?} after the last sample (bound {bound:?})"
    );
    // without sensors the loop cannot close: zero voltage
    std::thread::sleep(Duration::from_millis(20));
    let c = *cmds.latest().unwrap().unwrap();
    assert_eq!(c.voltage, [0.0; 5], "{c:?}");

    let st = child.term_and_wait(Duration::from_secs(5));
    assert!(st.success(), "vllc-finger exit status {st}");
}
