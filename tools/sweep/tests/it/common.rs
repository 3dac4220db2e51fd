//! Fixtures of the tests' own (not the shipped launch, scene and task files) and temp dirs.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use handarm_sweep::config::Sweep;

/// A temp folder, removed when dropped unless the test is failing (kept to look at).
pub(crate) struct Tmp(PathBuf);

impl std::ops::Deref for Tmp {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh folder under the temp dir, unique per test and call.
pub(crate) fn tmp(tag: &str) -> Tmp {
    static N: AtomicU32 = AtomicU32::new(0);
    let d = std::env::temp_dir().join(format!(
        "handarm-sweep-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Tmp(d)
}

pub(crate) fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

pub(crate) const LAUNCH: &str = r#"
[run]
clock = "lockstep"

[run.files]
scene = "scene.toml"
task = "task.toml"
robot = "robot.urdf"

[[process]]
name = "plant-sim"
bin = "plant-sim"
rate_hz = 1000.0
args = ["--scene", "{scene}", "--task", "{task}", "--robot", "{robot}"]
ends_run = true
"#;

pub(crate) const SCENE: &str = r#"
[sim]
rate_hz = 10000
seed = 5

[object]
size = [0.06, 0.06, 0.06]
mass = 0.1
mu = 0.6
position = [0.394, 0.127, -0.05]
"#;

pub(crate) const TASK: &str = r#"
[object]
size = [0.06, 0.06, 0.06]
mass = 0.1

[hand]
contacts = [[-0.03, 0.0, 0.0], [0.03, -0.0125, 0.0]]
"#;

/// A folder with `launch/base.toml`, `launch/scene.toml`, `launch/task.toml`,
/// `launch/robot.urdf`; returns it.
pub(crate) fn fixture(tag: &str) -> Tmp {
    let d = tmp(tag);
    write(&d, "launch/base.toml", LAUNCH);
    write(&d, "launch/scene.toml", SCENE);
    write(&d, "launch/task.toml", TASK);
    write(&d, "launch/robot.urdf", "<robot name=\"r\"/>\n");
    d
}

/// The head of a sweep file in `sweeps/` of a [`fixture`].
pub(crate) const HEAD: &str = "launch = \"../launch/base.toml\"\n";

/// Writes `sweeps/<name>` with `text` into `dir` and parses it.
pub(crate) fn parse(
    dir: &Path,
    name: &str,
    text: &str,
) -> Result<Sweep, handarm_sweep::SweepError> {
    let p = write(dir, &format!("sweeps/{name}"), text);
    Sweep::load(&p)
}

/// The message of a sweep that must not parse.
pub(crate) fn parse_err(dir: &Path, text: &str) -> String {
    match parse(dir, "bad.toml", text) {
        Ok(_) => panic!("should not parse:\n{text}"),
        Err(e) => format!("{:#}", anyhow::Error::from(e)),
    }
}

/// Two axes mu x mass writing scene and task.
pub(crate) const MU_MASS: &str = r#"
[[axis]]
name = "mu"
values = [0.3, 0.6, 1.0]
set = ["scene.object.mu"]

[[axis]]
name = "mass"
values = [0.05, 0.2]
set = ["scene.object.mass", "task.object.mass"]
"#;
