//! Ctrl-C: the running launchers get SIGINT, the sweep writes the runs that finished and
//! exits 130.

use std::os::unix::fs::PermissionsExt as _;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{HEAD, fixture, write};

/// Run 1 succeeds at once; the others wait until SIGINT, note it, and exit 130 as the
/// launcher does.
const HANGING_LAUNCH: &str = r#"#!/bin/sh
while [ $# -gt 0 ]; do
  case "$1" in
    --run-dir) dir="$2"; shift 2 ;;
    --domain) domain="$2"; shift 2 ;;
    *) shift ;;
  esac
done
if [ "${domain##*-}" = 1 ]; then
  echo '{ "ended": "completed", "result": "ok", "plant": {} }' > "$dir/summary.json"
  exit 0
fi
sleep 60 &
pid=$!
trap 'kill $pid; echo stopped > "$dir/interrupted"; exit 130' INT
touch "$dir/started"
wait $pid
exit 0
"#;

#[test]
fn ctrl_c_stops_the_running_launchers_and_writes_what_finished() {
    let root = fixture("interrupt");
    let bin = root.join("bin");
    let fake = write(&bin, "handarm-launch", HANGING_LAUNCH);
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let text = "[[axis]]\nname = \"mu\"\nvalues = [0.4, 0.5, 0.6]\nset = [\"scene.object.mu\"]\n";
    let file = write(&root, "sweeps/stop.toml", &format!("{HEAD}{text}"));
    let out = root.join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_handarm-sweep"))
        .arg(&file)
        .args(["--jobs", "2", "--out"])
        .arg(&out)
        .arg("--bin-dir")
        .arg(&bin)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // run 1 ended, so runs 2 and 3 are both waiting
    let deadline = Instant::now() + Duration::from_secs(20);
    let started = |i: usize, mu: &str| out.join(format!("runs/00{i}-mu{mu}/started")).exists();
    while !(started(2, "0.5") && started(3, "0.6")) {
        assert!(Instant::now() < deadline, "runs 2 and 3 never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: plain kill(2) of our own child.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(130),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("1 of 3 runs finished (interrupted): ok 1"),
        "{stdout}"
    );
    for dir in ["002-mu0.5", "003-mu0.6"] {
        let note = out.join("runs").join(dir).join("interrupted");
        assert!(note.exists(), "{dir} got no SIGINT");
    }
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    assert!(
        std::fs::read_to_string(out.join("report.md"))
            .unwrap()
            .contains("1 of 3 runs finished (interrupted)")
    );
}
