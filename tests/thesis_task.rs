//! The thesis task (Section 5.2) end to end: every process of docs/DESIGN.md spawned by the
//! launcher from the shipped launch files, bounds read from the run's `summary.json`.

use handarm_system_tests::{Run, Scratch};

/// The thesis task's bounds (object placed on the support, tracking, fingertip distances,
/// tendons, slips, arm speed) for a lockstep run with feed-forward on.
fn assert_thesis_bounds(run: &Run) {
    let s = &run.summary;
    assert_eq!(s["task"]["result"], "ok", "task result: {:#}", s["task"]);
    // Final object pose on the support.
    let pos = run.num("/plant/final_pos_err_m");
    let rot = run.num("/plant/final_rot_err_rad");
    assert!(pos < 2e-3, "final object position error {pos} m >= 2 mm");
    assert!(
        rot < 0.02,
        "final object orientation error {rot} rad >= 0.02"
    );
    // Tracking after the first 0.5 s of every coordinated segment.
    let segs = s["task"]["segments"].as_array().expect("segments");
    assert!(!segs.is_empty(), "no coordinated segment in the summary");
    for seg in segs {
        let p = seg["max_pos_err_m"].as_f64().unwrap();
        let r = seg["max_rot_err_rad"].as_f64().unwrap();
        assert!(
            p < 3e-3,
            "segment {}: tracking error {p} m >= 3 mm",
            seg["phase"]
        );
        assert!(
            r < 0.03,
            "segment {}: tracking error {r} rad >= 0.03",
            seg["phase"]
        );
    }
    // Fingertip mutual distances during manipulation (Figs. 5.6-5.7).
    let rms = run.num("/task/distance_rms_m");
    assert!(rms < 1e-3, "fingertip distance error RMS {rms} m >= 1 mm");
    // Tendons stay tense, no slip, arm within its velocity limits.
    for (i, t) in s["plant"]["min_tension_t1_t4_n"]
        .as_array()
        .expect("min_tension_t1_t4_n")
        .iter()
        .enumerate()
    {
        let t = t.as_f64().unwrap();
        assert!(
            t > 0.0,
            "finger {i}: a T1-T4 tendon went slack (min tension {t} N)"
        );
    }
    for (i, n) in s["plant"]["slip_events"]
        .as_array()
        .expect("slip_events")
        .iter()
        .enumerate()
    {
        assert_eq!(n.as_u64(), Some(0), "finger {i}: slip events");
    }
    let v = run.num("/plant/max_arm_qdot_ratio");
    assert!(v <= 1.0, "arm joint velocity reached {v} x its limit");
    // The truth agrees, over the loaded grasp: the box held from lift to release (fingertips
    // still on it within a millimetre), tendons tense and contacts inside their cones there.
    assert_eq!(s["result"], "ok", "result: {:#}", s["plant"]["truth"]);
    assert_eq!(s["plant"]["truth"]["result"], "ok");
    let g = &s["plant"]["loaded_grasp"];
    let start = run.num("/plant/loaded_grasp/start_s");
    let end = run.num("/plant/loaded_grasp/end_s");
    let lift = s["task"]["phases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "lift")
        .expect("a lift phase");
    assert!(
        (start - lift["start_s"].as_f64().unwrap()).abs() < 0.02,
        "the loaded grasp starts with lift: {start} s"
    );
    assert!(end > start + 10.0, "loaded until release: {end} s");
    for (i, x) in g["max_slide_m"].as_array().unwrap().iter().enumerate() {
        let x = x.as_f64().unwrap();
        assert!(x < 1e-3, "finger {i} slid {x} m along the box");
    }
    let margin = run.num("/plant/loaded_grasp/min_friction_margin_rad");
    assert!(
        margin > 0.0,
        "a contact left its cone under load: {margin} rad"
    );
    for (i, t) in g["min_tension_t1_t4_n"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        if let Some(t) = t.as_f64() {
            let whole = s["plant"]["min_tension_t1_t4_n"][i].as_f64().unwrap();
            assert!(t > 0.0, "finger {i}: slack under load ({t} N)");
            assert!(
                t >= whole,
                "finger {i}: the loaded minimum {t} N is within the whole-run one {whole} N"
            );
        }
    }
}

#[test]
fn lockstep_task_meets_the_bounds_and_repeats_byte_for_byte() {
    let a = Scratch::new("lock-a");
    let run = a.launch("launch/sim-lockstep.toml", &["--quiet"]);
    run.assert_success();
    assert_thesis_bounds(&run);
    let sim = run.num("/plant/sim_time_s");
    eprintln!(
        "lockstep: {sim:.2} s simulated in {:.2} s wall, real-time factor {:.2}x",
        run.wall.as_secs_f64(),
        sim / run.wall.as_secs_f64()
    );
    a.assert_no_shm_leftovers();

    let b = Scratch::new("lock-b");
    let again = b.launch("launch/sim-lockstep.toml", &["--quiet"]);
    again.assert_success();
    let first = std::fs::read(a.run_dir().join("summary.json")).unwrap();
    let second = std::fs::read(b.run_dir().join("summary.json")).unwrap();
    assert!(
        first == second,
        "two lockstep runs gave different summaries:\n{}\n---\n{}",
        String::from_utf8_lossy(&first),
        String::from_utf8_lossy(&second)
    );
}

#[test]
fn without_feed_forward_the_ramp_error_is_v_over_gamma_sum() {
    // Section 5.1: with the reference velocity left out, the error settles at |v| / gamma.
    let s = Scratch::new("noff");
    let run = s.launch(
        "launch/sim-lockstep.toml",
        &["--quiet", "--arg", "mlc-master=--feed-forward=off"],
    );
    run.assert_success();
    let segs = run.summary["task"]["segments"]
        .as_array()
        .expect("segments");
    let lin: Vec<_> = segs
        .iter()
        .filter(|g| g["feed_forward"] == false && g["speed_mps"].as_f64().unwrap_or(0.0) > 0.0)
        .collect();
    assert!(
        !lin.is_empty(),
        "no constant-velocity segment without feed-forward: {segs:?}"
    );
    for g in lin {
        let v = g["speed_mps"].as_f64().unwrap();
        let gamma = g["gamma_sum"].as_f64().unwrap();
        let err = g["steady_pos_err_m"].as_f64().unwrap();
        let want = v / gamma;
        assert!(
            (err - want).abs() <= 0.2 * want,
            "segment {}: steady error {err} m, |v|/(gamma_A+gamma_H) = {want} m",
            g["phase"]
        );
    }
}

#[test]
fn real_time_task_completes() {
    // Real time on a shared 2-core machine: 11 processes compete with whatever else runs, so
    // the bounds are looser than in lockstep (stated here): the task completes, the object
    // ends within 5 mm / 0.05 rad of its place on the support, the tendons stay tense.
    let s = Scratch::new("rt");
    let run = s.launch("launch/sim.toml", &["--quiet"]);
    run.assert_success();
    assert_eq!(run.summary["task"]["result"], "ok");
    let pos = run.num("/plant/final_pos_err_m");
    let rot = run.num("/plant/final_rot_err_rad");
    assert!(pos < 5e-3, "real time: final position error {pos} m");
    assert!(rot < 0.05, "real time: final orientation error {rot} rad");
    for t in run.summary["plant"]["min_tension_t1_t4_n"]
        .as_array()
        .unwrap()
    {
        assert!(t.as_f64().unwrap() > 0.0, "real time: a tendon went slack");
    }
    let loops = std::fs::read_to_string(s.run_dir().join("loops.json")).unwrap();
    eprintln!("real-time loop statistics: {loops}");
    s.assert_no_shm_leftovers();
}
