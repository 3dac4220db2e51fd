//! The `llc-arm` binary as a process: the test plays plant-sim (a kinematic arm that follows
//! `arm/joint_vel_ref` exactly) and mlc-master (a static palm goal, sent once the first
//! palm state arrived), under both executors; the runs are the testkit's LLC harness, the
//! checks of the arm's own here.

use handarm_llc_arm::{ArmCore, Config};
use handarm_model::HandArm;
use handarm_msgs::codes::{EstopCause, ProcessState, SafeReason};
use handarm_msgs::{ArmJointState, EStop, FixedName, Header, PalmGoal};
use handarm_runtime::{Runtime, monotonic_ns};
use handarm_testkit::llc::{
    LlcPorts, TIMEOUT, check_mode, lockstep_twice, realtime_track_then_stop,
};
use handarm_testkit::process::{ChildGuard, unique_domain};
use nalgebra::{Vector3, Vector6};
use std::time::{Duration, Instant};

use crate::plant::{Arm, binary, goal, q0};

const EXE: &str = env!("CARGO_BIN_EXE_llc-arm");

/// The arm law as llc-arm sets it up by default.
fn core(model: &HandArm) -> ArmCore {
    ArmCore::new(model, &Config::default()).unwrap()
}

/// Distance of the palm at `q` from the goal, m.
fn palm_error(model: &HandArm, q: &Vector6<f64>, goal: &PalmGoal) -> f64 {
    let p = model.palm_chain().fk(q);
    (p.translation.vector - Vector3::from(goal.pose.position)).norm()
}

/// Real time: the loop closes through the process and converges; when the joint state
/// stops, llc-arm latches SAFE (stale input 0) and commands zero; SIGTERM ends it cleanly
/// and the run leaves no file.
#[test]
fn realtime_tracks_then_goes_safe_when_the_joint_state_stops() {
    let model = HandArm::load_shipped().unwrap();
    let core = core(&model);
    let run = realtime_track_then_stop::<Arm, 6>(
        &binary(&core),
        q0(),
        Duration::from_millis(1500),
        |_| goal(&model),
    );
    // the first palm state is the forward kinematics of the still arm
    let expected = model.palm_chain().fk(&q0());
    let first = Vector3::from(run.first_state.pose.position);
    assert!((first - expected.translation.vector).norm() < 1e-9);
    let err = palm_error(&model, &run.q, &run.goal);
    let start = palm_error(&model, &q0(), &run.goal);
    assert!(
        err < 1e-3,
        "palm error after 1.5 s: {err} m (started at {start} m)"
    );
}

/// Lockstep: one command per 2 ticks stamped t_k, the loop converges, and two runs give
/// bit-identical commands.
#[test]
fn lockstep_closed_loop_is_deterministic() {
    let model = HandArm::load_shipped().unwrap();
    let core = core(&model);
    let run = lockstep_twice::<Arm, 6>(&binary(&core), q0(), 2000, |_| goal(&model));
    let err = palm_error(&model, &run.q, &run.goal);
    let start = palm_error(&model, &q0(), &run.goal);
    assert!(
        err < 1e-5,
        "palm error after 2 s: {err} m (started at {start} m)"
    );
}

/// `system/estop` latches SAFE (reason Estop) and the commands go to zero.
#[test]
fn estop_latches_safe_and_zero_commands() {
    let d = unique_domain("armestop");
    let model = HandArm::load_shipped().unwrap();
    let core = core(&model);
    let rt = Runtime::new(&d, "test-plant").unwrap();
    let mut p = LlcPorts::open(&rt, &binary(&core));
    let mut estop = rt.publisher::<EStop>(&rt.names().system_estop()).unwrap();
    let _child = ChildGuard::spawn(EXE, &["--domain", &d]);
    let g = goal(&model);
    let started = Instant::now();
    let mut raised: Option<u64> = None;
    let mut moving = false;
    loop {
        assert!(started.elapsed() < TIMEOUT, "no SAFE after the estop");
        let now = monotonic_ns();
        p.joints
            .publish(
                now,
                ArmJointState::new(Header::default(), &q0(), &Vector6::zeros()),
            )
            .unwrap();
        p.goal.publish(now, g).unwrap();
        if let Some(c) = p.command.latest().unwrap() {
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

/// `--check` validates the config, the robot and the rate, and exits without joining the
/// domain: a bad config or rate fails naming it, good inputs pass, no file is created.
#[test]
fn check_validates_the_inputs_without_joining_the_domain() {
    let model = HandArm::load_shipped().unwrap();
    check_mode(&binary(&core(&model)));
}
