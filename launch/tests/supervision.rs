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

/// Shell that puts the two verdict files the summary merges into `{run_dir}`: the task's
/// result and the plant's truth result (with one failed check when not ok). (The JSON is
/// written here and copied: braces in a launch file's args are placeholders.)
fn verdicts(dir: &Path, task: &str, truth: &str) -> String {
    let failed = if truth == "ok" {
        serde_json::json!([])
    } else {
        serde_json::json!(["object_on_support: 4 mm off"])
    };
    let t = dir.join(format!("task-{task}.json"));
    let p = dir.join(format!("truth-{truth}.json"));
    std::fs::write(&t, serde_json::json!({ "result": task }).to_string()).unwrap();
    std::fs::write(
        &p,
        serde_json::json!({ "truth": { "result": truth, "failed": failed, "checks": [] } })
            .to_string(),
    )
    .unwrap();
    let run = dir.join("run");
    format!(
        "cp {} {r}/mlc-master.json; cp {} {r}/plant-sim.json",
        t.display(),
        p.display(),
        r = run.display()
    )
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("run/summary.json")).expect("summary.json");
    serde_json::from_str(&text).unwrap()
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
    assert_eq!(
        out.status.code(),
        Some(3),
        "a dead child ends the run with 3: {err}"
    );
    assert!(
        err.contains("\"crasher\" died: exit code 3"),
        "stderr: {err}"
    );
    let s = summary(&d.0);
    assert_eq!(s["ended"], "process_died");
    assert_eq!(s["task"]["missing"], "mlc-master.json", "{s:#}");
    assert!(
        s["task"]["why"]
            .as_str()
            .is_some_and(|w| w.contains("process_died")),
        "{s:#}"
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
    let main = format!("sleep 0.3; {}; echo done", verdicts(&d.0, "ok", "ok"));
    let file = launch_file(&d.0, &[("a", &a, false), ("main", &main, true)]);
    let out = launch(&d.0, &file);
    assert_eq!(
        out.status.code(),
        Some(0),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!alive(read_pid(&d.0, "a")));
    assert!(String::from_utf8_lossy(&out.stdout).contains("[main] done"));
    let s = summary(&d.0);
    assert_eq!(
        (s["ended"].as_str(), s["result"].as_str()),
        (Some("completed"), Some("ok"))
    );
}

#[test]
fn a_completed_run_whose_truth_check_failed_exits_1_naming_the_check() {
    let d = TempDir::new("truthfail");
    let main = verdicts(&d.0, "ok", "failed");
    let file = launch_file(&d.0, &[("main", &main, true)]);
    let out = launch(&d.0, &file);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(
        stdout.contains("result: FAILED (truth: failed)")
            && stdout.contains("truth check failed: object_on_support: 4 mm off"),
        "{stdout}"
    );
    let s = summary(&d.0);
    assert_eq!(
        (s["ended"].as_str(), s["result"].as_str()),
        (Some("completed"), Some("failed"))
    );
}

#[test]
fn a_failed_task_exits_1_and_says_task_failed() {
    let d = TempDir::new("taskfail");
    let main = format!("{}; exit 1", verdicts(&d.0, "failed", "ok"));
    let file = launch_file(&d.0, &[("main", &main, true)]);
    let out = launch(&d.0, &file);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary(&d.0)["ended"], "task_failed");
}

#[test]
fn a_run_past_its_timeout_exits_3_and_says_timed_out() {
    let d = TempDir::new("timeout");
    let file = launch_file(&d.0, &[("main", "exec sleep 30", true)]);
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("timeout_s = 20.0", "timeout_s = 1.0");
    std::fs::write(&file, text).unwrap();
    let out = launch(&d.0, &file);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&d.0);
    assert_eq!(s["ended"], "timed_out");
    assert_eq!(s["task"]["missing"], "mlc-master.json", "{s:#}");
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
    let s = summary(&d.0);
    assert_eq!(s["ended"], "stopped_by_signal");
    assert!(s["task"].is_object(), "{s:#}");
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
    assert_eq!(out.status.code(), Some(2), "{err}");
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
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("sometimes"),
        "stderr: {err}"
    );
}

#[test]
fn a_run_leaves_nothing_in_dev_shm() {
    let d = TempDir::new("shm");
    let main = format!("sleep 0.2; {}", verdicts(&d.0, "ok", "ok"));
    let file = launch_file(&d.0, &[("main", &main, true)]);
    let out = launch(&d.0, &file);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left = handarm_runtime::domain_files(&domain(&d.0));
    assert!(left.is_empty(), "left behind: {left:?}");
    // The launcher wrote the summary files even though no process wrote its part.
    let summary = std::fs::read_to_string(d.0.join("run/summary.json")).unwrap();
    assert!(summary.contains("\"outcome\": \"completed\""), "{summary}");
}

fn wait_for_file(p: &Path, timeout: Duration) {
    let t0 = Instant::now();
    while !p.exists() {
        assert!(
            t0.elapsed() < timeout,
            "no {} after {timeout:?}",
            p.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_second_launcher_on_a_live_domain_is_refused_naming_the_first_ones_pid() {
    let d = TempDir::new("guard");
    let started = d.0.join("started");
    let main = format!(
        "touch {}; sleep 1.5; {}",
        started.display(),
        verdicts(&d.0, "ok", "ok")
    );
    let file = launch_file(&d.0, &[("main", &main, true)]);
    let first = Command::new(LAUNCHER)
        .arg(&file)
        .args(["--domain", &domain(&d.0)])
        .arg("--run-dir")
        .arg(d.0.join("run"))
        .arg("--quiet")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_file(&started, Duration::from_secs(10));
    // a second launcher, with a run folder of its own
    let t0 = Instant::now();
    let second = Command::new(LAUNCHER)
        .arg(&file)
        .args(["--domain", &domain(&d.0)])
        .arg("--run-dir")
        .arg(d.0.join("run2"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("handarm-launch pid {}", first.id())) && err.contains(&domain(&d.0)),
        "the refusal must name the running launcher's pid {}: {err}",
        first.id()
    );
    assert!(
        t0.elapsed() < Duration::from_secs(1),
        "refused after {:?}",
        t0.elapsed()
    );
    assert!(
        !d.0.join("run2/pids").exists(),
        "the second launcher started something"
    );
    // a process that the running launcher did not start is refused as well
    let stray = handarm_runtime::Runtime::new(&domain(&d.0), "stray").unwrap_err();
    assert!(
        stray.to_string().contains(&format!("pid {}", first.id())),
        "{stray}"
    );
    let out = first.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "the first run must complete undisturbed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left = handarm_runtime::domain_files(&domain(&d.0));
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_killed_launchers_children_stop_and_its_domain_is_free_for_the_next_run() {
    let d = TempDir::new("kill9");
    let a = sleeper(&d.0, "a");
    let file = launch_file(&d.0, &[("a", &a, false), ("main", "exec sleep 30", true)]);
    let launcher = Command::new(LAUNCHER)
        .arg(&file)
        .args(["--domain", &domain(&d.0)])
        .arg("--run-dir")
        .arg(d.0.join("run"))
        .arg("--quiet")
        .spawn()
        .unwrap();
    wait_for_file(&d.0.join("a.pid"), Duration::from_secs(10));
    let pid = read_pid(&d.0, "a");
    // SAFETY: SIGKILL to our own child.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGKILL) };
    let _ = launcher.wait_with_output();
    let t0 = Instant::now();
    while alive(pid) {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "child {pid} outlived its launcher"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let main = verdicts(&d.0, "ok", "ok");
    let next = launch_file(&d.0, &[("main", &main, true)]);
    let out = launch(&d.0, &next);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left = handarm_runtime::domain_files(&domain(&d.0));
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_reused_run_folder_shows_nothing_of_the_previous_run() {
    let d = TempDir::new("reuse");
    let run = d.0.join("run");
    std::fs::create_dir_all(run.join("report")).unwrap();
    for f in [
        "mlc-master.json",
        "plant-sim.json",
        "summary.json",
        "loops.json",
        "run.mcap",
    ] {
        std::fs::write(
            run.join(f),
            r#"{"result": "ok", "phases": [{"name": "old"}]}"#,
        )
        .unwrap();
    }
    std::fs::write(run.join("report/report.md"), "old").unwrap();
    let file = launch_file(&d.0, &[("main", "sleep 0.2; exit 4", true)]);
    let out = launch(&d.0, &file);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&d.0);
    assert_eq!(s["task"]["missing"], "mlc-master.json", "{s:#}");
    assert_eq!(s["plant"]["missing"], "plant-sim.json", "{s:#}");
    assert!(!run.join("run.mcap").exists() && !run.join("report").exists());
}

#[test]
fn a_closed_stdout_and_stderr_neither_crash_the_launcher_nor_skip_its_end() {
    let d = TempDir::new("epipe");
    let main = format!(
        "for i in 1 2 3 4 5 6 7 8 9 10; do echo line $i; echo err $i >&2; sleep 0.05; done; {}",
        verdicts(&d.0, "ok", "ok")
    );
    let file = launch_file(&d.0, &[("main", &main, true)]);
    let mut child = Command::new(LAUNCHER)
        .arg(&file)
        .args(["--domain", &domain(&d.0)])
        .arg("--run-dir")
        .arg(d.0.join("run"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // the readers go away at once: every write of the launcher meets EPIPE
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0), "the launcher must end normally");
    let s = summary(&d.0);
    assert_eq!(s["result"], "ok");
    let log = std::fs::read_to_string(d.0.join("run/main.log")).unwrap();
    assert!(log.contains("line 10") && log.contains("err 10"), "{log}");
}

/// A stand-in handarm binary: takes the common arguments; under `--check` it runs `check`
/// (else it sleeps).
fn fake_binary(dir: &Path, name: &str, check: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!(
            "#!/bin/sh\nfor a in \"$@\"; do if [ \"$a\" = --check ]; then {check}; fi; done\necho ran > {}/{name}.ran\nexec sleep 30\n",
            dir.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

fn with_fake(dir: &Path, bin: &Path, main: &str) -> PathBuf {
    let file = launch_file(dir, &[("main", main, true)]);
    let text = std::fs::read_to_string(&file).unwrap().replacen(
        "[[process]]",
        &format!(
            "[[process]]\nname = \"fake\"\nbin = \"{}\"\nrate_hz = 10.0\nargs = [\"--scene\", \"x.toml\"]\n\n[[process]]",
            bin.display()
        ),
        1,
    );
    std::fs::write(&file, text).unwrap();
    file
}

#[test]
fn a_child_rejecting_its_inputs_under_check_stops_the_launch_before_anything_starts() {
    let d = TempDir::new("preflight");
    let bin = fake_binary(
        &d.0,
        "fake",
        "echo 'scene x.toml: object.mass = -0.1 must be > 0' >&2; exit 2",
    );
    let out = launch(&d.0, &with_fake(&d.0, &bin, "exec sleep 30"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("\"fake\"") && err.contains("object.mass = -0.1 must be > 0"),
        "the child's own words must be shown: {err}"
    );
    assert!(!d.0.join("fake.ran").exists(), "the child ran for real");
    assert!(!d.0.join("run/pids").exists(), "a process was started");
}

#[test]
fn a_child_ignoring_check_is_killed_at_the_limit_and_named() {
    let d = TempDir::new("nocheck");
    let bin = fake_binary(&d.0, "fake", "true");
    let t0 = Instant::now();
    let out = launch(&d.0, &with_fake(&d.0, &bin, "exec sleep 30"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("fake does not support --check"), "{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(25),
        "took {:?}",
        t0.elapsed()
    );
    assert!(!d.0.join("run/pids").exists(), "a process was started");
    let ran = std::fs::read_to_string(d.0.join("fake.ran")).unwrap_or_default();
    assert_eq!(ran.trim(), "ran", "the stand-in ran under --check");
}

#[test]
fn a_child_passing_its_check_is_then_started() {
    let d = TempDir::new("checkok");
    let bin = fake_binary(&d.0, "fake", "exit 0");
    let main = format!("sleep 0.3; {}", verdicts(&d.0, "ok", "ok"));
    let file = with_fake(&d.0, &bin, &main);
    let out = launch(&d.0, &file);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        d.0.join("fake.ran").exists(),
        "the checked child was not started"
    );
}
