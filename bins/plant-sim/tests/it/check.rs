//! `plant-sim --check`: loads and validates the robot, the scene (its bounds, its contacts
//! and stops against the step) and the rates, says so and exits 0 without joining the
//! domain; a bad scene exits non-zero naming the field, its value and the range.

use std::path::Path;
use std::process::{Command, Output};

use super::common::{Domain, thesis_scene};

fn check(domain: &Domain, scene: &Path) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_plant-sim"))
        .args(["--check", "--domain", &domain.0])
        .args(["--clock", "lockstep", "--tick-rate", "1000"])
        .arg("--robot-urdf")
        .arg(handarm_model::shipped_urdf())
        .arg("--robot-tendons")
        .arg(handarm_model::shipped_toml())
        .arg("--scene")
        .arg(scene)
        .output()
        .expect("run plant-sim");
    assert_eq!(
        handarm_runtime::domain_files(&domain.0),
        Vec::<String>::new(),
        "files of the domain"
    );
    out
}

#[test]
fn check_with_the_shipped_inputs_exits_0_and_creates_nothing() {
    let domain = Domain::new("check-ok");
    let out = check(&domain, &thesis_scene());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("plant-sim: inputs valid"), "{err}");
}

#[test]
fn check_with_a_bad_scene_exits_nonzero_naming_the_field() {
    let domain = Domain::new("check-bad");
    let dir = std::env::temp_dir().join(format!("plant-sim-check-{}", domain.0));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(thesis_scene()).unwrap();
    // an absurd mass; a stiffness plausible alone but too stiff for a fingertip of a few
    // grams at 10 kHz (refused only with the robot)
    for (from, to, parts) in [
        (
            "mass = 0.1",
            "mass = 1e30",
            &["object.mass", "1e30 kg", "[0.001, 5] kg"][..],
        ),
        (
            "fingertip_stiffness = 2000.0",
            "fingertip_stiffness = 1.0e5",
            &["contact.fingertip_stiffness", "100000 N/m", "omega dt"][..],
        ),
    ] {
        let bad = text.replacen(from, to, 1);
        assert_ne!(bad, text);
        let path = dir.join("bad.toml");
        std::fs::write(&path, bad).unwrap();
        let out = check(&domain, &path);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{to}: {err}");
        assert!(!err.contains("inputs valid"), "{err}");
        for p in parts.iter().chain(&["bad.toml"]) {
            assert!(err.contains(p), "`{p}` missing from: {err}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
