//! Running the launchers: up to `jobs` at once, each a child process in its own process
//! group with its output in `<run dir>/launch.log`.
//!
//! A stop request (the sweep's Ctrl-C or SIGTERM) starts no further run and sends SIGINT to
//! every running launcher, which stops its processes in order; a launcher still running
//! [`STOP_GRACE`] later, or at a second request, gets SIGKILL (its children follow by their
//! parent-death signal). The children are also told SIGTERM by the kernel if the sweep
//! itself dies.

use std::os::unix::process::{CommandExt as _, ExitStatusExt as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long a launcher may take to stop after SIGINT before it is killed.
pub const STOP_GRACE: Duration = Duration::from_secs(60);
/// How often the running children are looked at (and the progress redrawn).
const POLL: Duration = Duration::from_millis(50);

/// One launcher to run.
#[derive(Debug, Clone)]
pub struct Job {
    /// the run's 1-based index
    pub index: usize,
    /// the run folder (`--run-dir`)
    pub dir: PathBuf,
    /// the run's launch file
    pub launch_file: PathBuf,
    /// the run's iceoryx2 domain (`--domain`)
    pub domain: String,
}

/// A launcher that ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Done {
    /// the run's 1-based index
    pub index: usize,
    /// its exit code (`None`: a signal ended it, or it never started)
    pub exit_code: Option<i32>,
    /// the signal that ended it
    pub signal: Option<i32>,
    /// why it could not be started
    pub spawn_error: Option<String>,
    /// wall time from start to exit, s
    pub wall_s: f64,
    /// a stop request came while it ran: it did not finish
    pub interrupted: bool,
}

/// The launcher command line of a job.
pub fn command(launcher: &Path, bin_dir: &Path, job: &Job) -> Command {
    let mut cmd = Command::new(launcher);
    cmd.arg(&job.launch_file)
        .args(["--no-record", "--quiet", "--run-dir"])
        .arg(&job.dir)
        .args(["--domain", &job.domain, "--bin-dir"])
        .arg(bin_dir)
        .stdin(Stdio::null())
        .process_group(0);
    let sweep = std::process::id();
    // SAFETY: prctl and getppid are async-signal-safe and touch only the child.
    unsafe {
        cmd.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            // the sweep died between the fork and the prctl: nobody would stop us
            if libc::getppid() as u32 != sweep {
                return Err(std::io::Error::other("the sweep is gone"));
            }
            Ok(())
        });
    }
    cmd
}

fn signal_group(child: &Child, sig: libc::c_int) {
    // SAFETY: plain kill(2) on the process group of our own child (its leader).
    unsafe {
        libc::kill(-(child.id() as libc::pid_t), sig);
    }
}

fn spawn(launcher: &Path, bin_dir: &Path, job: &Job) -> Result<Child, String> {
    let log_path = job.dir.join("launch.log");
    let log = std::fs::File::create(&log_path)
        .map_err(|e| format!("creating {}: {e}", log_path.display()))?;
    let err = log
        .try_clone()
        .map_err(|e| format!("{}: {e}", log_path.display()))?;
    // a previous sweep's summary in a reused folder must not pass for this run's
    let _ = std::fs::remove_file(job.dir.join("summary.json"));
    command(launcher, bin_dir, job)
        .stdout(log)
        .stderr(err)
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", launcher.display()))
}

/// What the caller is told while the jobs run.
pub trait Watch {
    /// a job is starting
    fn started(&mut self, job: &Job);
    /// a job ended
    fn done(&mut self, job: &Job, done: Done);
    /// every poll, with the number of jobs running
    fn tick(&mut self, running: usize);
}

/// Runs every job, at most `parallel` at once, in order, telling `watch`. Returns whether
/// a stop request ended the sweep early.
pub fn run_all(
    jobs: &[Job],
    launcher: &Path,
    bin_dir: &Path,
    parallel: usize,
    stop: &AtomicBool,
    watch: &mut dyn Watch,
) -> bool {
    let parallel = parallel.max(1);
    let mut queue = jobs.iter();
    let mut running: Vec<(&Job, Child, Instant)> = Vec::new();
    let mut stopping: Option<Instant> = None;
    loop {
        if stop.swap(false, Ordering::SeqCst) {
            match stopping {
                None => {
                    for (_, c, _) in &running {
                        signal_group(c, libc::SIGINT);
                    }
                    stopping = Some(Instant::now() + STOP_GRACE);
                }
                Some(_) => stopping = Some(Instant::now()),
            }
        }
        if stopping.is_some_and(|kill_at| Instant::now() >= kill_at) {
            for (_, c, _) in &running {
                signal_group(c, libc::SIGKILL);
            }
        }
        let mut k = 0;
        while k < running.len() {
            match running[k].1.try_wait() {
                Ok(None) => k += 1,
                other => {
                    let (job, _, t0) = running.remove(k);
                    let (exit_code, signal) = match other {
                        Ok(Some(st)) => (st.code(), st.signal()),
                        _ => (None, None),
                    };
                    watch.done(
                        job,
                        Done {
                            index: job.index,
                            exit_code,
                            signal,
                            spawn_error: None,
                            wall_s: t0.elapsed().as_secs_f64(),
                            interrupted: stopping.is_some(),
                        },
                    );
                }
            }
        }
        while stopping.is_none() && running.len() < parallel {
            let Some(job) = queue.next() else { break };
            watch.started(job);
            match spawn(launcher, bin_dir, job) {
                Ok(child) => running.push((job, child, Instant::now())),
                Err(e) => watch.done(
                    job,
                    Done {
                        index: job.index,
                        exit_code: None,
                        signal: None,
                        spawn_error: Some(e),
                        wall_s: 0.0,
                        interrupted: false,
                    },
                ),
            }
        }
        if running.is_empty() && (stopping.is_some() || queue.as_slice().is_empty()) {
            return stopping.is_some();
        }
        watch.tick(running.len());
        std::thread::sleep(POLL);
    }
}
