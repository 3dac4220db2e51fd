//! The whole thesis task in the ideal kinematic loop (perfect LLCs): it completes with the
//! task's bounds, feed-forward off gives the ramp error |v| / (gamma_A + gamma_H), a stuck
//! arm times out with the numbers, and the summary is byte-identical for identical runs.

use crate::common::*;
use handarm_mlc_master::Status;

#[test]
fn thesis_task_completes_within_the_bounds() {
    let task = thesis_task();
    let n_phases = task.phases.len();
    let r = run(task.clone(), None, false, 120.0);
    let s = r.seq.summary();
    eprintln!("{}", s.to_json().unwrap());
    assert_eq!(r.seq.status(), Status::Done, "{:?}", s.failure);
    assert_eq!(s.result, "ok");
    assert_eq!(s.phases.len(), n_phases);
    assert!(s.phases.iter().all(|p| p.converged));
    // 4 coordinated segments: lift, rotate, rotate_back, carry, set_down
    assert_eq!(s.segments.len(), 5);
    for seg in &s.segments {
        assert!(seg.feed_forward);
        assert!(seg.max_pos_err_m < 3e-3, "{seg:?}");
        assert!(seg.max_rot_err_rad < 0.03, "{seg:?}");
    }
    assert!((s.segments[0].speed_mps - 0.02).abs() < 1e-9);
    assert!((s.segments[1].speed_radps - 0.2).abs() < 1e-9);
    assert!(s.distance_rms_m.unwrap() < 1e-3);
    assert!(s.distance_max_m.unwrap() < 1e-3);
    // home: the palm is back where it started
    let x0 = initial_state();
    assert!((r.palm.translation.vector - x0.palm.translation.vector).norm() < 1e-3);
    // the object estimate ended on the support target
    let target = r.seq.task().support_target(0.0);
    let last = r.seq.clone().freeze(r.end_t);
    assert!((last.state.object_ref.translation.vector - target.translation.vector).norm() < 1e-9);
    assert!(
        (last.state.object_est.translation.vector - target.translation.vector).norm() < 1e-3,
        "estimate {} target {}",
        last.state.object_est.translation.vector,
        target.translation.vector
    );
    assert_eq!(last.state.phase, handarm_msgs::codes::TaskPhase::Done);
    assert_eq!(last.state.grasp_closed, [false; 4]);
}

#[test]
fn feed_forward_off_gives_the_ramp_error() {
    let r = run(thesis_task(), Some(false), false, 120.0);
    let s = r.seq.summary();
    assert_eq!(r.seq.status(), Status::Done, "{:?}", s.failure);
    let lift = &s.segments[0];
    assert!(!lift.feed_forward);
    let expected = lift.speed_mps / lift.gamma_sum;
    eprintln!(
        "lift steady error {} expected {expected}",
        lift.steady_pos_err_m
    );
    assert!(
        (lift.steady_pos_err_m / expected - 1.0).abs() < 0.05,
        "{lift:?}"
    );
    let rot = &s.segments[1];
    let expected = rot.speed_radps / rot.gamma_sum;
    assert!(
        (rot.steady_rot_err_rad / expected - 1.0).abs() < 0.05,
        "{rot:?}"
    );
    // and with it on (the same run otherwise), the ramp error is gone
    let on = run(thesis_task(), Some(true), false, 120.0).seq.summary();
    assert!(on.segments[0].steady_pos_err_m < 0.05 * expected.max(lift.steady_pos_err_m));
}

#[test]
fn a_stuck_arm_times_out_in_approach_with_the_numbers() {
    let r = run(thesis_task(), None, true, 60.0);
    assert_eq!(r.seq.status(), Status::Failed);
    let s = r.seq.summary();
    assert_eq!(s.result, "failed");
    let f = s.failure.as_ref().unwrap();
    assert_eq!(f.phase, "approach");
    assert_eq!(f.reason, "timeout");
    let timeout = f.numbers["timeout_s"];
    assert_eq!(timeout, 8.0);
    assert!(f.numbers["palm_pos_err_m"] > f.numbers["pos_tol_m"]);
    assert!(f.numbers["elapsed_s"] > timeout && f.numbers["elapsed_s"] < timeout + 0.02);
    assert_eq!(s.phases.len(), 1);
    assert!(!s.phases[0].converged);
    // it stopped at the timeout: no hang
    assert!(r.end_t < timeout + 0.05);
    let json = s.to_json().unwrap();
    assert!(json.contains("\"palm_pos_err_m\""), "{json}");
}

#[test]
fn summary_json_is_byte_identical_for_identical_runs() {
    let a = run(thesis_task(), None, false, 120.0)
        .seq
        .summary()
        .to_json()
        .unwrap();
    let b = run(thesis_task(), None, false, 120.0)
        .seq
        .summary()
        .to_json()
        .unwrap();
    assert_eq!(a, b);
    let v: serde_json::Value = serde_json::from_str(&a).unwrap();
    assert_eq!(v["result"], "ok");
    assert!(v["failure"].is_null());
    assert!(v["phases"][0]["start_s"].is_number());
    assert!(v["segments"][0]["steady_pos_err_m"].is_number());
    assert!(v["distance_rms_m"].is_number());
}

#[test]
fn lagging_llcs_still_complete_within_the_bounds() {
    // LLC position gains of 20/s (arm) and 30/s (fingers): the convergence conditions and
    // timeouts of the shipped task leave room for the lower levels' lag
    let r = run_lagged(thesis_task(), None, 20.0, 30.0, 120.0);
    let s = r.seq.summary();
    eprintln!("{}", s.to_json().unwrap());
    assert_eq!(r.seq.status(), Status::Done, "{:?}", s.failure);
    for seg in &s.segments {
        assert!(seg.max_pos_err_m < 3e-3, "{seg:?}");
        assert!(seg.max_rot_err_rad < 0.03, "{seg:?}");
    }
    assert!(s.distance_rms_m.unwrap() < 1e-3);
    // and feed-forward off still shows the ramp error of the thesis, within 20 %
    let off = run_lagged(thesis_task(), Some(false), 20.0, 30.0, 120.0)
        .seq
        .summary();
    let lift = &off.segments[0];
    let expected = lift.speed_mps / lift.gamma_sum;
    assert!(
        (lift.steady_pos_err_m / expected - 1.0).abs() < 0.2,
        "{lift:?} expected {expected}"
    );
}
