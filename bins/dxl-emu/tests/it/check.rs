//! `dxl-emu --check`: loads and validates the bus file and its mode's inputs (standalone:
//! the robot and the scene, held to plant-sim's bounds), says so and exits 0 without a
//! pseudo-terminal, a link or a file of its domain; a bad scene exits non-zero naming the
//! field.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn check(tag: &str, link: &Path, extra: &[&str]) -> Output {
    let domain = format!("t{}-dxl-check-{tag}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_dxl-emu"))
        .args(["--check", "--domain", &domain, "--finger", "1", "--bus"])
        .arg(root().join("bins/vllc-finger/config/bus/finger1.toml"))
        .arg("--link")
        .arg(link)
        .args(extra)
        .output()
        .expect("run dxl-emu");
    assert_eq!(
        handarm_runtime::domain_files(&domain),
        Vec::<String>::new(),
        "{tag}: files of the domain"
    );
    assert!(
        std::fs::symlink_metadata(link).is_err(),
        "{tag}: the link was made"
    );
    out
}

#[test]
fn check_with_good_inputs_exits_0_and_creates_nothing() {
    let link = std::env::temp_dir().join(format!("dxl-check-{}.tty", std::process::id()));
    let scene = root().join("scenes/thesis.toml").display().to_string();
    for (tag, extra) in [
        ("standalone", vec!["--scene", &scene]),
        ("bridge", vec!["--plant-link"]),
    ] {
        let out = check(tag, &link, &extra);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{tag}: {err}");
        assert!(err.contains("dxl-emu-1: inputs valid"), "{tag}: {err}");
    }
}

#[test]
fn check_with_a_bad_scene_exits_nonzero_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("dxl-check-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("scenes/thesis.toml")).unwrap();
    let bad = text.replacen("mu = 0.6", "mu = 1e9", 1);
    assert_ne!(bad, text);
    let scene = dir.join("bad.toml");
    std::fs::write(&scene, bad).unwrap();
    let out = check(
        "bad",
        &dir.join("f1.tty"),
        &["--scene", &scene.display().to_string()],
    );
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    for part in ["bad.toml", "object.mu", "1e9", "[0, 2]"] {
        assert!(err.contains(part), "`{part}` missing from: {err}");
    }
}
