//! `recorder --check`: loads the robot description, the scene view and the attachments,
//! says so and exits 0 without joining the domain or writing into the run folder; a scene
//! it cannot draw exits non-zero naming the field.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml")
}

/// Runs `recorder --check` in a fresh domain and run folder with `scene`; asserts that
/// nothing of the domain exists and the folder stayed empty.
fn check(tag: &str, scene: &Path) -> Output {
    let domain = format!("t{}-rec-check-{tag}", std::process::id());
    let dir = std::env::temp_dir().join(format!("recorder-{domain}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_recorder"))
        .args(["--check", "--domain", &domain])
        .args(["--clock", "lockstep", "--tick-rate", "1000", "--run-dir"])
        .arg(&dir)
        .arg("--robot-urdf")
        .arg(handarm_model::shipped_urdf())
        .arg("--robot-tendons")
        .arg(handarm_model::shipped_toml())
        .arg("--scene")
        .arg(scene)
        .output()
        .expect("run recorder");
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(left.is_empty(), "{tag}: left in the run folder: {left:?}");
    assert_eq!(
        handarm_runtime::domain_files(&domain),
        Vec::<String>::new(),
        "{tag}"
    );
    out
}

#[test]
fn check_with_good_inputs_exits_0_and_creates_nothing() {
    let out = check("good", &scene());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("recorder: inputs valid"), "{err}");
}

#[test]
fn check_with_a_scene_it_cannot_draw_exits_nonzero_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("rec-check-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(scene()).unwrap();
    let bad = text.replacen("size = [0.06, 0.06, 0.06]", "size = [0.06, 0.06]", 1);
    assert_ne!(bad, text);
    let path = dir.join("bad.toml");
    std::fs::write(&path, bad).unwrap();
    let out = check("bad", &path);
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("object.size"),
        "{err}"
    );
}
