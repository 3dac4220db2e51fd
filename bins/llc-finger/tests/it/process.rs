//! The `llc-finger` binary as a process: the test plays vllc-finger (a kinematic finger that
//! follows `finger/<i>/joint_vel_ref` exactly) and mlc-master (a static contact-point ref,
//! sent once the first tip state arrived), under both executors; the runs are the testkit's
//! LLC harness, the checks of the finger's own here.

use handarm_llc_finger::{Config, FingerCore, FingerVector};
use handarm_model::HandArm;
use handarm_msgs::FingertipRef;
use handarm_testkit::llc::{check_mode, lockstep_twice, realtime_track_then_stop};
use handarm_testkit::process::unique_domain;
use std::time::Duration;

use crate::plant::{Finger, binary, q0, reference};

/// The middle finger.
const I: usize = 2;

/// The law of finger I as llc-finger sets it up by default.
fn core(model: &HandArm) -> FingerCore {
    FingerCore::new(model, I, &Config::default()).unwrap()
}

/// Distance of the tip at `q` from the ref, m.
fn tip_error(model: &HandArm, q: &FingerVector, r: &FingertipRef) -> f64 {
    (model.fingers[I].fk(q).translation.vector - r.position_vec()).norm()
}

/// Real time: the loop closes through the process and converges; when the joint state
/// stops, llc-finger latches SAFE (stale input 0) and commands zero; SIGTERM ends it cleanly
/// and the run leaves no file.
#[test]
fn realtime_tracks_then_goes_safe_when_the_joint_state_stops() {
    let model = HandArm::load_shipped().unwrap();
    let core = core(&model);
    let run = realtime_track_then_stop::<Finger<I>, 4>(
        &binary(&core),
        q0(),
        Duration::from_millis(1000),
        |_| reference(&model, I),
    );
    // the first tip state is the forward kinematics of the still finger
    let expected = model.fingers[I].fk(&q0()).translation.vector;
    assert!((run.first_state.position_vec() - expected).norm() < 1e-12);
    assert_eq!(run.first_state.finger, I as u32);
    let err = tip_error(&model, &run.q, &run.goal);
    let start = tip_error(&model, &q0(), &run.goal);
    assert!(start > 5e-3);
    assert!(
        err < 1e-4,
        "tip error after 1 s: {err} m (started at {start} m)"
    );
}

/// Lockstep: one command per 2 ticks stamped t_k, the loop converges, and two runs give
/// bit-identical commands.
#[test]
fn lockstep_closed_loop_is_deterministic() {
    let model = HandArm::load_shipped().unwrap();
    let core = core(&model);
    let run = lockstep_twice::<Finger<I>, 4>(&binary(&core), q0(), 1000, |_| reference(&model, I));
    let err = tip_error(&model, &run.q, &run.goal);
    assert!(err < 1e-5, "tip error after 1 s: {err} m");
}

/// A finger index past the hand fails at once, naming the argument.
#[test]
fn a_fifth_finger_is_refused() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_llc-finger"))
        .args(["--domain", &unique_domain("fgr5"), "--finger", "4"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--finger"), "{err}");
}

/// `--check` validates the config, the robot and the rate, and exits without joining the
/// domain: a bad config or rate fails naming it, good inputs pass, no file is created.
#[test]
fn check_validates_the_inputs_without_joining_the_domain() {
    let model = HandArm::load_shipped().unwrap();
    check_mode(&binary(&core(&model)));
}
