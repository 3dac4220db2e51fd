//! `handarm-model check` applies the loader's plausibility bounds: a URDF with a link mass
//! of 1e30 kg is refused with exit code 1, naming the file, the link, the value and the
//! range.

use std::process::Command;

#[test]
fn check_refuses_a_link_mass_of_1e30_naming_file_link_value_and_range() {
    let dir = std::env::temp_dir().join(format!("handarm-model-bounds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let robots = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots");
    let urdf = std::fs::read_to_string(robots.join("handarm.urdf")).unwrap();
    let heavy = urdf.replacen("<mass value=\"0.4\"/>", "<mass value=\"1e30\"/>", 1);
    assert_ne!(heavy, urdf);
    std::fs::write(dir.join("heavy.urdf"), heavy).unwrap();
    std::fs::copy(robots.join("handarm.toml"), dir.join("heavy.toml")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_handarm-model"))
        .arg("check")
        .arg(dir.join("heavy.urdf"))
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    for part in ["heavy.urdf", "link `palm`", "mass = 1e30 kg", "[0, 50] kg"] {
        assert!(err.contains(part), "`{part}` missing from: {err}");
    }
}
