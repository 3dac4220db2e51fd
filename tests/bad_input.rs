//! Bad input fails at once with a message naming the problem, and starts nothing.

use std::path::{Path, PathBuf};
use std::time::Duration;

use handarm_system_tests::{Scratch, root};

/// A copy of a shipped launch file in `dir`, its relative paths made absolute, edited by `f`.
fn launch_copy(dir: &Path, shipped: &str, f: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(root().join(shipped)).unwrap();
    let abs = text.replace("\"../", &format!("\"{}/", root().display()));
    let p = dir.join("launch.toml");
    std::fs::write(&p, f(abs)).unwrap();
    p
}

#[test]
fn a_malformed_launch_file_fails_naming_file_and_place() {
    let s = Scratch::new("bad-launch");
    let file = launch_copy(&s.dir, "launch/sim-lockstep.toml", |t| {
        t.replacen("rate_hz = 500.0", "rate_hz = \"fast\"", 1)
    });
    let run = s.launch(file.to_str().unwrap(), &[]);
    let err = run.stderr();
    assert_eq!(run.out.status.code(), Some(2), "bad input exits 2: {err}");
    assert!(
        err.contains("launch.toml") && err.contains("rate_hz"),
        "{err}"
    );
    assert!(run.wall < Duration::from_secs(5), "took {:?}", run.wall);
    assert!(!s.run_dir().join("pids").exists(), "a process was started");
}

#[test]
fn a_missing_binary_fails_naming_it() {
    let s = Scratch::new("no-bin");
    let empty = s.dir.join("empty-bin");
    std::fs::create_dir_all(&empty).unwrap();
    let run = s.launch(
        "launch/sim-lockstep.toml",
        &["--bin-dir", empty.to_str().unwrap()],
    );
    let err = run.stderr();
    assert_eq!(run.out.status.code(), Some(2), "bad input exits 2: {err}");
    assert!(
        err.contains("\"plant-sim\"") && err.contains("not found"),
        "{err}"
    );
    assert!(run.wall < Duration::from_secs(5), "took {:?}", run.wall);
}

#[test]
fn a_task_file_with_an_unknown_phase_fails_naming_it() {
    let s = Scratch::new("bad-task");
    let task = std::fs::read_to_string(root().join("tasks/thesis.toml")).unwrap();
    let bad_task = s.dir.join("task.toml");
    // The first phase kind in the file becomes one no task knows.
    let bad = replace_first_kind(&task, "levitate");
    std::fs::write(&bad_task, bad).unwrap();
    let bad_path = bad_task.display().to_string();
    let file = launch_copy(&s.dir, "launch/sim-lockstep.toml", |t| {
        let shipped = format!("{}/tasks/thesis.toml", root().display());
        t.replace(&shipped, &bad_path)
    });
    let run = s.launch(file.to_str().unwrap(), &[]);
    // mlc-master rejects the task file in the preflight (`--check`), before anything starts
    assert_eq!(run.out.status.code(), Some(2), "{}", run.stderr());
    let all = run.stderr() + &run.stdout();
    assert!(
        all.contains("levitate"),
        "the error must name the unknown phase:\n{all}"
    );
    assert!(run.wall < Duration::from_secs(20), "took {:?}", run.wall);
    s.assert_no_shm_leftovers();
}

#[test]
fn an_object_turned_beyond_the_arms_reach_is_refused_before_anything_moves() {
    let s = Scratch::new("unreachable");
    let task = std::fs::read_to_string(root().join("tasks/thesis.toml")).unwrap();
    // the box turned 0.4 rad away: the pre-grasp palm pose is beyond the wrist
    let turned = task.replacen("rpy = [0.0, 0.0, 0.0]", "rpy = [0.0, 0.0, -0.4]", 1);
    assert_ne!(turned, task);
    let bad_task = s.dir.join("task.toml");
    std::fs::write(&bad_task, turned).unwrap();
    let bad_path = bad_task.display().to_string();
    let file = launch_copy(&s.dir, "launch/sim-lockstep.toml", |t| {
        let shipped = format!("{}/tasks/thesis.toml", root().display());
        t.replace(&shipped, &bad_path)
    });
    let run = s.launch(file.to_str().unwrap(), &[]);
    assert_eq!(run.out.status.code(), Some(2), "{}", run.stderr());
    let all = run.stderr() + &run.stdout();
    assert!(
        all.contains("the arm cannot reach the palm pose of phase approach")
            && all.contains("task.toml"),
        "the refusal names the file and the phase:\n{all}"
    );
    assert!(!s.run_dir().join("pids").exists(), "a process was started");
    s.assert_no_shm_leftovers();
}

/// Replaces the value of the first `kind = "..."` line.
fn replace_first_kind(text: &str, new_kind: &str) -> String {
    let mut done = false;
    text.lines()
        .map(|l| {
            if !done && l.trim_start().starts_with("kind") && l.contains('=') {
                done = true;
                format!("kind = \"{new_kind}\"")
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}
