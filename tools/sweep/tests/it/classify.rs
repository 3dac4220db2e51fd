//! Classification of a finished run from its exit code, output and summary.json.

use handarm_sweep::classify::{Verdict, classify, figures};
use serde_json::{Value, json};

fn summary(result: &str) -> Value {
    json!({
        "clock": "lockstep",
        "outcome": "completed",
        "ended": if result == "ok" { "completed" } else { "task_failed" },
        "result": result,
        "task": {
            "result": result,
            "failure": if result == "ok" { Value::Null } else {
                json!({"phase": "lift", "reason": "grasp_lost", "detail": "fingertip 1 shook", "numbers": {}})
            },
        },
        "plant": {
            "sim_time_s": 31.25,
            "final_pos_err_m": 0.0012,
            "final_rot_err_rad": 0.004,
            "loaded_grasp": {
                "start_s": 6.9,
                "end_s": 26.6,
                "max_slide_m": [0.0003, 0.0009, 0.0001, 0.0],
                "slip_events": [0, 2, 1, 0],
                "min_tension_t1_t4_n": [2.84, 1.5, 4.35, null],
                "min_friction_margin_rad": 0.0497,
                "min_normal_force_n": 0.5
            },
            "truth": {
                "result": result,
                "failed": if result == "ok" { json!([]) } else { json!(["max_slide: 9.0 mm (bound 5.0 mm)"]) },
                "checks": []
            }
        }
    })
}

#[test]
fn exit_0_with_result_ok_is_ok_with_the_figures() {
    let o = classify(
        Some(0),
        "handarm-launch: summary in x\n",
        Some(&summary("ok")),
    );
    assert_eq!(o.verdict, Verdict::Ok);
    assert_eq!(o.exit_code, Some(0));
    let f = o.figures;
    assert_eq!(f.ended.as_deref(), Some("completed"));
    assert_eq!(f.sim_time_s, Some(31.25));
    assert_eq!(f.final_pos_err_m, Some(0.0012));
    assert_eq!(f.final_rot_err_rad, Some(0.004));
    assert_eq!(f.min_friction_margin_rad, Some(0.0497));
    assert_eq!(f.max_slide_m, Some(0.0009));
    assert_eq!(f.slip_events, Some(3));
    assert_eq!(f.min_tension_n, Some(1.5));
}

#[test]
fn exit_0_without_an_ok_result_is_an_error() {
    let o = classify(Some(0), "", None);
    assert_eq!(o.verdict, Verdict::Error);
    assert!(o.text.contains("result is missing"), "{}", o.text);
}

#[test]
fn exit_2_saying_cannot_hold_is_a_refusal_with_its_text() {
    let out = "handarm-launch: error: preflight (every process with --check) failed:\n\
               - process \"mlc-master\": task t.toml: the hand cannot hold the object: needs 2.9 N, has 1.7 N\n";
    let o = classify(Some(2), out, None);
    assert_eq!(o.verdict, Verdict::Refused);
    assert!(
        o.text
            .contains("cannot hold the object: needs 2.9 N, has 1.7 N"),
        "{}",
        o.text
    );
    assert!(o.text.starts_with("process \"mlc-master\": "), "{}", o.text);
}

#[test]
fn exit_2_saying_the_arm_cannot_reach_is_a_refusal() {
    let out = "handarm-launch: error: preflight (every process with --check) failed:\n\
               - process \"mlc-master\": t.toml: the arm cannot reach the palm pose of phase \
               approach at its end, the pre-grasp pose: 26.4 mm away\n";
    let o = classify(Some(2), out, None);
    assert_eq!(o.verdict, Verdict::Refused);
    assert!(o.text.contains("26.4 mm away"), "{}", o.text);
}

#[test]
fn exit_2_for_anything_else_is_an_error_with_the_output_tail() {
    let out = "handarm-launch: error: preflight failed:\n- process \"plant-sim\": scene: object.radius: unknown field\n";
    let o = classify(Some(2), out, None);
    assert_eq!(o.verdict, Verdict::Error);
    assert!(
        o.text.starts_with("exit 2: ") && o.text.contains("unknown field"),
        "{}",
        o.text
    );
}

#[test]
fn exit_1_is_a_failure_with_the_task_and_truth_reasons() {
    let o = classify(Some(1), "noise", Some(&summary("failed")));
    assert_eq!(o.verdict, Verdict::Failed);
    assert_eq!(
        o.text,
        "task: phase lift grasp_lost (fingertip 1 shook); truth: max_slide: 9.0 mm (bound 5.0 mm)"
    );
    assert_eq!(o.figures.ended.as_deref(), Some("task_failed"));
    let bare = classify(Some(1), "last words\n", None);
    assert_eq!(
        (bare.verdict, bare.text.as_str()),
        (Verdict::Failed, "last words")
    );
}

#[test]
fn a_died_process_or_a_signal_is_an_error_keeping_only_the_tail() {
    let long: String = (0..100).map(|i| format!("line {i}\n")).collect();
    let o = classify(Some(3), &long, Some(&summary("failed")));
    assert_eq!(o.verdict, Verdict::Error);
    assert!(
        o.text.contains("line 99") && !o.text.contains("line 50\n"),
        "{}",
        o.text
    );
    assert_eq!(classify(None, "x", None).verdict, Verdict::Error);
    assert_eq!(classify(Some(130), "x", None).verdict, Verdict::Error);
}

#[test]
fn a_summary_without_a_loaded_grasp_has_no_grasp_figures() {
    let f = figures(&json!({"ended": "process_died", "plant": {"missing": "plant-sim.json"}}));
    assert_eq!(f.ended.as_deref(), Some("process_died"));
    assert_eq!(
        (f.max_slide_m, f.slip_events, f.min_tension_n),
        (None, None, None)
    );
}
