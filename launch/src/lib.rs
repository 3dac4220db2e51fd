//! The handarm launcher: one launch file starts the whole process set of docs/DESIGN.md.
//!
//! - [`config`]: launch files (processes, rates, clock mode, named files), validated before
//!   anything starts.
//! - [`supervisor`]: starts the children, prefixes their log lines with their names and
//!   keeps a log file per child, stops everything in order on Ctrl-C, and on a child's
//!   death raises estop, stops the rest and names the child and its exit status.
//! - [`monitor`]: the launcher on the bus: estop, progress from `task/state`, loop
//!   statistics from `status/<name>`.
//! - [`recording`]: every run is recorded into `<run_dir>/run.mcap` by a `recorder` process
//!   the launcher adds (off with `--no-record` or `[run] record = false`), then
//!   `handarm-report` makes the plots when it is installed.
//! - [`live`]: `--live HOST:PORT` (or `[run] live`) adds a `live` process that serves the
//!   run over Foxglove's WebSocket protocol while it goes on.
//! - [`summary`]: merges the processes' end-of-run files into `summary.json` with how the
//!   run ended and the verdict (task and truth), prints it.
//! - [`preflight`]: every child's command line with `--check`, before anything starts.
//! - [`hosts`]: a run split across two machines (`[[host]]` sections, `--host NAME`): this
//!   host's processes behind a bridge that carries the topics crossing to the other host.
//! - [`fused`]: the one-process mode (`[run] clock = "fused"`): the nodes of the launch file
//!   run in one `sim-fused` child.
//!
//! Exit codes ([`exit`]): 0 ok; 1 the task or the truth verdict failed; 2 bad input (launch
//! file, command line, preflight, a domain already run by another launcher); 3 a process
//! died or the run timed out; 130 stopped by a signal.
//!
//! The launcher never panics on a closed stdout or stderr (`handarm-launch ... | head`):
//! every line it prints is written with the error ignored, and the run and its report step
//! go on.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Parser;

/// Prints a line `handarm-launch: ...` on stderr, ignoring a closed stderr.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => {
        $crate::__say(format_args!($($t)*))
    };
}

#[doc(hidden)]
pub fn __say(args: std::fmt::Arguments<'_>) {
    handarm_runtime::eprint_quiet(format_args!("handarm-launch: {args}\n"));
}

pub mod config;
pub mod fused;
pub mod hosts;
pub mod live;
pub mod monitor;
pub mod preflight;
pub mod recording;
pub mod summary;
pub mod supervisor;

pub use config::{ClockMode, LaunchFile, ProcessSpec};
pub use monitor::Monitor;
pub use supervisor::{NoHooks, RunHooks, RunOptions, RunOutcome, Supervisor};

/// Everything that can go wrong in a launch.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The launch file could not be read.
    #[error("cannot read launch file {}", path.display())]
    Read {
        /// the file
        path: PathBuf,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
    /// The launch file is not valid TOML of the expected shape.
    #[error("launch file {}: {message}", path.display())]
    Parse {
        /// the file
        path: PathBuf,
        /// what the parser said, with line and column
        message: String,
    },
    /// The launch file parses but says something impossible.
    #[error("launch file {}: {what}", path.display())]
    Invalid {
        /// the file
        path: PathBuf,
        /// what is wrong, naming the entry
        what: String,
    },
    /// A process's executable does not exist or is not executable.
    #[error("process {process:?}: binary {} not found or not executable (build it with `cargo build --release --workspace`, or pass --bin-dir)", path.display())]
    MissingBinary {
        /// the process entry
        process: String,
        /// the path looked at
        path: PathBuf,
    },
    /// A process could not be started.
    #[error("process {process:?}: cannot start {}", path.display())]
    Spawn {
        /// the process entry
        process: String,
        /// the executable
        path: PathBuf,
        /// the OS error
        #[source]
        source: std::io::Error,
    },
    /// A child exited while the run was going on.
    #[error("process {process:?} died: {status}")]
    ChildDied {
        /// the child
        process: String,
        /// its exit status in words
        status: String,
    },
    /// The process whose exit ends the run exited with a failure (e.g. a task phase timed
    /// out: its own log and summary say which numbers missed).
    #[error("process {process:?} failed: {status}")]
    EndedWithFailure {
        /// the child
        process: String,
        /// its exit status in words
        status: String,
    },
    /// Joining the run's domain or opening a port failed.
    #[error("bus: {what}")]
    Bus {
        /// the runtime's error, in words
        what: String,
    },
    /// A process's summary file is unreadable.
    #[error("summary file {}: {what}", path.display())]
    Summary {
        /// the file
        path: PathBuf,
        /// what is wrong
        what: String,
    },
    /// The domain is run by another launcher (or the launcher lock cannot be taken).
    #[error("{what}")]
    DomainInUse {
        /// the runtime's error, in words (naming the running launcher's pid)
        what: String,
    },
    /// Children rejected their inputs under `--check`, or do not support it.
    #[error("preflight (every process with --check) failed:{}", failures.iter().map(|f| format!("\n- process {:?}: {}", f.process, f.what)).collect::<String>())]
    Preflight {
        /// each failed check
        failures: Vec<preflight::Failure>,
    },
    /// The run did not end within the launch file's timeout.
    #[error("run timed out after {seconds} s")]
    Timeout {
        /// the limit
        seconds: f64,
    },
    /// Any other I/O failure, with what was being done.
    #[error("{what}")]
    Io {
        /// what the launcher was doing
        what: String,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
}

/// Command line of `handarm-launch`.
#[derive(Debug, Parser)]
#[command(
    name = "handarm-launch",
    about = "Start a handarm process set from a launch file"
)]
pub struct Cli {
    /// the launch file (TOML)
    pub launch_file: PathBuf,
    /// iceoryx2 domain for this run (default: the launch file's)
    #[arg(long)]
    pub domain: Option<String>,
    /// folder of the process binaries (default: the launcher's own folder)
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// folder for this run's logs and summary (default: runs/<launch name>-<unix time>)
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// do not echo the children's log lines
    #[arg(long)]
    pub quiet: bool,
    /// append an argument to one process's command line, e.g.
    /// `--arg mlc-master=--feed-forward=off` (repeatable)
    #[arg(long = "arg", value_name = "PROCESS=ARG")]
    pub extra_args: Vec<String>,
    /// do not record the run (default: `<run_dir>/run.mcap` and, when `handarm-report` is
    /// installed, `<run_dir>/report/`)
    #[arg(long)]
    pub no_record: bool,
    /// serve the run live over Foxglove's WebSocket protocol at HOST:PORT (Foxglove: open
    /// connection, `ws://HOST:PORT`; default: the launch file's `[run] live`, else none)
    #[arg(long, value_name = "HOST:PORT")]
    pub live: Option<String>,
    /// the live view's send rate, Hz (default: `[run] live_rate_hz`, else 30)
    #[arg(long, value_name = "HZ")]
    pub live_rate: Option<f64>,
    /// run this host's part of a launch file with `[[host]]` sections (required for such a
    /// file, refused for others)
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
}

/// The launcher's exit codes.
pub mod exit {
    /// the run completed and the task and truth verdicts are ok
    pub const OK: u8 = 0;
    /// the task or the truth verdict says failed
    pub const TASK_FAILED: u8 = 1;
    /// bad input: launch file, command line, preflight, a domain in use
    pub const BAD_INPUT: u8 = 2;
    /// a process died or the run timed out
    pub const PROCESS_DIED: u8 = 3;
    /// stopped by SIGINT/SIGTERM
    pub const SIGNAL: u8 = 130;
}

impl LaunchError {
    /// The exit code of a launch that ended with this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            LaunchError::Read { .. }
            | LaunchError::Parse { .. }
            | LaunchError::Invalid { .. }
            | LaunchError::MissingBinary { .. }
            | LaunchError::DomainInUse { .. }
            | LaunchError::Preflight { .. } => exit::BAD_INPUT,
            // without a summary to say otherwise, the ending process's failure is the task's
            LaunchError::EndedWithFailure { .. } => exit::TASK_FAILED,
            LaunchError::Spawn { .. }
            | LaunchError::ChildDied { .. }
            | LaunchError::Bus { .. }
            | LaunchError::Summary { .. }
            | LaunchError::Timeout { .. }
            | LaunchError::Io { .. } => exit::PROCESS_DIED,
        }
    }
}

/// How a run ended: `summary.json`'s `ended`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// the ending process exited 0
    Completed,
    /// the ending process failed and its summary says the task failed
    TaskFailed,
    /// a process died (or the ending one failed without a task verdict)
    ProcessDied,
    /// the launch file's timeout passed
    TimedOut,
    /// SIGINT/SIGTERM
    StoppedBySignal,
}

impl Ended {
    /// The word in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Ended::Completed => "completed",
            Ended::TaskFailed => "task_failed",
            Ended::ProcessDied => "process_died",
            Ended::TimedOut => "timed_out",
            Ended::StoppedBySignal => "stopped_by_signal",
        }
    }
}

/// What a launch that got as far as starting processes (or its preflight) came to.
#[derive(Debug)]
pub struct Report {
    /// how the run ended
    pub ended: Ended,
    /// the verdict: task result ok and truth result ok
    pub ok: bool,
    /// the supervisor's error, if the run ended with one
    pub error: Option<LaunchError>,
}

impl Report {
    /// The exit code ([`exit`]).
    pub fn exit_code(&self) -> u8 {
        match self.ended {
            Ended::Completed if self.ok => exit::OK,
            Ended::Completed | Ended::TaskFailed => exit::TASK_FAILED,
            Ended::ProcessDied | Ended::TimedOut => exit::PROCESS_DIED,
            Ended::StoppedBySignal => exit::SIGNAL,
        }
    }
}

/// The files a run leaves in its folder, removed before a reused folder's first child
/// starts: a process that dies early must not leave the previous run's results looking
/// like this run's (the logs are rewritten by each child anyway).
pub const RESULT_FILES: [&str; 8] = [
    "mlc-master.json",
    "plant-sim.json",
    fused::REPORT_FILE,
    "summary.json",
    "loops.json",
    "pids",
    recording::RECORDING_FILE,
    "report",
];

fn clear_results(run_dir: &std::path::Path) -> Result<(), LaunchError> {
    for name in RESULT_FILES {
        let p = run_dir.join(name);
        let r = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        match r {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(LaunchError::Io {
                    what: format!("removing the previous run's {}", p.display()),
                    source: e,
                });
            }
            _ => {}
        }
    }
    Ok(())
}

/// Runs the launcher with its command line; the binary's `main` only maps the result to
/// an exit code. `Err`: nothing ran (bad input before any process started, a domain in use).
pub fn lib_main(cli: Cli) -> Result<Report, LaunchError> {
    // First of all: a Ctrl-C from now on is a flag the launcher acts on in order (the
    // preflight and the supervisor look at it), never an exit that leaves its lock behind.
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).map_err(|source| LaunchError::Io {
            what: "installing the SIGINT/SIGTERM handler".into(),
            source,
        })?;
    }
    let mut launch = LaunchFile::load(&cli.launch_file)?;
    let bad = |what: String| LaunchError::Invalid {
        path: cli.launch_file.clone(),
        what,
    };
    // a split run: from here on, the launch file is this host's part
    let part = match (&cli.host, launch.hosts.is_empty()) {
        (None, true) => None,
        (None, false) => {
            return Err(bad(format!(
                "the file has [[host]] sections: give --host NAME (one of {})",
                launch
                    .hosts
                    .iter()
                    .map(|h| format!("{:?}", h.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        (Some(h), _) => {
            let part = hosts::split(&launch, h).map_err(bad)?;
            launch = part.launch.clone();
            say!(
                "host {:?}: {} processes here, {} on host {:?}; the bridge exports {} topics \
                 and imports {}",
                part.host,
                part.launch.processes.len() - 1,
                part.remote.len(),
                part.peer,
                part.exports.len(),
                part.imports.len()
            );
            Some(part)
        }
    };
    let live = live::request(&launch, cli.live.as_deref(), cli.live_rate).map_err(bad)?;
    let why_not_recorded = recording::why_not(&launch, cli.no_record);
    if let Some(req) = &live {
        live::add_live(&mut launch, req, why_not_recorded.is_none());
        say!(
            "live view on ws://{} (Foxglove: open connection)",
            req.listen
        );
    }
    let recorded = match why_not_recorded {
        None => {
            recording::add_recorder(&mut launch, &cli.launch_file);
            true
        }
        Some(why) => {
            say!("not recording: {why}");
            false
        }
    };
    for extra in &cli.extra_args {
        let (name, arg) = extra
            .split_once('=')
            .ok_or_else(|| bad(format!("--arg {extra:?} is not PROCESS=ARG")))?;
        let elsewhere = part
            .as_ref()
            .filter(|p| p.remote.iter().any(|r| r == name))
            .map(|p| format!(" on this host ({name:?} runs on host {:?})", p.peer))
            .unwrap_or_default();
        let p = launch
            .processes
            .iter_mut()
            .find(|p| p.name == name)
            .ok_or_else(|| {
                bad(format!(
                    "--arg {extra:?}: no process named {name:?}{elsewhere}"
                ))
            })?;
        p.args.push(arg.to_owned());
    }
    // the edited process set obeys the launch file's rules too
    launch.check_rates(&cli.launch_file)?;
    let domain = cli.domain.unwrap_or_else(|| launch.run.domain.clone());
    config::check_domain(&domain).map_err(|e| bad(format!("--domain: {e}")))?;
    let bin_dir = match cli.bin_dir {
        Some(d) => d,
        None => std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(|d| d.to_owned()))
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    let bins = supervisor::binaries(&launch, &bin_dir)?;
    // what starts: the launch file's processes, or in the one-process mode their nodes in
    // one child (its binary is checked now too, before anything starts)
    let started = match launch.run.clock {
        ClockMode::Fused => {
            let f = fused::fuse(&launch);
            supervisor::binaries(&f, &bin_dir)?;
            f
        }
        ClockMode::Realtime | ClockMode::Lockstep => launch.clone(),
    };
    // The domain guard, before anything of the run exists: one launcher per domain.
    let _guard =
        handarm_runtime::LauncherLock::acquire(&domain).map_err(|e| LaunchError::DomainInUse {
            what: e.to_string(),
        })?;
    let run_dir = cli.run_dir.unwrap_or_else(|| {
        let stem = cli
            .launch_file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "run".into());
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        PathBuf::from("runs").join(format!("{stem}-{secs}"))
    });
    std::fs::create_dir_all(&run_dir).map_err(|source| LaunchError::Io {
        what: format!("creating the run folder {}", run_dir.display()),
        source,
    })?;
    // Children get an absolute run folder, whatever their working directory.
    let run_dir = run_dir.canonicalize().map_err(|source| LaunchError::Io {
        what: format!("resolving the run folder {}", run_dir.display()),
        source,
    })?;
    clear_results(&run_dir)?;
    if !preflight::run(&launch, &bins, &run_dir, &stop)? {
        say!("interrupted during the preflight; no process was started");
        return Ok(Report {
            ended: Ended::StoppedBySignal,
            ok: false,
            error: None,
        });
    }
    // a check that ignored --check may have written into the run folder before it was killed
    clear_results(&run_dir)?;
    // whatever a crashed earlier run left in the domain (this launcher holds it now)
    if let Err(e) = handarm_runtime::clean_domain(&domain) {
        say!("cleaning domain {domain}: {e}");
    }
    let opts = RunOptions {
        domain,
        bin_dir,
        run_dir: run_dir.clone(),
        echo: !cli.quiet,
        // in real time, the host that ends the run keeps its world (plant-sim) until the
        // other host has stopped its controllers, so that their sensors stay fresh to the
        // end; in lockstep time stands still between ticks, so nothing goes stale
        outlived_by: part
            .as_ref()
            .filter(|p| p.ends_here && launch.run.clock == ClockMode::Realtime)
            .and_then(|p| {
                let world = launch.processes.iter().find(|s| config::is_master(s))?;
                Some(supervisor::Outliver {
                    child: hosts::bridge_name(&p.host),
                    before: world.name.clone(),
                })
            }),
    };
    // a split run's launcher watches the other host's processes too (their status crosses)
    let names: Vec<String> = launch
        .processes
        .iter()
        .map(|p| p.name.clone())
        .chain(part.iter().flat_map(|p| p.remote.iter().cloned()))
        .collect();
    let mut monitor = Monitor::new(&opts.domain, &names, opts.echo)?;
    if part.as_ref().is_some_and(|p| !p.ends_here) {
        monitor.end_with_the_task();
    }
    let result = match Supervisor::start(&started, &opts) {
        Ok(mut sup) => {
            say!(
                "started {} processes ({} clock, domain {}), logs in {}",
                sup.pids().len(),
                launch.run.clock.name(),
                opts.domain,
                run_dir.display()
            );
            let pids: String = sup
                .pids()
                .iter()
                .map(|(n, p)| format!("{n} {p}\n"))
                .collect();
            match std::fs::write(run_dir.join("pids"), pids) {
                Ok(()) => sup.run(&stop, &mut monitor),
                Err(source) => Err(LaunchError::Io {
                    what: "writing the pid list".into(),
                    source,
                }),
            }
        }
        Err(e) => Err(e),
    };
    monitor.update();
    let wall_s = monitor.wall_s();
    let loops = monitor.loop_stats();
    let safe = monitor.safe_processes();
    let last_phase = monitor.progress().phase.as_ref().map(|(_, n)| n.clone());
    // the launcher leaves the domain before its clean-up and report
    drop(monitor);
    if let Err(e) = handarm_runtime::clean_domain(&opts.domain) {
        say!("cleaning domain {}: {e}", opts.domain);
    }
    // a node that failed inside sim-fused is named as a process that died
    let result = match result {
        Err(LaunchError::EndedWithFailure { process, status })
            if launch.run.clock == ClockMode::Fused && process == fused::SIM_FUSED =>
        {
            Err(match fused::node_failure(&run_dir) {
                Some((process, status)) => LaunchError::ChildDied { process, status },
                None => LaunchError::EndedWithFailure { process, status },
            })
        }
        // a bridge that lost its peer is a process that died, not a failed task
        Err(LaunchError::EndedWithFailure { process, status })
            if part
                .as_ref()
                .is_some_and(|p| process == hosts::bridge_name(&p.host)) =>
        {
            Err(LaunchError::ChildDied { process, status })
        }
        other => other,
    };
    let (ended, outcome, error) = match result {
        Ok(RunOutcome::Completed) => (Ended::Completed, "completed".to_owned(), None),
        Ok(RunOutcome::Interrupted) => (Ended::StoppedBySignal, "interrupted".to_owned(), None),
        Err(e) => {
            let ended = match &e {
                LaunchError::Timeout { .. } => Ended::TimedOut,
                LaunchError::EndedWithFailure { .. } if summary::task_says_failed(&run_dir) => {
                    Ended::TaskFailed
                }
                _ => Ended::ProcessDied,
            };
            (ended, format!("failed: {e}"), Some(e))
        }
    };
    let mut doc = summary::collect(&run_dir, launch.run.clock.name(), &outcome, ended.as_str());
    if let Some(p) = &part {
        let lost = hosts::peer_lost(&run_dir, p);
        if let Some(why) = &lost {
            say!(
                "host {:?} was lost: {}: {why}",
                p.peer,
                hosts::bridge_name(&p.host)
            );
        }
        summary::add_host(&mut doc, p, last_phase.as_deref(), lost.as_deref());
    }
    summary::write(&run_dir, &doc, &loops)?;
    handarm_runtime::print_quiet(format_args!("{}", summary::render(&doc, &loops, wall_s)));
    for (name, reason) in safe {
        say!("{name} ended in SAFE ({reason})");
    }
    say!("summary in {}", run_dir.join("summary.json").display());
    if recorded {
        for line in recording::after_run(&run_dir, &opts.bin_dir) {
            say!("{line}");
        }
    }
    Ok(Report {
        ended,
        ok: summary::verdict(&doc).0,
        error,
    })
}
