//! The sweep from start to end: check everything, prepare every run folder, run them, and
//! write the outputs.

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{SystemTime, UNIX_EPOCH};

use crate::classify::{Outcome, Verdict, classify};
use crate::config::{RunClock, Sweep};
use crate::expand::{RunPlan, expand};
use crate::outputs::{RunRecord, SweepInfo};
use crate::prepare::Base;
use crate::progress::{Progress, duration};
use crate::run::{Done, Job, Watch, run_all};
use crate::{Cli, SweepError, exit, map, outputs, report};

/// The name of the launcher binary looked for in the binary folder.
pub const LAUNCHER: &str = "handarm-launch";

fn say(text: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "handarm-sweep: {text}");
}

fn out(text: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stdout(), "{text}");
}

/// The folder of `handarm-launch`: `--bin-dir`, else this binary's own folder.
fn bin_dir(cli: &Cli) -> PathBuf {
    match &cli.bin_dir {
        Some(d) => std::path::absolute(d).unwrap_or_else(|_| d.clone()),
        None => std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(Path::to_owned))
            .unwrap_or_else(|| PathBuf::from(".")),
    }
}

fn executable(p: &Path) -> bool {
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// The finished runs, as they come in.
struct Collector<'a> {
    plans: &'a [RunPlan],
    sweep: &'a Sweep,
    progress: Progress,
    records: Vec<RunRecord>,
}

/// Reads what a finished run left and classifies it.
pub fn outcome_of(dir: &Path, done: &Done) -> Outcome {
    if let Some(e) = &done.spawn_error {
        return Outcome {
            verdict: Verdict::Error,
            exit_code: None,
            text: e.clone(),
            figures: Default::default(),
        };
    }
    let output = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    let summary = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let mut o = classify(done.exit_code, &output, summary.as_ref());
    if let (None, Some(sig)) = (done.exit_code, done.signal) {
        o.text = format!("killed by signal {sig}: {}", crate::classify::tail(&output));
    }
    o
}

impl Watch for Collector<'_> {
    fn started(&mut self, _job: &Job) {}

    fn done(&mut self, job: &Job, done: Done) {
        let plan = &self.plans[job.index - 1];
        if done.interrupted && !matches!(done.exit_code, Some(0..=2)) {
            self.progress
                .line(&format!("{:03} {}: interrupted", plan.index, plan.label));
            return;
        }
        let o = outcome_of(&job.dir, &done);
        let matched = plan.expect.admits(o.verdict);
        let mut line = format!(
            "{} {}: {} (expected {}), {}",
            plan.index,
            plan.label,
            o.verdict.as_str(),
            plan.expect.as_str(),
            duration(done.wall_s)
        );
        if !matched {
            line.push_str(" NOT AS EXPECTED");
        }
        if !o.text.is_empty() && o.verdict != Verdict::Ok {
            line.push_str(&format!(": {}", o.text.lines().last().unwrap_or("")));
        }
        self.progress.finished(o.verdict, matched, &line);
        self.records.push(RunRecord {
            index: plan.index,
            matrix: self.sweep.matrices[plan.matrix].name.clone(),
            label: plan.label.clone(),
            dir: job.dir.clone(),
            coords: plan.coords.clone(),
            values: plan.values.clone(),
            expected: plan.expect,
            verdict: o.verdict,
            matched,
            exit_code: o.exit_code,
            wall_s: done.wall_s,
            figures: o.figures,
            text: o.text,
        });
    }

    fn tick(&mut self, running: usize) {
        self.progress.tick(running);
    }
}

/// Runs the sweep of the command line; returns the exit code ([`exit`]). `Err`: nothing
/// ran (bad input), or the outputs could not be written.
pub fn lib_main(cli: Cli) -> Result<u8, SweepError> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())
            .map_err(SweepError::io("installing the SIGINT/SIGTERM handler"))?;
    }
    let mut sweep = Sweep::load(&cli.sweep_file)?;
    if let Some(c) = cli.clock.as_deref().and_then(RunClock::from_name) {
        sweep.clock = c;
    }
    let jobs = match cli.jobs {
        Some(0) => {
            return Err(SweepError::Cli {
                flag: "--jobs",
                value: "0".into(),
                allowed: "at least 1 run at once".into(),
            });
        }
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let plans = expand(&sweep);
    let mut base = Base::load(&sweep)?;
    let mut edits = Vec::with_capacity(plans.len());
    for p in &plans {
        edits.push(base.edit(&sweep, p)?);
    }
    let mut added: Vec<&str> = edits
        .iter()
        .flat_map(|e| e.added.iter().map(String::as_str))
        .collect();
    added.sort_unstable();
    added.dedup();
    for t in added {
        say(format_args!(
            "note: {t} is a key new to its table (the launcher's --check preflight refuses it if the file's reader does not know it)"
        ));
    }
    let bins = bin_dir(&cli);
    let launcher = bins.join(LAUNCHER);
    if !executable(&launcher) {
        return Err(SweepError::MissingLauncher { path: launcher });
    }
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let out_dir = cli
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("sweep-{}-{secs}", sweep.stem)));
    std::fs::create_dir_all(&out_dir)
        .map_err(SweepError::io(format!("creating {}", out_dir.display())))?;
    let out_dir = std::path::absolute(&out_dir).unwrap_or(out_dir);
    let pid = std::process::id();
    let mut job_list = Vec::with_capacity(plans.len());
    for (p, e) in plans.iter().zip(&edits) {
        let dir = out_dir.join("runs").join(&p.slug);
        let launch_file = base.write(e, &dir)?;
        job_list.push(Job {
            index: p.index,
            dir,
            launch_file,
            domain: format!("sw{pid}-{}", p.index),
        });
    }
    if cli.dry_run {
        for (p, j) in plans.iter().zip(&job_list) {
            out(format_args!(
                "{:>3} {:<40} expect {:<14} {}",
                p.index,
                p.label,
                p.expect.as_str(),
                j.dir.display()
            ));
        }
        out(format_args!(
            "{} runs prepared in {} (dry run: none started)",
            plans.len(),
            out_dir.display()
        ));
        return Ok(exit::OK);
    }
    let parallel = jobs.min(plans.len()).max(1);
    say(format_args!(
        "{} runs in {} matri{}, {parallel} at once, {}, into {}",
        plans.len(),
        sweep.matrices.len(),
        if sweep.matrices.len() == 1 {
            "x"
        } else {
            "ces"
        },
        match sweep.clock {
            RunClock::Fused => "each in one process (fused)",
            RunClock::Lockstep => "one process per node (lockstep)",
            RunClock::Launch => "as the launch file says",
        },
        out_dir.display()
    ));
    let mut c = Collector {
        plans: &plans,
        sweep: &sweep,
        progress: Progress::new(plans.len()),
        records: Vec::new(),
    };
    let interrupted = run_all(&job_list, &launcher, &bins, parallel, &stop, &mut c);
    c.progress.close();
    let wall_s = c.progress.elapsed_s();
    let mut records = c.records;
    records.sort_by_key(|r| r.index);
    let info = SweepInfo {
        sweep_file: std::path::absolute(&sweep.path).unwrap_or(sweep.path.clone()),
        launch: base.launch_path.clone(),
        planned: plans.len(),
        interrupted,
        wall_s,
    };
    write_outputs(&out_dir, &sweep, &info, &records)?;
    let counts: Vec<String> = Verdict::ALL
        .iter()
        .map(|v| {
            format!(
                "{} {}",
                v.as_str(),
                records.iter().filter(|r| r.verdict == *v).count()
            )
        })
        .collect();
    out(format_args!(
        "{} of {} runs finished{}: {}",
        records.len(),
        plans.len(),
        if interrupted { " (interrupted)" } else { "" },
        counts.join(", ")
    ));
    let bad: Vec<&RunRecord> = records.iter().filter(|r| !r.matched).collect();
    if bad.is_empty() {
        out(format_args!("every verdict as expected"));
    } else {
        out(format_args!("{} not as expected:", bad.len()));
        for r in &bad {
            out(format_args!(
                "  {} {}: expected {}, got {}{}",
                r.index,
                r.label,
                r.expected.as_str(),
                r.verdict.as_str(),
                if r.text.is_empty() {
                    String::new()
                } else {
                    format!(": {}", r.text.replace('\n', " | "))
                }
            ));
        }
    }
    out(format_args!(
        "report in {}",
        out_dir.join("report.md").display()
    ));
    Ok(if interrupted {
        exit::SIGNAL
    } else if bad.is_empty() {
        exit::OK
    } else {
        exit::MISMATCH
    })
}

/// Writes `sweep.csv`, `sweep.json`, the maps and `report.md` into `dir`.
pub fn write_outputs(
    dir: &Path,
    sweep: &Sweep,
    info: &SweepInfo,
    records: &[RunRecord],
) -> Result<(), SweepError> {
    outputs::write(dir, info, &sweep.doc, records)?;
    let mut drawn = Vec::new();
    for m in report::maps(sweep, records) {
        map::draw(&m, dir)?;
        drawn.push(m.stem);
    }
    let md = report::markdown(sweep, info, records, &drawn);
    let p = dir.join("report.md");
    std::fs::write(&p, md).map_err(SweepError::io(format!("writing {}", p.display())))
}
