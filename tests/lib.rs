//! Helpers for the system tests: run a shipped launch file through the real launcher, in a
//! domain and run folder of the test's own, and read what the run left behind.
//!
//! The process binaries are found beside the test executable's folder
//! (`target/<profile>/`): `cargo nextest run --workspace --release` builds every binary of
//! the workspace before any test runs, since each binary crate has integration tests.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The binaries the system tests start: the shipped launch files' and the tools (report,
/// replay, the bridge across hosts).
pub const BINARIES: [&str; 12] = [
    "handarm-launch",
    "sim-fused",
    "plant-sim",
    "vllc-finger",
    "llc-finger",
    "llc-arm",
    "mlc-master",
    "recorder",
    "handarm-report",
    "dxl-emu",
    "handarm-replay",
    "bridge",
];

/// The workspace root (shipped launch, robot, scene and task files live under it).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_owned()
}

/// `target/<profile>/`, where cargo put the binaries; panics naming any that is missing.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    // target/<profile>/deps/<test> -> target/<profile>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test executable in target/<profile>/deps")
        .to_owned();
    let missing: Vec<&str> = BINARIES
        .iter()
        .copied()
        .filter(|b| !dir.join(b).is_file())
        .collect();
    assert!(
        missing.is_empty(),
        "binaries {missing:?} not in {}: run `cargo build --release --workspace --bins` (or the README's test command)",
        dir.display()
    );
    dir
}

/// A test's own domain and run folder; the folder is removed on drop unless the test failed
/// (then it stays for the logs, and its path is printed).
#[derive(Debug)]
pub struct Scratch {
    /// iceoryx2 domain of this run
    pub domain: String,
    /// run folder (logs, summary)
    pub dir: PathBuf,
}

impl Scratch {
    /// A fresh domain and folder named after `tag` and this process.
    pub fn new(tag: &str) -> Scratch {
        let domain = format!("sys-{tag}-{}", std::process::id());
        let dir = std::env::temp_dir().join(&domain);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create scratch folder");
        Scratch { domain, dir }
    }

    /// The run folder the launcher writes to.
    pub fn run_dir(&self) -> PathBuf {
        self.dir.join("run")
    }

    /// Files of this domain still in /dev/shm or under /tmp/iceoryx2
    /// ([`handarm_runtime::domain_files`]).
    pub fn shm_leftovers(&self) -> Vec<String> {
        handarm_runtime::domain_files(&self.domain)
    }

    /// Fails the test naming every file of this domain still in /dev/shm or /tmp/iceoryx2.
    pub fn assert_no_shm_leftovers(&self) {
        let left = self.shm_leftovers();
        assert!(left.is_empty(), "left behind: {left:?}");
    }

    /// The launcher's command for `launch_file` (relative to the workspace root). With
    /// `HANDARM_TEST_BIN_DIR` set, the launcher starts the processes from that folder
    /// (`--bin-dir`, e.g. wrappers around the real binaries) instead of its own.
    pub fn command(&self, launch_file: &str, extra: &[&str]) -> Command {
        let mut c = Command::new(bin_dir().join("handarm-launch"));
        c.arg(root().join(launch_file))
            .args(["--domain", &self.domain])
            .arg("--run-dir")
            .arg(self.run_dir());
        if let Some(d) = std::env::var_os("HANDARM_TEST_BIN_DIR")
            && !extra.contains(&"--bin-dir")
        {
            c.arg("--bin-dir").arg(d);
        }
        c.args(extra).stdin(Stdio::null());
        c
    }

    /// Runs `launch_file` to the end.
    pub fn launch(&self, launch_file: &str, extra: &[&str]) -> Run {
        let t0 = Instant::now();
        let out = self
            .command(launch_file, extra)
            .output()
            .expect("start the launcher");
        let wall = t0.elapsed();
        let summary = std::fs::read_to_string(self.run_dir().join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(Value::Null);
        Run { out, summary, wall }
    }

    /// Starts `launch_file` and returns at once (for fault injection).
    pub fn spawn(&self, launch_file: &str, extra: &[&str]) -> Child {
        self.command(launch_file, extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the launcher")
    }

    /// Waits until the launcher has written the pid list, then returns the pid of `process`.
    pub fn pid_of(&self, process: &str, timeout: Duration) -> u32 {
        let t0 = Instant::now();
        loop {
            if let Ok(text) = std::fs::read_to_string(self.run_dir().join("pids"))
                && let Some(pid) = text.lines().find_map(|l| {
                    let (n, p) = l.split_once(' ')?;
                    (n == process).then(|| p.parse().ok()).flatten()
                })
            {
                return pid;
            }
            assert!(
                t0.elapsed() < timeout,
                "no pid of {process} after {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("run folder kept for inspection: {}", self.dir.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// What a finished launcher run left.
#[derive(Debug)]
pub struct Run {
    /// exit status and output of the launcher
    pub out: Output,
    /// `summary.json` (Null if none)
    pub summary: Value,
    /// wall-clock duration
    pub wall: Duration,
}

impl Run {
    /// The launcher's stderr, as text.
    pub fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.out.stderr).into_owned()
    }

    /// The launcher's stdout (children's prefixed logs and the summary table), as text.
    pub fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.out.stdout).into_owned()
    }

    /// Panics with the tail of the logs unless the launcher exited 0.
    pub fn assert_success(&self) {
        if !self.out.status.success() {
            let so = self.stdout();
            let tail: Vec<&str> = so.lines().rev().take(60).collect();
            panic!(
                "launcher failed ({}):\n--- stderr\n{}\n--- stdout (last 60 lines, newest first)\n{}",
                self.out.status,
                self.stderr(),
                tail.join("\n")
            );
        }
    }

    /// A number of the summary at a JSON pointer (e.g. `/plant/final_pos_err_m`).
    pub fn num(&self, pointer: &str) -> f64 {
        self.summary
            .pointer(pointer)
            .and_then(Value::as_f64)
            .unwrap_or_else(|| panic!("summary has no number at {pointer}: {:#}", self.summary))
    }
}

/// A test's own node in a running system, watching `task/state` and one process's
/// `status/<process>` (and publishing injections through [`Observer::rt`]).
pub struct Observer {
    // fields drop in order: the ports before the node, so the node's drop can remove the
    // domain's last files
    task: handarm_runtime::Subscriber<handarm_msgs::TaskState>,
    status: handarm_runtime::Subscriber<handarm_msgs::ProcessStatus>,
    /// the test's node in the run's domain
    pub rt: handarm_runtime::Runtime,
}

impl Observer {
    /// Joins `s`'s domain as `node`, watching `status/<process>`.
    pub fn new(s: &Scratch, node: &str, process: &str) -> Self {
        use handarm_runtime::InputKind;
        let rt = handarm_runtime::Runtime::guest(&s.domain, node).expect("test node");
        let names = rt.names().clone();
        let task = rt
            .subscriber(&names.task_state(), InputKind::Sensor)
            .expect("task/state");
        let status = rt
            .subscriber(&names.status(process), InputKind::Sensor)
            .expect("status");
        Self { rt, task, status }
    }

    /// Polls `task/state` until its phase is `phase` or later; panics after `timeout`.
    pub fn wait_for_phase(&mut self, phase: handarm_msgs::codes::TaskPhase, timeout: Duration) {
        let t0 = Instant::now();
        loop {
            if let Ok(Some(t)) = self.task.latest()
                && t.phase_kind >= phase.code()
            {
                return;
            }
            assert!(
                t0.elapsed() < timeout,
                "task did not reach {phase:?} in {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Polls the watched status until it reports SAFE; returns when, why and which input
    /// (`None` if not within `timeout`).
    pub fn wait_for_safe(
        &mut self,
        timeout: Duration,
    ) -> Option<(Instant, handarm_msgs::codes::SafeReason, u32)> {
        use handarm_msgs::codes::{ProcessState, SafeReason};
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(s)) = self.status.latest()
                && s.state == ProcessState::Safe.code()
            {
                let why = SafeReason::try_from(s.safe_reason).ok()?;
                return Some((Instant::now(), why, s.safe_input));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        None
    }
}

/// Makes the Python venv `venv` (`python3 -m venv`) unless it has its `bin/python`; on a
/// fresh machine with only the Rust toolchain, Python and its venv module come first from
/// the distribution's packages (Debian, apt-get as root). Panics naming what failed.
pub fn make_venv(venv: &Path) {
    if venv.join("bin/python").is_file() {
        return;
    }
    let make = || {
        Command::new("python3")
            .args(["-m", "venv"])
            .arg(venv)
            .status()
            .is_ok_and(|s| s.success())
    };
    if make() {
        return;
    }
    let _ = std::fs::remove_dir_all(venv);
    let installed = apt_get_install(&["python3", "python3-venv", "python3-pip"]);
    assert!(
        installed && make(),
        "python3 -m venv {} failed, and apt-get could not install python3-venv",
        venv.display()
    );
}

/// Installs Debian packages (`apt-get update`, then `apt-get install -y`, as root) for a
/// test that needs a tool the machine lacks; returns whether apt-get succeeded. Tests run
/// in parallel processes, and on a fresh machine several install at once: one apt-get at a
/// time (an exclusive `flock` on `<tmp>/handarm-apt.lock`, util-linux), and dpkg's own lock
/// waited for (`DPkg::Lock::Timeout`) should anything else hold it.
pub fn apt_get_install(packages: &[&str]) -> bool {
    let lock = std::env::temp_dir().join("handarm-apt.lock");
    Command::new("flock")
        .arg(&lock)
        .args([
            "sh",
            "-c",
            "apt-get -qq -o DPkg::Lock::Timeout=600 update && DEBIAN_FRONTEND=noninteractive \
             apt-get -qq -o DPkg::Lock::Timeout=600 install -y \"$@\"",
            "apt-get-install",
        ])
        .args(packages)
        .status()
        .unwrap_or_else(|e| panic!("run flock and apt-get to install {packages:?}: {e}"))
        .success()
}
