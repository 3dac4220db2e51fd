//! The launcher as a user runs it: real child processes (shell scripts stand in for the
//! controllers), real signals, real exit codes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const LAUNCHER: &str = env!("CARGO_BIN_EXE_handarm-launch");

struct TempDir(PathBuf);
impl TempDir {
    fn new(tag: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("handarm-sup-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A launch file of `/bin/sh -c` children: (name, script, ends_run).
fn launch_file(dir: &Path, procs: &[(&str, &str, bool)]) -> PathBuf {
    let mut text =
        String::from("[run]\nclock = \"realtime\"\ntimeout_s = 20.0\nstop_grace_s = 1.0\n");
    for (name, script, ends) in procs {
        text += &format!(
            "\n[[process]]\nname = \"{name}\"\nbin = \"/bin/sh\"\nrate_hz = 10.0\ncommon_args = false\nends_run = {ends}\nargs = [\"-c\", {script:?}]\n"
        );
    }
    let p = dir.join("launch.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Every test runs in its own iceoryx2 domain, named after its folder.
fn domain(dir: &Path) -> String {
    dir.file_name().unwrap().to_string_lossy().into_owned()
}

fn launch(dir: &Path, file: &Path) -> Output {
    Command::new(LAUNCHER)
        .arg(file)
        .args(["--domain", &domain(dir)])
        .arg("--run-dir")
        .arg(dir.join("run"))
        .output()
        .unwrap()
}

fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    unsafe { libc::kill(pid, 0) == 0 }
}

/// Each long-lived child writes its pid to a file so the test can check it was stopped.
fn sleeper(dir: &Path, name: &str) -> String {
    format!(
        "echo $$ > {}/{name}.pid; echo hello from {name}; exec sleep 30",
        dir.display()
    )
}

fn read_pid(dir: &Path, name: &str) -> i32 {
    std::fs::read_to_string(dir.join(format!("{name}.pid")))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn a_dead_child_stops_the_rest_and_is_named() {
    let d = TempDir::new("dead");
    let a = sleeper(&d.0, "a");
    let b = sleeper(&d.0, "b");
    let file = launch_file(
        &d.0,
        &[
            ("a", &a, false),
            ("b", &b, false),
            ("crasher", "sleep 0.5; exit 3", false),
            ("main", "sleep 30", true),
        ],
    );
    let t0 = Instant::now();
    let out = launch(&d.0, &file);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "launcher must fail when a child dies"
    );
    assert!(
        err.contains("\"crasher\" died: exit code 3"),
        "stderr: {err}"
    );
    assert!(t0.elapsed() < Duration::from_secs(10));
    for n in ["a", "b"] {
        assert!(
            !alive(read_pid(&d.0, n)),
            "{n} still running after the launcher exited"
        );
    }
    // Log lines are prefixed on stdout and kept per child.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("[a] hello from a"), "stdout: {stdout}");
    let log = std::fs::read_to_string(d.0.join("run/b.log")).unwrap();
    assert_eq!(log.trim(), "hello from b");
}

#[test]
fn the_ending_process_completes_the_run() {
    let d = TempDir::new("ok");
    let a = sleeper(&d.0, "a");
    let file = launch_file(
        &d.0,
        &[("a", &a, false), ("main", "sleep 0.3; echo done", true)],
    );
    let out = launch(&d.0, &file);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!alive(read_pid(&d.0, "a")));
    assert!(String::from_utf8_lossy(&out.stdout).contains("[main] done"));
}

#[test]
fn sigint_stops_everything_in_order() {
    let d = TempDir::new("int");
    // Each child appends its name to a shared file when it gets SIGTERM: the order of the
    // lines is the stop order.
    let order = d.0.join("order");
    let script = |n: &str| {
        format!(
            "echo $$ > {dir}/{n}.pid; trap 'echo {n} >> {o}; exit 0' TERM; while true; do sleep 0.05; done",
            dir = d.0.display(),
            o = order.display()
        )
    };
    let (p, l, m) = (script("plant"), script("llc"), script("mlc"));
    let file = launch_file(
        &d.0,
        &[("plant", &p, false), ("llc", &l, false), ("mlc", &m, true)],
    );
    let child = Command::new(LAUNCHER)
        .arg(&file)
        .args(["--domain", &domain(&d.0)])
        .arg("--run-dir")
        .arg(d.0.join("run"))
        .arg("--quiet")
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !["plant", "llc", "mlc"]
        .iter()
        .all(|n| d.0.join(format!("{n}.pid")).exists())
    {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "children did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130));
    let lines: Vec<String> = std::fs::read_to_string(&order)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    assert_eq!(
        lines,
        ["mlc", "llc", "plant"],
        "stop order must be reverse start order"
    );
}

#[test]
fn a_missing_binary_fails_before_anything_starts() {
    let d = TempDir::new("missing");
    let a = sleeper(&d.0, "a");
    let file = launch_file(&d.0, &[("a", &a, true)]);
    let text = std::fs::read_to_string(&file).unwrap()
        + "\n[[process]]\nname = \"ghost\"\nbin = \"no-such-binary\"\nrate_hz = 1.0\n";
    std::fs::write(&file, text).unwrap();
    let out = launch(&d.0, &file);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("\"ghost\"") && err.contains("no-such-binary"),
        "stderr: {err}"
    );
    assert!(
        !d.0.join("a.pid").exists(),
        "nothing may start when a binary is missing"
    );
}

#[test]
fn a_malformed_launch_file_fails_naming_the_line() {
    let d = TempDir::new("malformed");
    let file = d.0.join("bad.toml");
    std::fs::write(&file, "[run]\nclock = \"sometimes\"\n").unwrap();
    let out = launch(&d.0, &file);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("bad.toml") && err.contains("sometimes"),
        "stderr: {err}"
    );
}

#[test]
fn a_run_leaves_nothing_in_dev_shm() {
    let d = TempDir::new("shm");
    let file = launch_file(&d.0, &[("main", "sleep 0.2", true)]);
    let out = launch(&d.0, &file);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left = handarm_runtime::domain_files(&domain(&d.0));
    assert!(left.is_empty(), "left behind: {left:?}");
    // The launcher wrote the summary files even though no process wrote its part.
    let summary = std::fs::read_to_string(d.0.join("run/summary.json")).unwrap();
    assert!(summary.contains("\"outcome\": \"completed\""), "{summary}");
}
