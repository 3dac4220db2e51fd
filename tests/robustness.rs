//! A launcher and runtime that cannot be tricked, crashed or left dirty: a second launcher
//! on a live domain, closed output pipes, launch-file bounds, the `--check` preflight, exit
//! codes, and nothing left in `/dev/shm` or iceoryx2's folders after Ctrl-C at any moment,
//! a stop past the grace period, or a killed launcher.

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use handarm_system_tests::{Scratch, bin_dir, root};

/// A copy of a shipped launch file in `dir`, its relative paths made absolute, edited by `f`.
fn launch_copy(dir: &Path, shipped: &str, f: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(root().join(shipped)).unwrap();
    let abs = text.replace("\"../", &format!("\"{}/", root().display()));
    let p = dir.join("launch.toml");
    std::fs::write(&p, f(abs)).unwrap();
    p
}

fn alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    unsafe { libc::kill(pid as i32, 0) == 0 }
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: a signal to a process this test started (or one of its launcher's children).
    unsafe { libc::kill(pid as i32, sig) };
}

/// Every child pid of the run (from the launcher's pid list).
fn child_pids(s: &Scratch) -> Vec<u32> {
    std::fs::read_to_string(s.run_dir().join("pids"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.split_once(' ')?.1.parse().ok())
        .collect()
}

/// Waits until the file exists; panics after `timeout`.
fn wait_for(p: &Path, timeout: Duration) {
    let t0 = Instant::now();
    while !p.exists() {
        assert!(
            t0.elapsed() < timeout,
            "no {} after {timeout:?}",
            p.display()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn wait_exit(launcher: Child, timeout: Duration) -> std::process::Output {
    let t0 = Instant::now();
    let pid = launcher.id();
    let waiter = std::thread::spawn(move || launcher.wait_with_output().unwrap());
    while !waiter.is_finished() {
        if t0.elapsed() > timeout {
            signal(pid, libc::SIGKILL);
            panic!("the launcher did not exit within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    waiter.join().unwrap()
}

#[test]
fn a_second_launcher_on_a_live_domain_is_refused_naming_the_first_and_the_run_completes() {
    let s = Scratch::new("guard");
    let first = s.spawn("launch/sim-lockstep.toml", &["--quiet"]);
    s.pid_of("mlc-master", Duration::from_secs(60));
    let t0 = Instant::now();
    let second = std::process::Command::new(bin_dir().join("handarm-launch"))
        .arg(root().join("launch/sim-lockstep.toml"))
        .args(["--domain", &s.domain, "--quiet"])
        .arg("--run-dir")
        .arg(s.dir.join("second"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("handarm-launch pid {}", first.id())),
        "the refusal must name the running launcher {}: {err}",
        first.id()
    );
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "refused after {:?}",
        t0.elapsed()
    );
    let out = wait_exit(first, Duration::from_secs(900));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.run_dir().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "the first run must complete ok: {}\n{summary:#}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary["ended"], "completed");
    assert_eq!(summary["result"], "ok");
    s.assert_no_shm_leftovers();
}

#[test]
fn a_closed_stdout_neither_crashes_the_launcher_nor_skips_the_report() {
    let s = Scratch::new("epipe");
    let mut launcher = s.spawn("launch/sim-lockstep.toml", &[]);
    // `handarm-launch ... | true`: the reader is gone before the first line
    drop(launcher.stdout.take());
    let out = wait_exit(launcher, Duration::from_secs(900));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        s.run_dir().join("report/report.md").is_file(),
        "the report step did not run: {err}"
    );
    for log in ["plant-sim.log", "mlc-master.log"] {
        let text = std::fs::read_to_string(s.run_dir().join(log)).unwrap();
        assert!(!text.contains("panicked"), "{log}: {text}");
    }
    s.assert_no_shm_leftovers();
}

#[test]
fn launch_file_durations_out_of_range_are_refused_at_load_naming_field_value_and_range() {
    let s = Scratch::new("bounds");
    for (edit, want) in [
        (
            "stop_grace_s = 0.0",
            "run.stop_grace_s = 0 is outside the allowed range [1, 60] s",
        ),
        (
            "timeout_s = 1.8e19",
            "run.timeout_s = 18000000000000000000 is outside the allowed range [1, 86400] s",
        ),
        (
            "stop_grace_s = 1.8e19",
            "run.stop_grace_s = 18000000000000000000 is outside the allowed range",
        ),
    ] {
        let key = edit.split(" =").next().unwrap();
        let file = launch_copy(&s.dir, "launch/sim-lockstep.toml", |t| {
            t.lines()
                .map(|l| {
                    if l.starts_with(key) {
                        edit.to_owned()
                    } else {
                        l.to_owned()
                    }
                })
                .collect::<Vec<_>>()
                .join("\n")
        });
        let run = s.launch(file.to_str().unwrap(), &["--quiet"]);
        let err = run.stderr();
        assert_eq!(run.out.status.code(), Some(2), "{edit}: {err}");
        assert!(
            err.contains(want) && err.contains("launch.toml"),
            "{edit}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(!s.run_dir().join("pids").exists(), "a process was started");
    }
}

#[test]
fn a_process_given_another_tick_rate_than_the_plant_is_refused_naming_both() {
    let s = Scratch::new("tickrate");
    let file = launch_copy(&s.dir, "launch/sim-lockstep.toml", |t| {
        let (head, tail) = t.split_at(t.find("name = \"mlc-master\"").unwrap());
        format!(
            "{head}{}",
            tail.replacen("\"--tick-rate\", \"1000\"", "\"--tick-rate\", \"2000\"", 1)
        )
    });
    let run = s.launch(file.to_str().unwrap(), &["--quiet"]);
    let err = run.stderr();
    assert_eq!(run.out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("\"mlc-master\"")
            && err
                .contains("--tick-rate 2000 Hz differs from the clock master's tick rate 1000 Hz"),
        "{err}"
    );
    // the same through --arg: the edited command line is checked too
    let run = s.launch(
        "launch/sim-lockstep.toml",
        &["--quiet", "--arg", "llc-arm=--tick-rate=2000"],
    );
    assert_eq!(run.out.status.code(), Some(2), "{}", run.stderr());
    assert!(
        run.stderr().contains("--tick-rate is given 2 times"),
        "{}",
        run.stderr()
    );
}

#[test]
fn a_domain_too_long_is_refused_naming_the_limit_and_the_value() {
    let s = Scratch::new("longdom");
    let long = "d".repeat(handarm_msgs::ServiceNames::MAX_DOMAIN_LEN + 1);
    let out = std::process::Command::new(bin_dir().join("handarm-launch"))
        .arg(root().join("launch/sim-lockstep.toml"))
        .args(["--domain", &long, "--quiet"])
        .arg("--run-dir")
        .arg(s.run_dir())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&long)
            && err.contains(&format!(
                "1 to {} characters",
                handarm_msgs::ServiceNames::MAX_DOMAIN_LEN
            )),
        "{err}"
    );
}

#[test]
fn a_scene_with_an_unknown_field_fails_the_preflight_before_anything_starts() {
    let s = Scratch::new("preflight");
    let scene = std::fs::read_to_string(root().join("scenes/thesis.toml")).unwrap();
    let bad_scene = s.dir.join("scene.toml");
    std::fs::write(
        &bad_scene,
        scene.replacen("[object]", "[object]\ndensity_typo = 3.0", 1),
    )
    .unwrap();
    let file = launch_copy(&s.dir, "launch/sim-lockstep.toml", |t| {
        t.replace(
            &format!("{}/scenes/thesis.toml", root().display()),
            &bad_scene.display().to_string(),
        )
    });
    let t0 = Instant::now();
    let run = s.launch(file.to_str().unwrap(), &["--quiet"]);
    let err = run.stderr();
    assert_eq!(run.out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("preflight") && err.contains("\"plant-sim\"") && err.contains("density_typo"),
        "the child's error must be shown: {err}"
    );
    assert!(!s.run_dir().join("pids").exists(), "a process was started");
    assert!(
        t0.elapsed() < Duration::from_secs(25),
        "took {:?}",
        t0.elapsed()
    );
    s.assert_no_shm_leftovers();
}

/// Ctrl-C `after` the first child was started (or, with `None`, 50 ms after the launcher
/// started, i.e. in its preflight): the launcher exits 130, every child is gone, nothing of
/// the domain is left.
fn ctrl_c_leaves_nothing(tag: &str, after: Option<Duration>) {
    let s = Scratch::new(tag);
    let t0 = Instant::now();
    let launcher = s.spawn("launch/sim.toml", &["--quiet"]);
    match after {
        Some(d) => {
            // the recorder is started first; its log file is created just before
            wait_for(&s.run_dir().join("recorder.log"), Duration::from_secs(60));
            std::thread::sleep(d);
        }
        None => std::thread::sleep(Duration::from_millis(50).saturating_sub(t0.elapsed())),
    }
    signal(launcher.id(), libc::SIGINT);
    let out = wait_exit(launcher, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{tag}: {err}");
    for pid in child_pids(&s) {
        assert!(!alive(pid), "{tag}: child {pid} still running");
    }
    let left = s.shm_leftovers();
    assert!(left.is_empty(), "{tag}: left behind: {left:?}\n{err}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(s.run_dir().join("summary.json"))
            .unwrap_or_else(|_| "null".into()),
    )
    .unwrap();
    if after.is_some() {
        assert_eq!(summary["ended"], "stopped_by_signal", "{summary:#}");
        assert!(summary["task"].is_object(), "{summary:#}");
    }
}

#[test]
fn ctrl_c_at_any_moment_of_start_up_leaves_nothing_behind() {
    ctrl_c_leaves_nothing("int-pre", None);
    // the first 0.3 s, when the children create their nodes, three times each, then later
    for round in 0..3 {
        for ms in [50, 100, 200, 300] {
            ctrl_c_leaves_nothing(
                &format!("int-{ms}-{round}"),
                Some(Duration::from_millis(ms)),
            );
        }
    }
    ctrl_c_leaves_nothing("int-1000", Some(Duration::from_millis(1000)));
}

#[test]
fn a_child_stopped_past_the_grace_period_leaves_nothing_behind() {
    let s = Scratch::new("grace");
    let launcher = s.spawn("launch/sim.toml", &["--quiet"]);
    let victim = s.pid_of("llc-finger-2", Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(1));
    // a stopped process does not run its SIGTERM handler: it gets SIGKILL after the grace
    signal(victim, libc::SIGSTOP);
    signal(launcher.id(), libc::SIGINT);
    let out = wait_exit(launcher, Duration::from_secs(60));
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!alive(victim));
    s.assert_no_shm_leftovers();
}

#[test]
fn killing_the_launcher_stops_every_child_and_the_next_run_finds_the_domain_clean() {
    let s = Scratch::new("kill9");
    let launcher = s.spawn("launch/sim.toml", &["--quiet"]);
    s.pid_of("mlc-master", Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(1));
    let pids = child_pids(&s);
    signal(launcher.id(), libc::SIGKILL);
    let _ = wait_exit(launcher, Duration::from_secs(10));
    let t0 = Instant::now();
    while pids.iter().any(|p| alive(*p)) {
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "children outlived their launcher: {:?}",
            pids.iter().filter(|p| alive(**p)).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let left = s.shm_leftovers();
    assert!(
        left.is_empty(),
        "left behind after the launcher was killed: {left:?}"
    );
    // the same domain is free and clean for the next launcher (whose pid list is awaited)
    std::fs::remove_file(s.run_dir().join("pids")).unwrap();
    let again = s.spawn("launch/sim.toml", &["--quiet"]);
    s.pid_of("mlc-master", Duration::from_secs(60));
    signal(again.id(), libc::SIGINT);
    let out = wait_exit(again, Duration::from_secs(60));
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    s.assert_no_shm_leftovers();
}
