//! The `handarm-model` binary's exit codes: 0 ok, 1 invalid description, 2 usage.

use std::process::Command;

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_handarm-model"))
}

#[test]
fn exit_codes() {
    let ok = exe().arg("check").output().unwrap();
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("22 DOF"));

    // an invalid description: a copy of the shipped URDF with a limit reversed
    let dir = std::env::temp_dir().join(format!("handarm-model-exit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let robots = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots");
    let urdf = std::fs::read_to_string(robots.join("handarm.urdf")).unwrap();
    let broken = urdf.replacen(
        "lower=\"-0.35\" upper=\"0.35\"",
        "lower=\"0.35\" upper=\"-0.35\"",
        1,
    );
    assert_ne!(broken, urdf);
    std::fs::write(dir.join("r.urdf"), broken).unwrap();
    std::fs::copy(robots.join("handarm.toml"), dir.join("r.toml")).unwrap();
    let bad = exe().arg("check").arg(dir.join("r.urdf")).output().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("r.urdf") && err.contains("index_joint1") && err.contains("lower"),
        "{err}"
    );

    let usage = exe().args(["fk", "--chain"]).output().unwrap();
    assert_eq!(usage.status.code(), Some(2));
}

#[test]
fn a_posture_that_starts_with_a_negative_angle_is_read() {
    let out = exe()
        .args([
            "gravity",
            "--chain",
            "arm",
            "--q",
            "-0.5,0.3,-0.2,0,0.1,0",
            "--json",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["q"][0].as_f64(), Some(-0.5), "{v}");
}
