//! The real binary on a tiny sweep, with a fake `handarm-launch` (a shell script) that
//! reads the run's edited scene and task and answers as the real launcher would: a refusal,
//! a failure, a success or a dead process, depending on the values it finds there.

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use crate::common::{HEAD, fixture, write};

/// The fake launcher. mu < 0.4: refused ("cannot hold", exit 2); the task's mass differing
/// from the scene's, or a cylinder: a dead process (exit 3); mass > 0.25: failed (exit 1);
/// else ok (exit 0), with the scene's mu as the friction margin and its size's last element
/// as the simulated time. Run 1 waits for run 2 to start (so two run at once) and notes
/// whether it saw it.
const FAKE_LAUNCH: &str = r#"#!/bin/sh
launch="$1"; shift
echo "$@" > "$(dirname "$launch")/args"
while [ $# -gt 0 ]; do
  case "$1" in
    --run-dir) dir="$2"; shift 2 ;;
    --domain) domain="$2"; shift 2 ;;
    *) shift ;;
  esac
done
touch "$dir/started"
if [ "${domain##*-}" = 1 ]; then
  n=0; seen=alone
  while [ $n -lt 60 ]; do
    if ls "$dir"/../002-*/started >/dev/null 2>&1; then seen=together; break; fi
    sleep 0.05; n=$((n + 1))
  done
  echo $seen > "$dir/concurrency"
fi
scene=$(sed -n 's/^scene = "\(.*\)"$/\1/p' "$launch")
task=$(sed -n 's/^task = "\(.*\)"$/\1/p' "$launch")
mu=$(sed -n 's/^mu = //p' "$scene")
mass=$(sed -n 's/^mass = //p' "$scene")
tmass=$(sed -n 's/^mass = //p' "$task")
shape=$(sed -n 's/^shape = "\(.*\)"$/\1/p' "$scene")
size3=$(sed -n 's/^size = \[.*, \(.*\)\]$/\1/p' "$scene")
echo "handarm-launch: started 1 processes (lockstep clock, domain $domain)"
if awk "BEGIN { exit !($mu < 0.4) }"; then
  echo "handarm-launch: error: preflight (every process with --check) failed:" >&2
  echo "- process \"mlc-master\": the hand cannot hold the object at mu $mu: needs 2.9 N, has 1.7 N" >&2
  exit 2
fi
if [ "$mass" != "$tmass" ] || [ "$shape" = cylinder ]; then
  echo "handarm-launch: error: process \"plant-sim\" died: killed by SIGSEGV (mass $mass, prior $tmass)" >&2
  exit 3
fi
if awk "BEGIN { exit !($mass > 0.25) }"; then
  cat > "$dir/summary.json" <<JSON
{ "ended": "task_failed", "result": "failed",
  "task": { "result": "failed", "failure": { "phase": "lift", "reason": "grasp_lost", "detail": "mass $mass" } },
  "plant": { "sim_time_s": 12.5, "loaded_grasp": { "min_friction_margin_rad": -0.02, "max_slide_m": [0.009, 0, 0, 0], "slip_events": [3, 0, 0, 0], "min_tension_t1_t4_n": [0.1, null, null, null] },
             "truth": { "result": "failed", "failed": ["max_slide: 9.0 mm"] } } }
JSON
  exit 1
fi
cat > "$dir/summary.json" <<JSON
{ "ended": "completed", "result": "ok", "task": { "result": "ok" },
  "plant": { "sim_time_s": $size3, "final_pos_err_m": 0.001, "final_rot_err_rad": 0.01,
             "loaded_grasp": { "min_friction_margin_rad": $mu, "max_slide_m": [0.0002, 0.0001, 0, 0], "slip_events": [0, 0, 0, 0], "min_tension_t1_t4_n": [2.0, 1.5, 3.0, null] },
             "truth": { "result": "ok", "failed": [] } } }
JSON
exit 0
"#;

const SWEEP: &str = r#"
[[matrix]]
name = "grip"
[[matrix.axis]]
name = "mu"
values = [0.2, 0.6]
set = ["scene.object.mu"]
[[matrix.axis]]
name = "mass"
values = [0.1, 0.3]
set = ["scene.object.mass", "task.object.mass"]
[[matrix.expect]]
where = { mu = { min = 0.4 } }
expect = "ok"

[[matrix]]
name = "shapes"
set = { "scene.object.mu" = 0.6 }
expect = "ok"
[[matrix.axis]]
name = "object"
cases = [
  { label = "tall box", set = { "scene.object.size.2" = 0.08 } },
  { label = "cylinder", set = { "scene.object.shape" = "cylinder", "scene.object.radius" = 0.03 }, unset = ["scene.object.size"] },
]
"#;

fn fake_bin_dir(root: &Path) -> PathBuf {
    let bin = root.join("bin");
    let p = write(&bin, "handarm-launch", FAKE_LAUNCH);
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    bin
}

/// Runs the sweep binary; returns its pid and output.
fn sweep_pid(root: &Path, text: &str, out: &Path, jobs: &str) -> (u32, Output) {
    let file = write(root, "sweeps/tiny.toml", &format!("{HEAD}{text}"));
    let child = Command::new(env!("CARGO_BIN_EXE_handarm-sweep"))
        .arg(&file)
        .args(["--jobs", jobs, "--out"])
        .arg(out)
        .arg("--bin-dir")
        .arg(fake_bin_dir(root))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    (pid, child.wait_with_output().unwrap())
}

fn sweep(root: &Path, text: &str, out: &Path, jobs: &str) -> Output {
    sweep_pid(root, text, out, jobs).1
}

#[test]
fn a_tiny_sweep_runs_two_at_once_and_maps_every_verdict() {
    let root = fixture("e2e");
    let out = root.join("out");
    let (pid, o) = sweep_pid(&root, SWEEP, &out, "2");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    // mu 0.6 mass 0.3 fails where ok was expected, the cylinder dies: exit 1, both listed
    assert_eq!(o.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("6 of 6 runs finished: ok 2, refused 2, failed 1, error 1"),
        "{stdout}"
    );
    assert!(stdout.contains("2 not as expected:"), "{stdout}");
    assert!(stdout.contains("4 mu=0.6 mass=0.3: expected ok, got failed: task: phase lift grasp_lost (mass 0.3); truth: max_slide: 9.0 mm"), "{stdout}");
    assert!(
        stdout.contains("6 object=cylinder: expected ok, got error: exit 3"),
        "{stdout}"
    );
    assert!(
        stderr.contains("note: scene.object.shape is a key new to its table"),
        "{stderr}"
    );
    // two at once
    let first = out.join("runs/001-mu0.2-mass0.1");
    assert_eq!(
        std::fs::read_to_string(first.join("concurrency"))
            .unwrap()
            .trim(),
        "together"
    );
    // the launcher's command line
    let args = std::fs::read_to_string(first.join("args")).unwrap();
    assert!(args.starts_with("--no-record --quiet --run-dir "), "{args}");
    assert!(
        args.contains(&format!(" --domain sw{pid}-1 --bin-dir ")),
        "{args}"
    );
    // the CSV: verdicts from the edited files, margins = the scene's mu, time = size.2
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let verdicts: Vec<(&str, &str, &str)> = rows.iter().map(|r| (r[2], r[6], r[8])).collect();
    assert_eq!(
        verdicts,
        [
            ("mu=0.2 mass=0.1", "refused", "yes"),
            ("mu=0.2 mass=0.3", "refused", "yes"),
            ("mu=0.6 mass=0.1", "ok", "yes"),
            ("mu=0.6 mass=0.3", "failed", "no"),
            ("object=tall box", "ok", "yes"),
            ("object=cylinder", "error", "no"),
        ],
        "{csv}"
    );
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    assert_eq!(rows[2][col("min_friction_margin_rad")], "0.6");
    assert_eq!(rows[2][col("sim_time_s")], "0.06");
    assert_eq!(rows[4][col("sim_time_s")], "0.08");
    assert_eq!(rows[4][col("min_friction_margin_rad")], "0.6");
    assert_eq!(rows[3][col("slip_events")], "3");
    assert_eq!(rows[0][col("exit_code")], "2");
    assert!(
        rows[0][col("text")].contains("cannot hold the object at mu 0.2"),
        "{csv}"
    );
    // the cylinder's scene lost the box's size and got its radius
    let cyl: toml::Table =
        toml::from_str(&std::fs::read_to_string(out.join("runs/006-cylinder/scene.toml")).unwrap())
            .unwrap();
    assert!(cyl["object"].get("size").is_none(), "{cyl}");
    assert_eq!(cyl["object"]["radius"].as_float(), Some(0.03));
    // the other outputs
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), 6);
    assert_eq!(json["sweep"]["matrix"][1]["name"], "shapes");
    assert_eq!(json["mismatches"], 2);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Not as expected: 2"), "{md}");
    for f in [
        "map-grip.png",
        "map-grip.svg",
        "map-shapes.png",
        "map-shapes.svg",
    ] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 0, "{f}");
    }
}

#[test]
fn a_sweep_that_matches_every_expectation_exits_0() {
    let root = fixture("e2e-ok");
    let out = root.join("out");
    let text = "[[axis]]\nname = \"mu\"\nvalues = [0.2, 0.5]\nset = [\"scene.object.mu\"]\n";
    let o = sweep(&root, text, &out, "1");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("every verdict as expected"), "{stdout}");
    // jobs 1: run 1 ran alone
    let c = std::fs::read_to_string(out.join("runs/001-mu0.2/concurrency")).unwrap();
    assert_eq!(c.trim(), "alone");
}

#[test]
fn bad_input_exits_2_before_any_run_starts() {
    let root = fixture("e2e-bad");
    let out = root.join("out");
    let text = "[[axis]]\nname = \"mu\"\nvalues = [0.2]\nset = [\"scene.objet.mu\"]\n";
    let o = sweep(&root, text, &out, "2");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("tiny.toml")
            && stderr.contains("axis \"mu\"")
            && stderr.contains("scene.objet.mu")
            && stderr.contains("scene.toml"),
        "{stderr}"
    );
    assert!(!out.join("runs").exists());
    let o = sweep(
        &root,
        "expect = \"sure\"\n[[axis]]\nname = \"mu\"\nvalues = [0.2]\nset = [\"scene.object.mu\"]\n",
        &out,
        "2",
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("allowed values are"));
    let o = sweep(
        &root,
        "[[axis]]\nname = \"mu\"\nvalues = [0.2]\nset = [\"scene.object.mu\"]\n",
        &out,
        "0",
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--jobs 0"));
    assert!(!out.join("runs").exists());
}
