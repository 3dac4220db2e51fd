//! The task file: the shipped one agrees with the scene, bad files fail with messages naming
//! the file, the phase and the field, and an unknown phase kind fails at once naming it
//! (also through the binary, before it joins any domain).

use crate::common::*;
use handarm_mlc_master::{MlcMasterError, Task};
use std::path::Path;

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn shipped_task_agrees_with_the_scene() {
    let t = thesis_task();
    assert!(close(
        &t.object.position,
        &scene_floats(&["object", "position"])
    ));
    assert!(close(&t.object.rpy, &scene_floats(&["object", "rpy"])));
    assert!(close(
        &t.object.size.expect("a box"),
        &scene_floats(&["object", "size"])
    ));
    // the task's mass prior is the scene's mass
    assert!(close(&[t.object.mass], &scene_floats(&["object", "mass"])));
    assert!(close(
        &t.support.position,
        &scene_floats(&["support", "position"])
    ));
    assert!(close(&[t.support.yaw], &scene_floats(&["support", "yaw"])));
    assert!(close(&t.support.size, &scene_floats(&["support", "size"])));
    // the place target rests on the support top
    let top = t.support.position[2] + t.support.size[2] / 2.0;
    let target = t.support_target(0.0);
    let size = t.object.size.expect("a box");
    assert!((target.translation.z - (top + size[2] / 2.0)).abs() < 1e-12);
    // the planned grasp force holds the box with the task's margin, at the assumed mu,
    // which is at most the scene's (the controller does not assume more friction than
    // there is)
    let mass = scene_floats(&["object", "mass"])[0];
    let mu = scene_floats(&["object", "mu"])[0];
    let g = scene_floats(&["sim", "gravity"])[2].abs();
    assert!(
        t.grasp.mu <= mu,
        "assumed mu {} > the scene's {mu}",
        t.grasp.mu
    );
    let plan = handarm_mlc_master::grasp_force::plan_grasp(&t).unwrap();
    let [nt, ni, nm] = plan.normal_force;
    assert!(
        (nt - (ni + nm)).abs() < 1e-9,
        "thumb balances index + middle"
    );
    assert!(t.grasp.mu * (nt + ni + nm) > t.grasp.safety * mass * g);
    // the weakest contact (index or middle) carries a third of the weight inside its cone
    assert!(t.grasp.mu * ni > mass * g / 3.0);
    // the contact engages at touch (capture 0) or within the capture distance outside the
    // surface, never after the point is inside (a capture gap made the spring pull the
    // fingertip in, counted as slips)
    let capture = scene_floats(&["contact", "capture_distance"])[0];
    assert!(capture >= 0.0, "capture distance {capture} m");
}

fn err(text: &str) -> String {
    let e = Task::from_toml_str(text, Path::new("tasks/bad.toml")).unwrap_err();
    format!("{:#}", anyhow::Error::from(e))
}

fn shipped_text() -> Shipped {
    Shipped(std::fs::read_to_string(root().join("tasks/thesis.toml")).unwrap())
}

/// The shipped task text; edits must find what they replace (so a test cannot pass on an
/// edit that silently did nothing).
struct Shipped(String);

impl Shipped {
    fn replace(&self, from: &str, to: &str) -> String {
        assert!(self.0.contains(from), "the shipped task has no {from:?}");
        self.0.replace(from, to)
    }
    fn replacen(&self, from: &str, to: &str, n: usize) -> String {
        assert!(self.0.contains(from), "the shipped task has no {from:?}");
        self.0.replacen(from, to, n)
    }
}

#[test]
fn unknown_phase_kind_is_named() {
    let text = shipped_text()
        .replace("name = \"rotate_back\"", "name = \"wobble\"")
        .replace(
            "kind = \"manipulate\"\nname = \"wobble\"",
            "kind = \"wiggle\"\nname = \"wobble\"",
        );
    let e = Task::from_toml_str(&text, Path::new("tasks/bad.toml")).unwrap_err();
    assert!(
        matches!(&e, MlcMasterError::UnknownPhaseKind { index: 4, kind, name, .. } if kind == "wiggle" && name == "wobble"),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("tasks/bad.toml")
            && msg.contains("phase 4 (wobble)")
            && msg.contains("\"wiggle\""),
        "{msg}"
    );
    assert!(msg.contains("approach, close"), "{msg}");
}

#[test]
fn unknown_field_names_file_phase_and_field() {
    let text = shipped_text().replace("name = \"lift\"", "name = \"lift\"\nsped = 0.1");
    let msg = err(&text);
    assert!(
        msg.contains("tasks/bad.toml: phase 2 (lift)") && msg.contains("sped"),
        "{msg}"
    );
    let text = shipped_text().replace("[support]", "[support]\ncolour = \"blue\"");
    let msg = err(&text);
    assert!(msg.contains("top level") && msg.contains("colour"), "{msg}");
}

#[test]
fn bad_values_and_orders_are_named() {
    let text = shipped_text().replace("speed = 0.005", "speed = -0.005");
    let msg = err(&text);
    assert!(
        msg.contains("phase 6 (set_down)") && msg.contains("speed"),
        "{msg}"
    );
    // manipulate before close
    let text = shipped_text().replacen("kind = \"close\"", "kind = \"release\"", 1);
    let msg = err(&text);
    assert!(
        msg.contains("phase 1 (release)") && msg.contains("closed grasp"),
        "{msg}"
    );
    // a contact line that misses the box, and a contact point off its surface
    let text = shipped_text().replace(
        "{ side = \"+x\", at = [-0.0125, 0.0] }",
        "{ side = \"+x\", at = [-0.05, 0.0] }",
    );
    let msg = err(&text);
    assert!(
        msg.contains("hand.contacts") && msg.contains("finger 1") && msg.contains("misses"),
        "{msg}"
    );
    let text = shipped_text().replace(
        "{ side = \"+x\", at = [-0.0125, 0.0] }",
        "[0.02, -0.0125, 0.0]",
    );
    let msg = err(&text);
    assert!(
        msg.contains("hand.contacts") && msg.contains("not on the surface"),
        "{msg}"
    );
    // a size field of another shape, a missing one, an unknown shape, no mass
    let text = shipped_text().replace("shape = \"box\"", "shape = \"sphere\"");
    let msg = err(&text);
    assert!(
        msg.contains("object.size") && msg.contains("Sphere"),
        "{msg}"
    );
    let text = shipped_text().replace("size = [0.06, 0.06, 0.06]\nmass", "mass");
    let msg = err(&text);
    assert!(
        msg.contains("object.size") && msg.contains("missing"),
        "{msg}"
    );
    let text = shipped_text().replace("shape = \"box\"", "shape = \"cone\"");
    let msg = err(&text);
    assert!(msg.contains("cone") && msg.contains("sphere"), "{msg}");
    let text = shipped_text().replace("mass = 0.1 ", "mass = -0.1 ");
    let msg = err(&text);
    assert!(msg.contains("object.mass"), "{msg}");
    let text = shipped_text().replace("safety = 1.5", "safety = 0.9");
    let msg = err(&text);
    assert!(msg.contains("grasp.safety") && msg.contains("0.9"), "{msg}");
    // a missing timeout
    let text = shipped_text().replace("timeout = 10.0\npos_tol = 0.001", "pos_tol = 0.001");
    let msg = err(&text);
    assert!(
        msg.contains("phase 6 (set_down)") && msg.contains("timeout"),
        "{msg}"
    );
    // gains out of range
    let text = shipped_text().replace(
        "gamma_h = 1.0, gamma_a = 3.0",
        "gamma_h = -1.0, gamma_a = 3.0",
    );
    let msg = err(&text);
    assert!(
        msg.contains("phase 3 (rotate)") && msg.contains("gains"),
        "{msg}"
    );
}

#[test]
fn the_binary_fails_at_once_on_an_unknown_phase() {
    let dir = std::env::temp_dir().join(format!("mlc-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        shipped_text().replace("kind = \"home\"", "kind = \"dance\""),
    )
    .unwrap();
    let started = std::time::Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mlc-master"))
        .args([
            "--domain",
            &format!("mlcbad{}", std::process::id()),
            "--task",
        ])
        .arg(&file)
        .arg("--run-dir")
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr.contains("unknown phase kind \"dance\"") && stderr.contains("bad.toml"),
        "{stderr}"
    );
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
    assert!(!dir.join("mlc-master.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
