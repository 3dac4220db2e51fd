//! `vllc-finger --check`: loads and validates the config, the robot and the bus file, says
//! so and exits 0 without joining the domain (nothing in /dev/shm) or opening a port; a bad
//! config exits non-zero naming the field.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use handarm_testkit::process::{domain_files, unique_domain};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

fn check(domain: &str, extra: &[&str], config: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vllc-finger"))
        .args(["--check", "--domain", domain, "--finger", "1"])
        .arg("--robot-urdf")
        .arg(handarm_model::shipped_urdf())
        .arg("--robot-tendons")
        .arg(handarm_model::shipped_toml())
        .arg("--config")
        .arg(config)
        .args(extra)
        .output()
        .expect("run vllc-finger")
}

#[test]
fn check_with_good_inputs_exits_0_and_creates_nothing() {
    let domain = unique_domain("vllc-check");
    let lockstep = [
        "--clock",
        "lockstep",
        "--tick-rate",
        "1000",
        "--rate",
        "1000",
    ];
    for (cfg, extra) in [
        ("vllc-finger.toml", &lockstep[..]),
        // the servo bus backend: its bus file is read, its port is not opened
        (
            "realtime-loaded-dxl.toml",
            &["--port", "/dev/no-such-tty"][..],
        ),
    ] {
        let out = check(&domain, extra, &config(cfg));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{cfg}: {err}");
        assert!(err.contains("vllc-finger-1: inputs valid"), "{cfg}: {err}");
        assert_eq!(domain_files(&domain), Vec::<String>::new(), "{cfg}");
    }
}

#[test]
fn check_with_a_bad_config_exits_nonzero_naming_the_field() {
    let domain = unique_domain("vllc-check-bad");
    let dir = std::env::temp_dir().join(format!("vllc-check-{domain}"));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(config("vllc-finger.toml")).unwrap();
    let bad = text.replacen("u_max = 1.0", "u_max = 1.5", 1);
    assert_ne!(bad, text);
    let path = dir.join("bad.toml");
    std::fs::write(&path, bad).unwrap();
    let out = check(&domain, &[], &path);
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("law.pid.u_max") && err.contains("bad.toml"),
        "{err}"
    );
    assert!(!err.contains("inputs valid"), "{err}");
    assert_eq!(domain_files(&domain), Vec::<String>::new());
}
