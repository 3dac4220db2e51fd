//! recorder: writes every topic of a run to one MCAP file, in the layout of docs/DESIGN.md
//! ("The run recording"): one CDR channel per topic of the msgs
//! [`catalog`](handarm_msgs::catalog) (ros2msg schema from `handarm_msgs::ros2`, metadata
//! `service` and `type`), `/tf` (`foxglove.FrameTransform`, forward kinematics of every URDF joint,
//! see [`tf`]) and `/scene` (`foxglove.SceneUpdate`, see [`scene`]), both with Foxglove's
//! published JSON Schemas (see [`schema`]), the URDF and the run's files attached under names
//! that say what they are (see [`attachment_names`]), metadata `run`, `recording` (per
//! channel "<written> <lost>") and `summary`.
//!
//! It never stalls a control loop:
//! - it subscribes through [`Tap`]s (buffer [`TAP_BUFFER`]), which never block a publisher;
//! - lockstep: it is a participant with a period of [`DRAIN_TICKS`] ticks, so the master
//!   waits for it only every 20th tick; it is an observer
//!   ([`Process::observe_lockstep`]): it acks each of its ticks as it begins, then copies
//!   what the taps hold into a batch while the others compute (the master waits for it at
//!   its next tick, so a drain finds at most two periods of samples in a tap); JSON
//!   encoding, compression and file writes happen in the [`writer`] thread;
//! - real time: it drains at [`REALTIME_HZ`] on absolute deadlines, drain loop and writer
//!   thread under `SCHED_IDLE`, compression in the writer thread (no zstd workers at normal
//!   priority; see [`writer`]).
//!
//! Lost samples (a tap drained too late, or samples published before it connected) are
//! counted per channel from sequence gaps and reported in the `recording` metadata and the
//! log.
//!
//! `summary`: the recorder stops after every other process (the launcher starts it first and
//! stops in reverse order), so at its orderly stop it reads `mlc-master.json` and
//! `plant-sim.json` from `--run-dir` and stores `{ "json": <text> }` where the text is the
//! document `{ "clock", "task", "plant" }` of the launcher's `summary.json` (without the
//! launcher's `outcome`, which is only known after the recorder stopped).
//!
//! Readiness: once every tap is open the recorder writes `<run-dir>/recorder.ready`
//! ([`READY_FILE`]); the launcher waits for it before starting the other processes, so the
//! recording starts at every publisher's first sample.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::Parser;
use handarm_msgs::catalog::TOPICS;
use handarm_runtime::{AnyTap, Args, ClockMode, Flow, Process, Runtime, RuntimeError, TAP_BUFFER};
use serde_json::Value;

mod error;
pub mod scene;
pub mod schema;
pub mod tf;
pub mod view;
pub mod writer;

pub use error::RecorderError;
pub use writer::{ChannelSpec, ChannelStats, Rec, RecordingStats};

/// Process name: `status/recorder`, lockstep participant name, log.
pub const PROCESS_NAME: &str = "recorder";
/// Lockstep: the recorder runs every this many ticks (its default `--rate` is the tick rate
/// over this).
pub const DRAIN_TICKS: u32 = 20;
/// Real time: default drain rate, Hz.
pub const REALTIME_HZ: f64 = 200.0;
/// Written into `--run-dir` once every tap is open.
pub const READY_FILE: &str = "recorder.ready";
/// File name of the recording in `--run-dir`.
pub const RECORDING_FILE: &str = "run.mcap";

/// The `recorder` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "recorder",
    about = "Records every topic of a handarm run into one MCAP file"
)]
pub struct Cli {
    /// The shared handarm arguments (`--rate`: drain rate; default 200 Hz in real time, the
    /// tick rate / 20 in lockstep).
    #[command(flatten)]
    pub rt: Args,
    /// Run folder: `run.mcap` goes here, the processes' summaries are read from here.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// The recording (default `<run-dir>/run.mcap`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Names of the run's processes (one `/status/<name>` channel each), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub processes: Vec<String>,
    /// Robot URDF (attached as `robot.urdf`, [`URDF_ATTACHMENT`]; frame tree of `/tf`).
    #[arg(long)]
    pub robot_urdf: PathBuf,
    /// Robot tendon and motor TOML (with the URDF, the robot model).
    #[arg(long)]
    pub robot_tendons: PathBuf,
    /// Scene TOML (arm base pose, `/scene` cubes; attached as `scene/<file name>`).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Further files to attach, as `ROLE=PATH` (the launcher's `task=...`, `launch=...`),
    /// each named `ROLE/<file name>` in the recording; repeatable. Two files of one name
    /// are refused.
    #[arg(long = "attach", value_name = "ROLE=PATH")]
    pub attach: Vec<Attach>,
    /// The launch file of the run (metadata `run.launch`).
    #[arg(long)]
    pub launch: Option<PathBuf>,
    /// `/tf` rate, Hz of the run's clock.
    #[arg(long, default_value_t = 100.0)]
    pub tf_rate: f64,
}

/// Name of the URDF's attachment (also the source of `/robot_description`).
pub const URDF_ATTACHMENT: &str = "robot.urdf";
/// Role of the scene file's attachment: it is named `scene/<file name>`.
pub const SCENE_ROLE: &str = "scene";

/// A file to attach under a role (`--attach ROLE=PATH`): named `ROLE/<file name>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Attach {
    /// what the file is to the run (`task`, `launch`): a lowercase word
    pub role: String,
    /// the file
    pub path: PathBuf,
}

impl std::str::FromStr for Attach {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (role, path) = s
            .split_once('=')
            .ok_or_else(|| format!("{s:?} is not ROLE=PATH (e.g. task=tasks/thesis.toml)"))?;
        let word = |c: char| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-';
        if role.is_empty() || !role.chars().all(word) {
            return Err(format!(
                "role {role:?} of {s:?}: must be a non-empty word of a-z, 0-9, '_' and '-'"
            ));
        }
        if path.is_empty() {
            return Err(format!("{s:?}: no path after {role}="));
        }
        Ok(Self {
            role: role.to_owned(),
            path: PathBuf::from(path),
        })
    }
}

/// The attachments of a recording, by name, with their files: the URDF as
/// [`URDF_ATTACHMENT`], the scene as `scene/<file name>`, each `--attach ROLE=PATH` as
/// `ROLE/<file name>`, in that order. Two files of one name (a role given twice with files of
/// one name) are refused, naming both: a reader looks attachments up by name.
pub fn attachment_names(
    urdf: &Path,
    scene: Option<&Path>,
    attach: &[Attach],
) -> Result<Vec<(String, PathBuf)>, RecorderError> {
    let mut out: Vec<(String, PathBuf)> = vec![(URDF_ATTACHMENT.to_owned(), urdf.to_owned())];
    let roles = scene
        .map(|p| (SCENE_ROLE, p))
        .into_iter()
        .chain(attach.iter().map(|a| (a.role.as_str(), a.path.as_path())));
    for (role, path) in roles {
        let name = format!("{role}/{}", file_name(path));
        if let Some((_, first)) = out.iter().find(|(n, _)| *n == name) {
            return Err(RecorderError::AttachmentName {
                name,
                first: first.clone(),
                second: path.to_owned(),
            });
        }
        out.push((name, path.to_owned()));
    }
    Ok(out)
}

/// The recorded channels of a run of `processes` in `domain`, in catalog order.
pub fn channels(rt_names: &handarm_msgs::ServiceNames, processes: &[&str]) -> Vec<ChannelSpec> {
    TOPICS
        .iter()
        .flat_map(|t| {
            t.paths(processes).into_iter().map(move |p| ChannelSpec {
                topic: format!("/{p}"),
                service: rt_names.custom(&p),
                msg: t.msg,
            })
        })
        .collect()
}

fn read(path: &Path, what: &'static str) -> Result<Vec<u8>, RecorderError> {
    std::fs::read(path).map_err(|source| RecorderError::Io {
        path: path.to_owned(),
        what,
        source,
    })
}

fn media_type(p: &Path) -> &'static str {
    match p.extension().and_then(|e| e.to_str()) {
        Some("urdf" | "xml") => "application/xml",
        Some("toml") => "application/toml",
        Some("json") => "application/json",
        _ => "application/octet-stream",
    }
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

/// What the recording adds to a sample's stamp to make its MCAP log time, so that log times
/// are wall-clock ns since the Unix epoch (a viewer shows the run's date, not 1970) while
/// every header keeps the run's own clock: in lockstep (stamps are simulated time from tick
/// 0) the run's start on the wall clock; in real time (stamps are `CLOCK_MONOTONIC`) the
/// wall clock's lead over the monotonic one. Written as metadata `run.log_time_offset_ns`.
pub fn log_time_offset_ns(clock: ClockMode) -> u64 {
    let read = |id: libc::clockid_t| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes the timespec it is given; both clocks exist on Linux.
        unsafe { libc::clock_gettime(id, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    };
    let wall = read(libc::CLOCK_REALTIME);
    match clock {
        ClockMode::Lockstep => wall,
        ClockMode::Realtime => wall.saturating_sub(read(libc::CLOCK_MONOTONIC)),
    }
}

/// The `summary` metadata text: `{ "clock", "task", "plant" }` from the run folder, or None
/// when neither process left its file.
pub fn summary_text(run_dir: &Path, clock: ClockMode) -> Option<String> {
    let part = |f: &str| {
        std::fs::read_to_string(run_dir.join(f))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
    };
    let task = part("mlc-master.json");
    let plant = part("plant-sim.json");
    if task.is_none() && plant.is_none() {
        return None;
    }
    let clock = match clock {
        ClockMode::Realtime => "realtime",
        ClockMode::Lockstep => "lockstep",
    };
    let missing = |f: &str| serde_json::json!({ "missing": f });
    let doc = serde_json::json!({
        "clock": clock,
        "task": task.unwrap_or_else(|| missing("mlc-master.json")),
        "plant": plant.unwrap_or_else(|| missing("plant-sim.json")),
    });
    serde_json::to_string_pretty(&doc).ok()
}

/// What a recording is made of, loaded and validated before the process joins the domain.
struct Inputs {
    tree: tf::FrameTree,
    scene: Option<scene::SceneView>,
    attachments: Vec<writer::AttachmentSpec>,
    /// drain rate, Hz
    rate: f64,
}

/// Loads the robot description, the scene view, the frame tree and every attachment, and
/// checks the rates (in lockstep the drain rate must divide the tick rate).
fn inputs(cli: &Cli) -> Result<Inputs, RecorderError> {
    let (tree, scene) = view::load(&cli.robot_urdf, &cli.robot_tendons, cli.scene.as_deref())?;
    let mut attachments = Vec::new();
    for (name, p) in attachment_names(&cli.robot_urdf, cli.scene.as_deref(), &cli.attach)? {
        let what = if name == URDF_ATTACHMENT {
            "reading the URDF"
        } else {
            "reading the attachment"
        };
        attachments.push(writer::AttachmentSpec {
            data: read(&p, what)?,
            media_type: media_type(&p).into(),
            name,
        });
    }
    let rate = match cli.rt.clock {
        ClockMode::Realtime => cli.rt.rate_or(REALTIME_HZ),
        ClockMode::Lockstep => {
            let rate = cli.rt.rate_or(cli.rt.tick_rate / f64::from(DRAIN_TICKS));
            cli.rt.period_ticks(rate)?;
            rate
        }
    };
    Ok(Inputs {
        tree,
        scene,
        attachments,
        rate,
    })
}

/// `--check`: the robot description, the scene view, the frame tree, every attachment and
/// the rates, loaded and validated as [`run`] does before it joins the domain; nothing is
/// created or written.
pub fn check(cli: &Cli) -> Result<(), RecorderError> {
    inputs(cli).map(|_| ())
}

/// Records a run until SIGINT/SIGTERM (or, lockstep, the master going away).
pub fn run(cli: &Cli) -> Result<RecordingStats, RecorderError> {
    let inputs = inputs(cli)?;
    let mut p = Process::new(PROCESS_NAME, &cli.rt)?;
    // lockstep: each ring is acked at once, the drain runs while the others compute
    p.observe_lockstep();
    let mut node = RecorderNode::open(cli, inputs, p.runtime())?;
    if cli.rt.clock == ClockMode::Realtime {
        // after the writer thread started (it sets its own, lower, class)
        writer::lower_priority(writer::Priority::Idle);
    }
    let result = p.run(node.rate_hz(), |tick, _health| node.cycle(tick));
    // Whatever ended the loop, the file is completed: the last samples (the other
    // processes' final status among them), the counts, the summary.
    let stats = node.finish();
    drop(p);
    let stats = stats?;
    result?;
    Ok(stats)
}

/// The recorder on its taps: [`RecorderNode::cycle`] is what its process runs each period
/// ([`run`]); a process that runs several nodes runs it beside them, its taps then fed in
/// that process ([`Runtime::deliver_in_process`]).
pub struct RecorderNode {
    sources: Vec<Box<dyn AnyTap>>,
    handle: writer::WriterHandle,
    run_dir: PathBuf,
    clock: ClockMode,
    rate: f64,
    send_err: Option<RecorderError>,
}

impl std::fmt::Debug for RecorderNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderNode")
            .field("channels", &self.sources.len())
            .field("rate", &self.rate)
            .finish_non_exhaustive()
    }
}

impl RecorderNode {
    /// Loads what [`run`] loads (the `--check` inputs), opens a tap per channel on `rt`,
    /// starts the writer thread and writes `<run-dir>/recorder.ready`.
    pub fn new(cli: &Cli, rt: &Runtime) -> Result<Self, RecorderError> {
        Self::open(cli, inputs(cli)?, rt)
    }

    fn open(cli: &Cli, inputs: Inputs, rt: &Runtime) -> Result<Self, RecorderError> {
        let Inputs {
            tree,
            scene,
            attachments,
            rate,
        } = inputs;
        let clock = cli.rt.clock;
        let mut procs: Vec<&str> = cli.processes.iter().map(String::as_str).collect();
        if !procs.contains(&PROCESS_NAME) {
            procs.push(PROCESS_NAME);
        }
        let specs = channels(rt.names(), &procs);
        let mut sources: Vec<Box<dyn AnyTap>> = Vec::with_capacity(specs.len());
        for s in &specs {
            sources.push(rt.any_tap(s.msg, &s.service)?);
        }
        let out = cli
            .out
            .clone()
            .unwrap_or_else(|| cli.run_dir.join(RECORDING_FILE));
        let log_offset_ns = log_time_offset_ns(clock);
        let run_meta = BTreeMap::from([
            (
                "launch".to_owned(),
                cli.launch
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
            ),
            ("clock".to_owned(), format!("{clock:?}").to_lowercase()),
            ("domain".to_owned(), cli.rt.domain.clone()),
            ("urdf_path".to_owned(), cli.robot_urdf.display().to_string()),
            ("tf_rate_hz".to_owned(), cli.tf_rate.to_string()),
            ("drain_rate_hz".to_owned(), rate.to_string()),
            ("tap_buffer".to_owned(), TAP_BUFFER.to_string()),
            ("log_time_offset_ns".to_owned(), log_offset_ns.to_string()),
        ]);
        let handle = writer::spawn(writer::WriterSetup {
            path: out.clone(),
            channels: specs.clone(),
            tree,
            scene,
            tf_period_ns: (1e9 / cli.tf_rate.max(1e-3)).round() as u64,
            run: run_meta,
            attachments,
            lockstep: clock == ClockMode::Lockstep,
            log_offset_ns,
        })?;
        std::fs::write(cli.run_dir.join(READY_FILE), format!("{}\n", out.display())).map_err(
            |source| RecorderError::Io {
                path: cli.run_dir.join(READY_FILE),
                what: "writing",
                source,
            },
        )?;
        tracing::info!(channels = specs.len(), rate_hz = rate, file = %out.display(), "recording");
        Ok(Self {
            sources,
            handle,
            run_dir: cli.run_dir.clone(),
            clock,
            rate,
            send_err: None,
        })
    }

    /// The drain rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate
    }

    fn drain_all(&mut self, batch: &mut Vec<Rec>) -> Result<(), RuntimeError> {
        for (i, s) in self.sources.iter_mut().enumerate() {
            let ch = i as u16;
            s.drain_any(&mut |msg| batch.push(Rec { ch, msg }))?;
        }
        Ok(())
    }

    /// One drain: what the taps hold goes to the writer as one batch (in lockstep, holding
    /// back the samples stamped at or after the tick); [`Flow::Stop`] once the writer has
    /// failed (the error comes from [`RecorderNode::finish`]).
    pub fn cycle(&mut self, tick: &handarm_runtime::Tick) -> Result<Flow, RuntimeError> {
        let mut batch = self.handle.buffer();
        self.drain_all(&mut batch)?;
        let hold = (tick.mode == ClockMode::Lockstep).then_some(tick.t_ns);
        if let Err(e) = self.handle.send(batch, hold) {
            self.send_err = Some(e);
            return Ok(Flow::Stop);
        }
        Ok(Flow::Continue)
    }

    /// Completes the file: a last drain, the counts, the summary of the run folder (read
    /// now: call it after the other nodes wrote theirs); removes `recorder.ready`.
    pub fn finish(mut self) -> Result<RecordingStats, RecorderError> {
        let mut batch = self.handle.buffer();
        let last = self.drain_all(&mut batch);
        let sent = self.handle.send(batch, None);
        let lost: Vec<u64> = self.sources.iter().map(|s| s.lost()).collect();
        let Self {
            sources,
            handle,
            run_dir,
            clock,
            send_err,
            ..
        } = self;
        let stats = handle.finish(lost, summary_text(&run_dir, clock));
        let _ = std::fs::remove_file(run_dir.join(READY_FILE));
        drop(sources);
        let stats = stats?;
        for c in stats.channels.iter().filter(|c| c.lost > 0) {
            tracing::warn!(topic = %c.topic, lost = c.lost, written = c.written, "samples lost");
        }
        tracing::info!(
            file = %stats.path.display(),
            messages = stats.messages(),
            tf = stats.tf_messages,
            lost = stats.lost(),
            "recording written"
        );
        if let Some(e) = send_err {
            return Err(e);
        }
        last?;
        sent?;
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attach(s: &str) -> Attach {
        s.parse().unwrap()
    }

    #[test]
    fn a_scene_and_a_task_of_one_file_name_get_names_of_their_roles() {
        let names = attachment_names(
            Path::new("robots/handarm.urdf"),
            Some(Path::new("scenes/thesis.toml")),
            &[
                attach("task=tasks/thesis.toml"),
                attach("launch=/abs/launch/thesis.toml"),
            ],
        )
        .unwrap();
        let names: Vec<&str> = names.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "robot.urdf",
                "scene/thesis.toml",
                "task/thesis.toml",
                "launch/thesis.toml"
            ]
        );
    }

    #[test]
    fn two_files_under_one_name_are_refused_naming_both() {
        let err = attachment_names(
            Path::new("robot.urdf"),
            Some(Path::new("a/scene.toml")),
            &[attach("task=a/t.toml"), attach("task=b/t.toml")],
        )
        .unwrap_err();
        let RecorderError::AttachmentName {
            name,
            first,
            second,
        } = &err
        else {
            panic!("{err:?}")
        };
        assert_eq!(name, "task/t.toml");
        assert_eq!(
            (first.as_path(), second.as_path()),
            (Path::new("a/t.toml"), Path::new("b/t.toml"))
        );
        let text = err.to_string();
        assert!(
            text.contains("a/t.toml") && text.contains("b/t.toml"),
            "{text}"
        );
        // an --attach in the scene's role with the scene's file name collides with it too
        let err = attachment_names(
            Path::new("robot.urdf"),
            Some(Path::new("scenes/x.toml")),
            &[attach("scene=other/x.toml")],
        )
        .unwrap_err();
        assert!(
            matches!(err, RecorderError::AttachmentName { ref name, .. } if name == "scene/x.toml")
        );
    }

    #[test]
    fn an_attach_argument_needs_a_role_word_and_a_path() {
        assert_eq!(
            attach("task=dir/a=b.toml"),
            Attach {
                role: "task".into(),
                path: "dir/a=b.toml".into()
            }
        );
        for bad in [
            "tasks/thesis.toml",
            "=x.toml",
            "Task=x.toml",
            "a/b=x.toml",
            "task=",
        ] {
            let err = bad.parse::<Attach>().unwrap_err();
            assert!(err.contains(bad), "{bad}: {err}");
        }
        // through the command line as the launcher passes it
        let cli = Cli::try_parse_from([
            "recorder",
            "--run-dir",
            "r",
            "--robot-urdf",
            "u.urdf",
            "--robot-tendons",
            "t.toml",
            "--attach",
            "task=short-task.toml",
        ])
        .unwrap();
        assert_eq!(cli.attach, [attach("task=short-task.toml")]);
        assert!(
            Cli::try_parse_from([
                "recorder",
                "--run-dir",
                "r",
                "--robot-urdf",
                "u.urdf",
                "--robot-tendons",
                "t.toml",
                "--attach",
                "short-task.toml",
            ])
            .is_err()
        );
    }
}
