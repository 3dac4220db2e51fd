//! Recording of a run: on by default, off with `--no-record` or `[run] record = false`
//! (layout of the recording: docs/DESIGN.md, "The run recording").
//!
//! The launcher adds the `recorder` process itself (launch files do not list it, so every
//! launch file records, whatever it was written for): it starts **first** (so it is
//! subscribed before any publisher's first sample; the launcher waits for its ready file)
//! and therefore stops **last** (reverse start order), after plant-sim and mlc-master have
//! written their summaries, which it stores in the file. In lockstep it is a participant
//! with a period of 20 ticks; the clock master (the process whose binary is `plant-sim`) is
//! told to wait for it before tick 0: `--expect recorder` is added to an `--expect` list,
//! `--participants N` becomes N + 1, and without either the master gets `--expect` with
//! every other process that takes the common arguments (every such process is a lockstep
//! participant) plus `recorder`.
//!
//! The recorder attaches the scene (`scene/<file name>`) and the URDF (`robot.urdf`) itself;
//! the launcher adds the task file and the launch file with their roles (`--attach
//! task=...`, `--attach launch=...`), so that each attachment's name says what it is and a
//! scene and a task of one file name stay apart.
//!
//! A launch file that names no `robot_urdf` and `robot_tendons` in `[run.files]` cannot be
//! recorded (no robot for the view): the launcher says so and runs without a recorder.
//!
//! After the run the launcher runs `handarm-report <run_dir>/run.mcap --out
//! <run_dir>/report` when that binary is in the binary folder, and prints where the
//! recording and the report went.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::config::{ClockMode, DEFAULT_TICK_RATE, LaunchFile, ProcessSpec, flag_value, is_master};

/// Name (and binary) of the recorder process.
pub const RECORDER: &str = "recorder";
/// Binary of the report tool.
pub const REPORT_BIN: &str = "handarm-report";
/// The recording's file name in the run folder.
pub const RECORDING_FILE: &str = "run.mcap";
/// The recorder's ready file in the run folder (see `handarm_recorder::READY_FILE`).
pub const READY_FILE: &str = "recorder.ready";
/// Role of the task file's attachment (`--attach task=PATH`, named `task/<file name>` in
/// the recording, see `handarm_recorder::Attach`).
pub const TASK_ROLE: &str = "task";
/// Role of the launch file's attachment (`--attach launch=PATH`, `launch/<file name>`).
pub const LAUNCH_ROLE: &str = "launch";
/// The recorder's drain rate in real time, Hz.
pub const REALTIME_HZ: f64 = 200.0;
/// The recorder's period in lockstep, ticks.
pub const DRAIN_TICKS: f64 = 20.0;

/// Why a run is not recorded, or None when it is.
pub fn why_not(launch: &LaunchFile, no_record: bool) -> Option<String> {
    if no_record {
        return Some("--no-record".into());
    }
    if !launch.run.record {
        return Some("[run] record = false".into());
    }
    let missing: Vec<&str> = ["robot_urdf", "robot_tendons"]
        .into_iter()
        .filter(|k| !launch.run.files.contains_key(*k))
        .collect();
    if !missing.is_empty() {
        return Some(format!(
            "[run.files] names no {} (the recording needs the robot)",
            missing.join(", ")
        ));
    }
    if launch.processes.iter().any(|p| p.name == RECORDER) {
        return Some(format!(
            "the launch file has its own process named {RECORDER:?}"
        ));
    }
    None
}

/// Adds the recorder as the first process (see the module docs); `launch_path` is the launch
/// file (attached to the recording).
pub fn add_recorder(launch: &mut LaunchFile, launch_path: &Path) {
    let names: Vec<String> = launch.processes.iter().map(|p| p.name.clone()).collect();
    let files = &launch.run.files;
    let mut args: Vec<String> = vec![
        "--run-dir".into(),
        "{run_dir}".into(),
        "--processes".into(),
        std::iter::once(RECORDER.to_owned())
            .chain(names.iter().cloned())
            .collect::<Vec<_>>()
            .join(","),
        "--robot-urdf".into(),
        "{robot_urdf}".into(),
        "--robot-tendons".into(),
        "{robot_tendons}".into(),
    ];
    if files.contains_key("scene") {
        args.extend(["--scene".into(), "{scene}".into()]);
    }
    if files.contains_key("task") {
        args.extend(["--attach".into(), format!("{TASK_ROLE}={{task}}")]);
    }
    let abs = launch_path
        .canonicalize()
        .unwrap_or_else(|_| launch_path.to_owned());
    let abs = abs.display().to_string();
    // a literal path: braces would read as placeholders
    if !abs.contains('{') {
        args.extend([
            "--attach".into(),
            format!("{LAUNCH_ROLE}={abs}"),
            "--launch".into(),
            abs,
        ]);
    }
    let rate_hz = match launch.run.clock {
        ClockMode::Realtime => REALTIME_HZ,
        ClockMode::Lockstep | ClockMode::Fused => {
            let master = launch.processes.iter().find(|p| is_master(p));
            let tick = master
                .and_then(|m| flag_value(&m.args, "--tick-rate"))
                .and_then(|(_, v)| v.parse::<f64>().ok())
                .unwrap_or(DEFAULT_TICK_RATE);
            args.extend(["--tick-rate".into(), tick.to_string()]);
            tick / DRAIN_TICKS
        }
    };
    if launch.run.clock.is_simulated() {
        let others: Vec<String> = launch
            .processes
            .iter()
            .filter(|p| !is_master(p) && p.common_args)
            .map(|p| p.name.clone())
            .collect();
        if let Some(m) = launch.processes.iter_mut().find(|p| is_master(p)) {
            expect_recorder(&mut m.args, &others);
        }
    }
    launch.processes.insert(
        0,
        ProcessSpec {
            name: RECORDER.into(),
            bin: RECORDER.into(),
            rate_hz,
            args,
            ends_run: false,
            common_args: true,
            ready_file: Some(format!("{{run_dir}}/{READY_FILE}")),
            host: None,
        },
    );
}

/// Makes the master's registration wait include the recorder.
fn expect_recorder(args: &mut Vec<String>, others: &[String]) {
    if flag_value(args, "--expect").is_some() {
        args.extend(["--expect".into(), RECORDER.into()]);
    } else if let Some((i, v)) = flag_value(args, "--participants") {
        if let Ok(n) = v.parse::<usize>() {
            let n = (n + 1).to_string();
            if args[i] == v {
                args[i] = n;
            } else {
                args[i] = format!("--participants={n}");
            }
        }
    } else {
        let mut list = others.to_vec();
        list.push(RECORDER.into());
        args.extend(["--expect".into(), list.join(",")]);
    }
}

/// After a recorded run: where the recording went and, if the report tool is there, the
/// report. Returns the lines to print.
pub fn after_run(run_dir: &Path, bin_dir: &Path) -> Vec<String> {
    let mcap = run_dir.join(RECORDING_FILE);
    let mut out = Vec::new();
    if !mcap.is_file() {
        out.push(format!(
            "recording: none ({} was not written)",
            mcap.display()
        ));
        return out;
    }
    let size = std::fs::metadata(&mcap).map(|m| m.len()).unwrap_or(0);
    out.push(format!(
        "recording in {} ({:.1} MB; open it in Foxglove)",
        mcap.display(),
        size as f64 / 1e6
    ));
    let report_bin = bin_dir.join(REPORT_BIN);
    if !report_bin.is_file() {
        out.push(format!(
            "report: {} not found, skipped (`handarm-report {}` makes it)",
            report_bin.display(),
            mcap.display()
        ));
        return out;
    }
    let dir: PathBuf = run_dir.join("report");
    match Command::new(&report_bin)
        .arg(&mcap)
        .arg("--out")
        .arg(&dir)
        .output()
    {
        Ok(o) if o.status.success() => {
            out.push(format!("report in {}", dir.join("report.md").display()));
        }
        Ok(o) => out.push(format!(
            "report: {REPORT_BIN} failed ({}): {}",
            crate::supervisor::describe_status(o.status),
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => out.push(format!(
            "report: cannot start {}: {e}",
            report_bin.display()
        )),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(name)
    }

    #[test]
    fn lockstep_master_waits_for_the_recorder() {
        let path = shipped("sim-lockstep.toml");
        let mut l = LaunchFile::load(&path).unwrap();
        let n = l.processes.len();
        assert_eq!(why_not(&l, false), None);
        assert!(why_not(&l, true).is_some());
        add_recorder(&mut l, &path);
        assert_eq!(l.processes.len(), n + 1);
        let r = &l.processes[0];
        assert_eq!(r.name, RECORDER);
        assert_eq!(r.rate_hz, 50.0); // --tick-rate 1000 / 20
        assert!(
            r.args
                .windows(2)
                .any(|w| w[0] == "--tick-rate" && w[1] == "1000")
        );
        let procs = &r.args[r.args.iter().position(|a| a == "--processes").unwrap() + 1];
        assert!(procs.starts_with("recorder,plant-sim,") && procs.ends_with("mlc-master"));
        let master = l.processes.iter().find(|p| p.name == "plant-sim").unwrap();
        let (_, expect) = flag_value(&master.args, "--expect").unwrap();
        let expect: Vec<&str> = expect.split(',').collect();
        assert_eq!(expect.len(), n); // the n - 1 controllers and the recorder
        assert!(expect.contains(&"recorder") && expect.contains(&"llc-finger-3"));
        assert!(!expect.contains(&"plant-sim"));
        // the added process's placeholders expand
        let args = l.expand_args(&l.processes[0], "d", Path::new("/r"));
        assert!(args.contains(&"/r".to_owned()));
        assert!(!args.iter().any(|a| a.contains('{')));
        // the task and the launch file are attached in their roles, the scene by the
        // recorder's --scene
        let attached: Vec<&str> = args
            .windows(2)
            .filter(|w| w[0] == "--attach")
            .map(|w| w[1].as_str())
            .collect();
        let task = l.run.files["task"].display().to_string();
        let launch = path.canonicalize().unwrap().display().to_string();
        assert_eq!(
            attached,
            [format!("task={task}"), format!("launch={launch}")]
        );
        assert!(args.windows(2).any(|w| w[0] == "--scene"));
    }

    #[test]
    fn existing_participant_settings_are_extended() {
        let mut a: Vec<String> = ["--participants", "10"].map(String::from).to_vec();
        expect_recorder(&mut a, &[]);
        assert_eq!(a, ["--participants", "11"]);
        let mut b: Vec<String> = vec!["--participants=3".into()];
        expect_recorder(&mut b, &[]);
        assert_eq!(b, ["--participants=4"]);
        let mut c: Vec<String> = ["--expect", "x,y"].map(String::from).to_vec();
        expect_recorder(&mut c, &["z".into()]);
        assert_eq!(c, ["--expect", "x,y", "--expect", "recorder"]);
    }

    #[test]
    fn realtime_runs_record_at_200_hz_and_files_without_a_robot_do_not() {
        let path = shipped("sim.toml");
        let mut l = LaunchFile::load(&path).unwrap();
        add_recorder(&mut l, &path);
        assert_eq!(l.processes[0].rate_hz, REALTIME_HZ);
        assert!(!l.processes[0].args.contains(&"--tick-rate".to_owned()));
        let master = l.processes.iter().find(|p| p.name == "plant-sim").unwrap();
        assert!(flag_value(&master.args, "--expect").is_none());
        l.run.files.remove("robot_tendons");
        assert!(why_not(&l, false).unwrap().contains("robot_tendons"));
        l.run.record = false;
        assert!(why_not(&l, false).unwrap().contains("record = false"));
    }
}
