//! Plausibility bounds of the task file and the flags: absurd values are refused naming the
//! file, the phase, the field, the value and the range, before anything joins a domain
//! (`--check` exits 0 on good inputs and creates nothing).

use handarm_mlc_master::Task;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn thesis_text() -> String {
    std::fs::read_to_string(root().join("tasks/thesis.toml")).unwrap()
}

fn refused(text: &str) -> String {
    match Task::from_toml_str(text, Path::new("edited.toml")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_shipped_task_file_is_within_the_bounds() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("tasks"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.push(root().join("tests/recording/short-task.toml"));
    assert!(files.len() >= 2);
    for f in files {
        Task::load(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
}

#[test]
fn absurd_sizes_speeds_and_durations_are_refused_naming_field_value_and_range() {
    let t = thesis_text();
    let cases = [
        (
            t.replace("size = [0.06, 0.06, 0.06]", "size = [1e6, 0.06, 0.06]"),
            "object.size: 1000000 m: must be within [0.005, 0.5] m",
        ),
        (
            t.replacen("timeout = 8.0", "timeout = 1.8e19", 1),
            "phase 0 (approach): timeout: 18000000000000000000 s: must be within (0, 3600] s",
        ),
        (
            t.replacen("speed = 0.02", "speed = 1e9", 1),
            "phase 2 (lift): speed: 1000000000 m/s: must be within (0, 1] m/s",
        ),
        (
            t.replacen("duration = 3.0", "duration = nan", 1),
            "phase 0 (approach): duration: NaN s: must be within (0, 600] s",
        ),
        (
            t.replace("above = 0.02", "above = 3.0"),
            "phase 5 (carry): above: 3 m: must be within [0, 0.5] m",
        ),
        (
            t.replace(
                "position = [0.394, 0.127, -0.05]",
                "position = [1e9, 0.127, -0.05]",
            ),
            "object.position: 1000000000 m: must be within [0, 2] m",
        ),
    ];
    for (text, want) in cases {
        let msg = refused(&text);
        assert!(msg.starts_with("edited.toml: "), "names the file: {msg}");
        assert!(msg.contains(want), "{msg}\n  wanted: {want}");
    }
}

#[test]
fn a_verdict_table_is_left_to_the_plant() {
    let t = thesis_text().replace("[verdict]", "[verdict]\nplant_only_field = 1");
    assert!(t.contains("plant_only_field"));
    Task::from_toml_str(&t, Path::new("with-verdict.toml")).unwrap();
}

fn mlc_master(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mlc-master"))
        .args(args)
        .output()
        .unwrap()
}

fn shm_files(domain: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(domain))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn check_exits_zero_on_good_inputs_and_joins_nothing() {
    let domain = format!("mlccheck{}", std::process::id());
    let task = root().join("tasks/thesis.toml");
    let out = mlc_master(&[
        "--check",
        "--domain",
        &domain,
        "--task",
        task.to_str().unwrap(),
        "--run-dir",
        "/nonexistent-run-dir",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("mlc-master: inputs valid"), "{err}");
    assert!(shm_files(&domain).is_empty(), "{:?}", shm_files(&domain));
}

#[test]
fn check_refuses_a_bad_task_and_a_bad_flag_naming_them() {
    let dir = std::env::temp_dir().join(format!("mlc-bounds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        thesis_text().replace("size = [0.06, 0.06, 0.06]", "size = [0.06, -0.1, 0.06]"),
    )
    .unwrap();
    let out = mlc_master(&[
        "--check",
        "--task",
        bad.to_str().unwrap(),
        "--run-dir",
        "/tmp",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("bad.toml") && err.contains("object.size: -0.1 m"),
        "{err}"
    );
    let task = root().join("tasks/thesis.toml");
    let out = mlc_master(&[
        "--check",
        "--task",
        task.to_str().unwrap(),
        "--run-dir",
        "/tmp",
        "--max-age-ms",
        "0",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("--max-age-ms = 0: must be within [1, 1000] ms"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
