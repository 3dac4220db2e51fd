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
//! - [`summary`]: merges the processes' end-of-run files into `summary.json`, prints it.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Parser;

pub mod config;
pub mod monitor;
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
}

/// Runs the launcher with its command line; the binary's `main` only maps the result to
/// an exit code.
pub fn lib_main(cli: Cli) -> Result<RunOutcome, LaunchError> {
    let mut launch = LaunchFile::load(&cli.launch_file)?;
    let recorded = match recording::why_not(&launch, cli.no_record) {
        None => {
            recording::add_recorder(&mut launch, &cli.launch_file);
            true
        }
        Some(why) => {
            eprintln!("handarm-launch: not recording: {why}");
            false
        }
    };
    for extra in &cli.extra_args {
        let bad = |what: String| LaunchError::Invalid {
            path: cli.launch_file.clone(),
            what,
        };
        let (name, arg) = extra
            .split_once('=')
            .ok_or_else(|| bad(format!("--arg {extra:?} is not PROCESS=ARG")))?;
        let p = launch
            .processes
            .iter_mut()
            .find(|p| p.name == name)
            .ok_or_else(|| bad(format!("--arg {extra:?}: no process named {name:?}")))?;
        p.args.push(arg.to_owned());
    }
    let domain = cli.domain.unwrap_or_else(|| launch.run.domain.clone());
    if domain.is_empty() || !domain.chars().all(config::valid_domain_char) {
        return Err(LaunchError::Invalid {
            path: cli.launch_file.clone(),
            what: format!("--domain {domain:?} must be ASCII letters, digits, '-' or '_'"),
        });
    }
    let bin_dir = match cli.bin_dir {
        Some(d) => d,
        None => std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(|d| d.to_owned()))
            .unwrap_or_else(|| PathBuf::from(".")),
    };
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
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).map_err(|source| LaunchError::Io {
            what: "installing the SIGINT/SIGTERM handler".into(),
            source,
        })?;
    }
    let opts = RunOptions {
        domain,
        bin_dir,
        run_dir: run_dir.clone(),
        echo: !cli.quiet,
    };
    let names: Vec<String> = launch.processes.iter().map(|p| p.name.clone()).collect();
    let mut monitor = Monitor::new(&opts.domain, &names, opts.echo)?;
    let mut sup = Supervisor::start(&launch, &opts)?;
    eprintln!(
        "handarm-launch: started {} processes ({} clock, domain {}), logs in {}",
        sup.pids().len(),
        launch.run.clock.as_arg(),
        opts.domain,
        run_dir.display()
    );
    let pids: String = sup
        .pids()
        .iter()
        .map(|(n, p)| format!("{n} {p}\n"))
        .collect();
    std::fs::write(run_dir.join("pids"), pids).map_err(|source| LaunchError::Io {
        what: "writing the pid list".into(),
        source,
    })?;
    let result = sup.run(&stop, &mut monitor);
    drop(sup);
    monitor.update();
    let outcome = match &result {
        Ok(RunOutcome::Completed) => "completed".to_owned(),
        Ok(RunOutcome::Interrupted) => "interrupted".to_owned(),
        Err(e) => format!("failed: {e}"),
    };
    let doc = summary::collect(&run_dir, launch.run.clock.as_arg(), &outcome)?;
    let loops = monitor.loop_stats();
    summary::write(&run_dir, &doc, &loops)?;
    print!("{}", summary::render(&doc, &loops, monitor.wall_s()));
    for (name, reason) in monitor.safe_processes() {
        eprintln!("handarm-launch: {name} ended in SAFE ({reason})");
    }
    eprintln!(
        "handarm-launch: summary in {}",
        run_dir.join("summary.json").display()
    );
    if recorded {
        for line in recording::after_run(&run_dir, &opts.bin_dir) {
            eprintln!("handarm-launch: {line}");
        }
    }
    result
}
