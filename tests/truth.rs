//! A run's verdict comes from the truth: a box that slips out of the grasp is never "ok",
//! the MLC sees the slip itself from the fingertips, and a SAFE latch below the MLC ends the
//! task at once, naming the process.

use std::time::{Duration, Instant};

use handarm_msgs::codes::TaskPhase;
use handarm_system_tests::{Scratch, root};

/// The lockstep launch file with the thesis scene's `from` replaced by `to`, in `s`'s folder.
fn variant(s: &Scratch, from: &str, to: &str) -> String {
    variant_with_task(s, from, to, &[])
}

/// [`variant`], the thesis task file edited by `task_edits` (from, to) too.
fn variant_with_task(s: &Scratch, from: &str, to: &str, task_edits: &[(&str, &str)]) -> String {
    let scene = std::fs::read_to_string(root().join("scenes/thesis.toml")).unwrap();
    assert!(scene.contains(from), "the thesis scene has no {from:?}");
    let scene_path = s.dir.join("scene.toml");
    std::fs::write(&scene_path, scene.replacen(from, to, 1)).unwrap();
    let mut task = std::fs::read_to_string(root().join("tasks/thesis.toml")).unwrap();
    for (a, b) in task_edits {
        assert!(task.contains(a), "the thesis task has no {a:?}");
        task = task.replacen(a, b, 1);
    }
    let task_path = s.dir.join("task.toml");
    std::fs::write(&task_path, task).unwrap();
    let launch = std::fs::read_to_string(root().join("launch/sim-lockstep.toml")).unwrap();
    let abs = |rel: &str| root().join(rel).display().to_string();
    let launch = launch
        .replace(
            "\"../scenes/thesis.toml\"",
            &format!("{:?}", scene_path.display().to_string()),
        )
        .replace(
            "\"../tasks/thesis.toml\"",
            &format!("{:?}", task_path.display().to_string()),
        )
        .replace("\"../robots/", &format!("\"{}/", abs("robots")))
        .replace("\"../tasks/", &format!("\"{}/", abs("tasks")));
    let path = s.dir.join("launch.toml");
    std::fs::write(&path, launch).unwrap();
    path.display().to_string()
}

#[test]
fn a_heavier_box_that_slips_fails_the_run_and_the_mlc_sees_the_slip() {
    let s = Scratch::new("slip");
    // twice the mass the task plans its grasp force for: the force that holds 0.1 kg with
    // the task's margin no longer holds it in the lift
    let launch = variant(&s, "mass = 0.1 ", "mass = 0.2 ");
    let run = s.launch(&launch, &["--quiet", "--no-record"]);
    let sum = &run.summary;
    assert_eq!(
        run.out.status.code(),
        Some(1),
        "a failed task is exit 1:\n{}",
        run.stderr()
    );
    assert_eq!(sum["result"], "failed", "{sum:#}");
    assert_eq!(
        sum["plant"]["truth"]["result"], "failed",
        "{:#}",
        sum["plant"]
    );
    let failure = &sum["task"]["failure"];
    assert_eq!(failure["reason"], "grasp_lost", "{failure:#}");
    assert_eq!(failure["phase"], "lift", "{failure:#}");
    assert!(
        failure["detail"]
            .as_str()
            .is_some_and(|d| d.contains("slips")),
        "{failure:#}"
    );
    // seen early: the fingertips have slid under a millimetre, a handful of slip events
    let slide = sum["plant"]["loaded_grasp"]["max_slide_m"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .fold(0.0, f64::max);
    assert!(
        slide < 0.005,
        "the MLC saw the slip after {slide} m of slide"
    );
    let out = run.stdout();
    assert!(
        out.contains("result: failed") || out.contains("failed"),
        "{out}"
    );
    s.assert_no_shm_leftovers();
}

#[test]
fn a_grasp_that_slides_is_not_ok_even_when_the_controllers_say_so() {
    let s = Scratch::new("slide");
    // 70 % heavier than the task plans for, and the MLC's grasp watch blinded: the
    // fingertips slide along the box in the lift, the box follows late, and every phase
    // converges on the MLC's estimate
    let launch = variant_with_task(
        &s,
        "mass = 0.1 ",
        "mass = 0.17 ",
        &[
            ("vibration_floor_mps2 = 0.5", "vibration_floor_mps2 = 100.0"),
            ("distance_tol_m = 0.003", "distance_tol_m = 0.05"),
        ],
    );
    let run = s.launch(&launch, &["--quiet", "--no-record"]);
    let sum = &run.summary;
    assert_eq!(
        sum["task"]["result"], "ok",
        "the controllers' view: {:#}",
        sum["task"]
    );
    assert_eq!(sum["ended"], "completed");
    assert_eq!(
        sum["result"], "failed",
        "the truth disagrees: {:#}",
        sum["plant"]["truth"]
    );
    assert_eq!(run.out.status.code(), Some(1), "{}", run.stderr());
    let failed: Vec<&str> = sum["plant"]["truth"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["ok"] == false)
        .filter_map(|c| c["name"].as_str())
        .collect();
    assert!(
        failed.contains(&"slide_along_fingertips") && failed.contains(&"slip_events"),
        "{failed:?}"
    );
    let out = run.stdout();
    assert!(
        out.contains("truth check failed: slide_along_fingertips"),
        "the launcher names the check:\n{out}"
    );
    s.assert_no_shm_leftovers();
}

#[test]
fn a_stalled_finger_controller_ends_the_task_within_half_a_second_naming_it() {
    let s = Scratch::new("stall");
    let launcher = s.spawn("launch/sim.toml", &["--quiet", "--no-record"]);
    let mut obs = handarm_system_tests::Observer::new(&s, "test-observer", "llc-finger-1");
    obs.wait_for_phase(TaskPhase::Manipulate, Duration::from_secs(90));
    let victim = s.pid_of("llc-finger-1", Duration::from_secs(5));
    let stalled = Instant::now();
    // SAFETY: SIGSTOP/SIGCONT to a child of our launcher: a 300 ms stall.
    unsafe { libc::kill(victim as i32, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: as above.
    unsafe { libc::kill(victim as i32, libc::SIGCONT) };
    obs.wait_for_phase(TaskPhase::Failed, Duration::from_secs(5));
    let ended = stalled.elapsed();
    drop(obs);
    let out = launcher.wait_with_output().unwrap();
    assert!(
        ended <= Duration::from_millis(500),
        "the task ended {ended:?} after the stall began"
    );
    assert_eq!(out.status.code(), Some(1), "a failed task is exit 1");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.run_dir().join("summary.json")).unwrap())
            .unwrap();
    let failure = &summary["task"]["failure"];
    assert_eq!(failure["reason"], "safe", "{failure:#}");
    let detail = failure["detail"].as_str().unwrap_or_default();
    assert!(
        detail.contains("llc-finger-1") && detail.contains("stale"),
        "the failure names the process and the reason: {detail}"
    );
    s.assert_no_shm_leftovers();
}
