//! Starting, watching and stopping the children of a launch file.
//!
//! The contract of docs/DESIGN.md ("Safety contract"): a child that dies raises estop, the rest
//! stop in order (reverse start order: the MLC first, plant-sim last), and the launcher
//! exits non-zero naming the child and its exit status. Ctrl-C (SIGINT/SIGTERM to the
//! launcher) stops everything in the same order. Children run in their own process group,
//! so a terminal's Ctrl-C reaches only the launcher, which then stops them in order, and
//! they get SIGTERM from the kernel if the launcher itself dies (PR_SET_PDEATHSIG).

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::LaunchError;
use crate::config::LaunchFile;

/// How often the supervisor looks at its children.
const POLL: Duration = Duration::from_millis(10);
/// How long a child with a `ready_file` may take to create it.
const READY_TIMEOUT: Duration = Duration::from_secs(30);

/// Options of one run that do not come from the launch file.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// iceoryx2 domain of this run (overrides the launch file's)
    pub domain: String,
    /// where bare `bin` names are looked up
    pub bin_dir: PathBuf,
    /// this run's folder: child logs and the summary go here
    pub run_dir: PathBuf,
    /// echo the children's log lines, prefixed with their names, to stdout
    pub echo: bool,
    /// when the run completes, stop the children in reverse order as always, but before
    /// stopping `before` give `child` up to the stop grace to exit by itself (a split run's
    /// world, plant-sim, waits for the bridge, which exits at the other host's bye: that
    /// host's controllers stop before the world whose sensors they read)
    pub outlived_by: Option<Outliver>,
}

/// See [`RunOptions::outlived_by`].
#[derive(Debug, Clone)]
pub struct Outliver {
    /// the child that should exit by itself first
    pub child: String,
    /// the child that is stopped only after it
    pub before: String,
}

/// What the supervisor reports to the code that drives it (estop, progress, summary).
pub trait RunHooks {
    /// Called about every 10 ms while the run goes on.
    fn poll(&mut self) {}
    /// Whether the run has ended for a reason outside the children (a host of a split run
    /// whose task ended on the other host), in words; checked after every poll.
    fn run_ended(&mut self) -> Option<String> {
        None
    }
    /// A child died unexpectedly: raise `system/estop` before anything else is stopped.
    fn raise_estop(&mut self, _reason: &str) {}
}

/// Hooks that do nothing (tests, or runs without a bus).
#[derive(Debug, Default)]
pub struct NoHooks;
impl RunHooks for NoHooks {}

/// How a run ended without error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunOutcome {
    /// the `ends_run` child exited 0 and everything was stopped
    Completed,
    /// stopped by SIGINT/SIGTERM
    Interrupted,
}

/// Exit status of a child in words: "exit code 3" or "killed by signal 9 (SIGKILL)".
pub fn describe_status(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s} ({})", signal_name(s)),
        _ => "unknown status".to_owned(),
    }
}

fn signal_name(s: i32) -> &'static str {
    match s {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGABRT => "SIGABRT",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGTERM => "SIGTERM",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGILL => "SIGILL",
        _ => "signal",
    }
}

struct Running {
    name: String,
    child: Child,
    ends_run: bool,
    /// set once the child has been reaped
    status: Option<ExitStatus>,
    pumps: Vec<JoinHandle<()>>,
}

/// The started process set.
pub struct Supervisor {
    children: Vec<Running>,
    /// where each child's `<name>.log` is
    log_dir: PathBuf,
    /// [`RunOptions::outlived_by`]
    outlived_by: Option<Outliver>,
    grace: Duration,
    timeout: Duration,
}

/// Resolves the executable of a process: a bare name in `bin_dir`, a path as given.
fn resolve_bin(bin: &str, bin_dir: &Path) -> PathBuf {
    if bin.contains('/') {
        PathBuf::from(bin)
    } else {
        bin_dir.join(bin)
    }
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

/// Copies a child's output line by line into its log file and, prefixed, to stdout (a
/// closed stdout drops the echo, never the log file or the run).
fn pump(
    name: String,
    src: impl Read + Send + 'static,
    log: Arc<Mutex<File>>,
    echo: bool,
) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let mut reader = BufReader::new(src);
        let mut line = Vec::new();
        loop {
            line.clear();
            match reader.read_until(b'\n', &mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) => {
                    if let Ok(mut f) = log.lock() {
                        let _ = f.write_all(&line);
                    }
                    if echo {
                        let text = String::from_utf8_lossy(&line);
                        let mut out = std::io::stdout().lock();
                        let _ = write!(out, "[{name}] {}", text);
                        if !text.ends_with('\n') {
                            let _ = writeln!(out);
                        }
                    }
                }
            }
        }
    })
}

/// The executable of every process, in launch-file order; fails naming the first missing
/// one (the launch file's own processes before the recorder the launcher added, so a
/// missing binary is named as the user wrote it). Checked before anything starts: a typo
/// must not leave half a robot running.
pub fn binaries(launch: &LaunchFile, bin_dir: &Path) -> Result<Vec<PathBuf>, LaunchError> {
    let bins: Vec<PathBuf> = launch
        .processes
        .iter()
        .map(|p| resolve_bin(&p.bin, bin_dir))
        .collect();
    let mut order: Vec<(&crate::config::ProcessSpec, &PathBuf)> =
        launch.processes.iter().zip(&bins).collect();
    order.sort_by_key(|(p, _)| p.name == crate::recording::RECORDER);
    for (p, b) in order {
        if !is_executable(b) {
            return Err(LaunchError::MissingBinary {
                process: p.name.clone(),
                path: b.clone(),
            });
        }
    }
    Ok(bins)
}

/// The command line of process `spec` in `domain`: the common arguments (when it takes
/// them), its own with the placeholders replaced, no stdin, the launcher's pid in
/// [`handarm_runtime::LAUNCHER_PID_ENV`] (the domain guard lets it join the domain this
/// launcher holds), its own process group, and SIGTERM when the launcher dies.
pub fn command(
    launch: &LaunchFile,
    spec: &crate::config::ProcessSpec,
    bin: &Path,
    domain: &str,
    run_dir: &Path,
) -> Command {
    let mut cmd = Command::new(bin);
    if spec.common_args {
        cmd.args(["--domain", domain])
            .args(["--clock", launch.run.clock.as_arg()])
            .args(["--rate", &spec.rate_hz.to_string()]);
    }
    let launcher = std::process::id();
    cmd.args(launch.expand_args(spec, domain, run_dir))
        .env(handarm_runtime::LAUNCHER_PID_ENV, launcher.to_string())
        .stdin(Stdio::null());
    // SAFETY: setpgid, prctl and getppid are async-signal-safe and touch only the child.
    unsafe {
        cmd.pre_exec(move || {
            libc::setpgid(0, 0);
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            // the launcher died between the fork and the prctl: nobody would signal us
            if libc::getppid() as u32 != launcher {
                return Err(std::io::Error::other("the launcher is gone"));
            }
            Ok(())
        });
    }
    cmd
}

/// The last non-empty line of a child's log file (at most its last 300 characters).
fn last_log_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().rev().map(str::trim).find(|l| !l.is_empty())?;
    let skip = line.chars().count().saturating_sub(300);
    Some(line.chars().skip(skip).collect())
}

/// A duration of a launch file (checked finite and bounded at load) as a [`Duration`].
fn secs(s: f64) -> Duration {
    Duration::try_from_secs_f64(s).unwrap_or(Duration::MAX)
}

impl Supervisor {
    /// Checks every executable, then starts the children in launch-file order. If any
    /// child fails to start, the ones already started are stopped again.
    pub fn start(launch: &LaunchFile, opts: &RunOptions) -> Result<Supervisor, LaunchError> {
        let bins = binaries(launch, &opts.bin_dir)?;
        std::fs::create_dir_all(&opts.run_dir).map_err(|source| LaunchError::Io {
            what: format!("creating the run folder {}", opts.run_dir.display()),
            source,
        })?;
        let mut sup = Supervisor {
            children: Vec::new(),
            log_dir: opts.run_dir.clone(),
            outlived_by: opts.outlived_by.clone(),
            grace: secs(launch.run.stop_grace_s),
            timeout: secs(launch.run.timeout_s),
        };
        for (spec, bin) in launch.processes.iter().zip(bins) {
            let mut cmd = command(launch, spec, &bin, &opts.domain, &opts.run_dir);
            cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
            let ready = spec
                .ready_file
                .as_ref()
                .map(|f| PathBuf::from(launch.expand(f, &opts.domain, &opts.run_dir)));
            if let Some(r) = &ready {
                // a file left by an earlier run in the same folder must not count
                let _ = std::fs::remove_file(r);
            }
            let log_path = opts.run_dir.join(format!("{}.log", spec.name));
            let log = match File::create(&log_path) {
                Ok(f) => Arc::new(Mutex::new(f)),
                Err(source) => {
                    sup.stop_all();
                    return Err(LaunchError::Io {
                        what: format!("creating {}", log_path.display()),
                        source,
                    });
                }
            };
            let mut child = match cmd.spawn() {
                Ok(c) => c,
                Err(source) => {
                    sup.stop_all();
                    return Err(LaunchError::Spawn {
                        process: spec.name.clone(),
                        path: bin,
                        source,
                    });
                }
            };
            let mut pumps = Vec::new();
            if let Some(out) = child.stdout.take() {
                pumps.push(pump(spec.name.clone(), out, log.clone(), opts.echo));
            }
            if let Some(err) = child.stderr.take() {
                pumps.push(pump(spec.name.clone(), err, log, opts.echo));
            }
            sup.children.push(Running {
                name: spec.name.clone(),
                child,
                ends_run: spec.ends_run,
                status: None,
                pumps,
            });
            if let Some(r) = ready
                && let Err(e) = sup.wait_ready(&r)
            {
                sup.stop_all();
                return Err(e);
            }
        }
        Ok(sup)
    }

    /// Waits until the last started child has created `file`; fails naming the child if it
    /// exits first or takes longer than [`READY_TIMEOUT`].
    fn wait_ready(&mut self, file: &Path) -> Result<(), LaunchError> {
        let started = Instant::now();
        let Some(c) = self.children.last_mut() else {
            return Ok(());
        };
        loop {
            if file.exists() {
                return Ok(());
            }
            if let Ok(Some(st)) = c.child.try_wait() {
                c.status = Some(st);
                return Err(LaunchError::ChildDied {
                    process: c.name.clone(),
                    status: format!("{} before it was ready", describe_status(st)),
                });
            }
            if started.elapsed() > READY_TIMEOUT {
                return Err(LaunchError::ChildDied {
                    process: c.name.clone(),
                    status: format!(
                        "not ready after {} s (no {})",
                        READY_TIMEOUT.as_secs(),
                        file.display()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Names and pids of the running children, in start order.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.children
            .iter()
            .map(|c| (c.name.clone(), c.child.id()))
            .collect()
    }

    /// Supervises until the run ends: the `ends_run` child exits 0 (success), any child
    /// dies otherwise (estop, stop the rest, error naming it), `stop` is set (Ctrl-C), or
    /// the launch file's timeout passes.
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        hooks: &mut dyn RunHooks,
    ) -> Result<RunOutcome, LaunchError> {
        let started = Instant::now();
        loop {
            if stop.load(Ordering::Relaxed) {
                self.stop_all();
                return Ok(RunOutcome::Interrupted);
            }
            for i in 0..self.children.len() {
                let c = &mut self.children[i];
                if c.status.is_some() {
                    continue;
                }
                let st = match c.child.try_wait() {
                    Ok(Some(st)) => st,
                    Ok(None) => continue,
                    Err(source) => {
                        let what = format!("waiting for {}", c.name);
                        self.stop_all();
                        return Err(LaunchError::Io { what, source });
                    }
                };
                c.status = Some(st);
                if c.ends_run && st.success() {
                    self.stop_completed();
                    return Ok(RunOutcome::Completed);
                }
                let (name, ends_run) = (c.name.clone(), c.ends_run);
                let mut status = describe_status(st);
                hooks.raise_estop(&format!("{name} exited ({status})"));
                self.stop_all();
                // its own last words say why (a bridge names its lost peer, a node its error)
                if let Some(line) = last_log_line(&self.log_dir.join(format!("{name}.log"))) {
                    status = format!("{status}; its last log line: {line}");
                }
                return Err(if ends_run {
                    LaunchError::EndedWithFailure {
                        process: name,
                        status,
                    }
                } else {
                    LaunchError::ChildDied {
                        process: name,
                        status,
                    }
                });
            }
            if started.elapsed() > self.timeout {
                self.stop_all();
                return Err(LaunchError::Timeout {
                    seconds: self.timeout.as_secs_f64(),
                });
            }
            hooks.poll();
            if let Some(why) = hooks.run_ended() {
                crate::say!("the run ended: {why}");
                self.stop_all();
                return Ok(RunOutcome::Completed);
            }
            std::thread::sleep(POLL);
        }
    }

    /// Stops a completed run: as [`Self::stop_all`], with [`RunOptions::outlived_by`].
    fn stop_completed(&mut self) {
        if let Some(o) = self.outlived_by.clone() {
            for i in (0..self.children.len()).rev() {
                if self.children[i].name == o.before {
                    self.wait_for_exit(&o.child);
                }
                let c = &mut self.children[i];
                if c.status.is_none() {
                    c.status = Some(terminate(&mut c.child, self.grace));
                }
            }
        }
        self.stop_all();
    }

    /// Waits up to the stop grace for child `name` to exit by itself.
    fn wait_for_exit(&mut self, name: &str) {
        let deadline = Instant::now() + self.grace;
        while Instant::now() < deadline {
            let Some(c) = self.children.iter_mut().find(|c| c.name == name) else {
                return;
            };
            if c.status.is_some() {
                return;
            }
            if let Ok(Some(st)) = c.child.try_wait() {
                c.status = Some(st);
                return;
            }
            std::thread::sleep(POLL);
        }
        crate::say!(
            "{name} did not end within {:?}; stopping the rest",
            self.grace
        );
    }

    /// Stops every child still running, in reverse start order: SIGTERM, then SIGKILL
    /// after the grace period. Waits for the log pumps so no line is lost.
    pub fn stop_all(&mut self) {
        for c in self.children.iter_mut().rev() {
            if c.status.is_none() {
                c.status = Some(terminate(&mut c.child, self.grace));
            }
        }
        for c in &mut self.children {
            for p in c.pumps.drain(..) {
                let _ = p.join();
            }
        }
    }

    /// The exit status of every child that has exited, in start order.
    pub fn statuses(&self) -> Vec<(String, Option<ExitStatus>)> {
        self.children
            .iter()
            .map(|c| (c.name.clone(), c.status))
            .collect()
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop_all();
    }
}

/// Signals the child's whole process group (it is its leader, see `pre_exec`), so that
/// anything it started goes too and no grandchild keeps its log pipe open.
pub(crate) fn signal_group(child: &Child, sig: libc::c_int) {
    // SAFETY: plain kill(2) on the process group of our own child.
    unsafe {
        libc::kill(-(child.id() as libc::pid_t), sig);
    }
}

/// SIGTERM, wait up to `grace`, then SIGKILL; returns the exit status.
fn terminate(child: &mut Child, grace: Duration) -> ExitStatus {
    if let Ok(Some(st)) = child.try_wait() {
        signal_group(child, libc::SIGKILL);
        return st;
    }
    signal_group(child, libc::SIGTERM);
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline {
        if let Ok(Some(st)) = child.try_wait() {
            return st;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    signal_group(child, libc::SIGKILL);
    child
        .wait()
        .unwrap_or_else(|_| ExitStatus::from_raw(libc::SIGKILL))
}
