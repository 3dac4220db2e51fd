//! The `recorder` binary on bad input: a robot description that does not exist is named at
//! once, with a non-zero exit, and no recording is left behind. (Also makes cargo build the
//! binary for the system tests, which start it through the launcher.)

use std::process::Command;

#[test]
fn a_missing_robot_file_fails_naming_it_and_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("recorder-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let domain = format!("rec-cli-{}", std::process::id());
    let missing = dir.join("no-such-robot.urdf");
    let out = Command::new(env!("CARGO_BIN_EXE_recorder"))
        .args(["--domain", &domain, "--clock", "realtime", "--run-dir"])
        .arg(&dir)
        .arg("--robot-urdf")
        .arg(&missing)
        .arg("--robot-tendons")
        .arg(handarm_model::shipped_toml())
        .output()
        .expect("run recorder");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "recorder must fail: {err}");
    assert!(err.contains("no-such-robot.urdf"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}
