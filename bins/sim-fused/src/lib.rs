//! `sim-fused`: every node of a lockstep run in one process and one thread (docs/DESIGN.md,
//! "One-process mode").
//!
//! Its command line is the node command lines of the run, each after `--node NAME BIN`:
//!
//! ```text
//! sim-fused [--check] [--report FILE] --node plant-sim plant-sim --domain D --clock lockstep ...
//!           --node vllc-finger-0 vllc-finger --domain D --clock lockstep --rate 1000 --finger 0 ...
//! ```
//!
//! Each node is built by its own binary's library from the same arguments and files as its
//! process ([`handarm_plant::process::Setup`], [`handarm_vllc_finger::sim_node_from`],
//! [`handarm_llc_finger::node_on`], [`handarm_llc_arm::node_on`],
//! [`handarm_mlc_master::node_from`], [`handarm_recorder::RecorderNode`]), and runs the same
//! cycle function; only the hand-off differs: the plant is the lockstep clock master
//! ([`handarm_plant::process::run_fused`]) and calls the other nodes through [`Fused`] in
//! their order where a master waits for the acks, and the samples go from node to node in
//! the process ([`Runtime::deliver_in_process`]). The robot description is loaded once for
//! the nodes that name the same files, and mlc-master's sequencer is made in a thread of
//! its own while the others are built. Participants of other processes still join through
//! the doorbell board.
//!
//! The first node must be the plant (`plant-sim`, the clock); the others may come in any
//! number and order, each at most once by name. The launcher writes this command line from a
//! launch file whose `[run] clock` is `"fused"` (see `handarm-launch`).
//!
//! Exit codes ([`exit`]): 0 the task is done (or the run was stopped by a signal), 3 the
//! task failed, [`exit::NODE_FAILED`] a node failed (named in the report and on stderr),
//! 2 a bad command line, 1 any other error.

use std::path::PathBuf;

use handarm_llc_arm as llc_arm;
use handarm_llc_finger as llc_finger;
use handarm_mlc_master as mlc;
use handarm_model::HandArm;
use handarm_plant::process as plant;
use handarm_recorder as recorder;
use handarm_runtime::llc::{LlcNode, LlcShell};
use handarm_runtime::{Fused, NodeEnd, NodeState, Process, Runtime, RuntimeError, StopFlag};
use handarm_vllc_finger as vllc;

/// The exit codes of `sim-fused`.
pub mod exit {
    /// the task is done, or the run was stopped by a signal
    pub const OK: u8 = 0;
    /// an error that is not a node's failure (the plant's, joining the domain, the report)
    pub const ERROR: u8 = 1;
    /// a bad command line
    pub const USAGE: u8 = 2;
    /// the task failed (as mlc-master's exit code)
    pub const TASK_FAILED: u8 = 3;
    /// a node's cycle failed (the node is named in the report and on stderr)
    pub const NODE_FAILED: u8 = 4;
}

/// The process's name on the bus (its iceoryx2 node).
pub const PROCESS_NAME: &str = "sim-fused";

/// What `sim-fused --help` prints.
pub const USAGE: &str = "usage: sim-fused [--check] [--report FILE] --node NAME BIN [ARG]... [--node NAME BIN [ARG]...]...
  every node of a lockstep run in one process; the first node is the plant (BIN plant-sim),
  the others are vllc-finger, llc-finger, llc-arm, mlc-master or recorder, each with the
  command line its own process takes
  --check        check every node's inputs (its binary's --check) and exit
  --report FILE  write how each node's run ended, the failures and the wall time as JSON";

/// Everything that can go wrong in `sim-fused`.
#[derive(Debug, thiserror::Error)]
pub enum FusedError {
    /// The command line is not `[--check] [--report FILE] --node NAME BIN ARGS...`.
    #[error("command line: {what}")]
    Usage {
        /// what is wrong
        what: String,
    },
    /// A node's command line or set-up failed (its binary's own error, in words).
    #[error("node {node:?} ({bin}): {what}")]
    Node {
        /// the node
        node: String,
        /// its binary
        bin: String,
        /// its error
        what: String,
    },
    /// The plant (the clock master) failed.
    #[error("node \"plant-sim\": {0}")]
    Plant(#[from] handarm_plant::PlantError),
    /// Joining the domain or a port failed.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// The report file could not be written.
    #[error("cannot write the report {}", file.display())]
    Report {
        /// the file
        file: PathBuf,
        /// the I/O error
        #[source]
        source: std::io::Error,
    },
}

/// One node of the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeSpec {
    /// its name (the process name it would have: `status/<name>`)
    pub name: String,
    /// its binary's name (a path is taken by its file name)
    pub bin: String,
    /// its own command line, without the program name
    pub args: Vec<String>,
}

impl NodeSpec {
    /// The binary's file name: which library builds the node.
    fn kind(&self) -> &str {
        self.bin.rsplit('/').next().unwrap_or(&self.bin)
    }

    fn argv(&self) -> impl Iterator<Item = &str> {
        std::iter::once(self.kind()).chain(self.args.iter().map(String::as_str))
    }
}

/// The command line of `sim-fused`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cli {
    /// `--check`: every node's inputs are checked, nothing joins the domain
    pub check: bool,
    /// `--report FILE`
    pub report: Option<PathBuf>,
    /// the nodes, the plant first
    pub nodes: Vec<NodeSpec>,
}

/// The binaries whose nodes run in-process (the plant first).
pub const KINDS: [&str; 6] = [
    "plant-sim",
    "vllc-finger",
    "llc-finger",
    "llc-arm",
    "mlc-master",
    "recorder",
];

impl Cli {
    /// Parses the arguments after the program name. An argument `--node` always starts the
    /// next node (no handarm binary has such a flag).
    pub fn parse(args: &[String]) -> Result<Cli, FusedError> {
        let usage = |what: String| FusedError::Usage { what };
        let mut cli = Cli {
            check: false,
            report: None,
            nodes: Vec::new(),
        };
        let mut it = args.iter();
        let mut next = it.next();
        while let Some(a) = next {
            match a.as_str() {
                "--node" => break,
                "--check" => cli.check = true,
                "--report" => {
                    let f = it
                        .next()
                        .ok_or_else(|| usage("--report needs a file".into()))?;
                    cli.report = Some(PathBuf::from(f));
                }
                other => return Err(usage(format!("unknown argument {other:?}"))),
            }
            next = it.next();
        }
        while next.is_some() {
            let (Some(name), Some(bin)) = (it.next(), it.next()) else {
                return Err(usage("--node needs a NAME and a BIN".into()));
            };
            let mut spec = NodeSpec {
                name: name.clone(),
                bin: bin.clone(),
                args: Vec::new(),
            };
            next = it.next();
            while let Some(a) = next
                && a != "--node"
            {
                spec.args.push(a.clone());
                next = it.next();
            }
            if !KINDS.contains(&spec.kind()) {
                return Err(usage(format!(
                    "node {:?}: binary {:?} cannot run in one process (one of {KINDS:?})",
                    spec.name, spec.bin
                )));
            }
            if cli.nodes.iter().any(|n| n.name == spec.name) {
                return Err(usage(format!("node {:?} is given twice", spec.name)));
            }
            cli.nodes.push(spec);
        }
        match cli.nodes.first() {
            None => return Err(usage("no --node".into())),
            Some(n) if n.kind() != "plant-sim" => {
                return Err(usage(format!(
                    "the first node must be the plant (plant-sim), not {:?}",
                    n.name
                )));
            }
            Some(_) => {}
        }
        if let Some(n) = cli.nodes.iter().skip(1).find(|n| n.kind() == "plant-sim") {
            return Err(usage(format!("node {:?}: a second plant", n.name)));
        }
        Ok(cli)
    }
}

/// How a run ended.
#[derive(Debug)]
pub struct Outcome {
    /// how the plant's loop ended
    pub end: plant::EndReason,
    /// mlc-master's outcome, if it ran here
    pub task: Option<mlc::Outcome>,
    /// how each node (not the plant) ended, in order
    pub nodes: Vec<NodeEnd>,
    /// the nodes that failed: name, tick, error
    pub failures: Vec<(String, u64, String)>,
}

impl Outcome {
    /// The exit code ([`exit`]).
    pub fn exit_code(&self) -> u8 {
        if !self.failures.is_empty() {
            return exit::NODE_FAILED;
        }
        match self.task {
            Some(mlc::Outcome::Failed(_)) => exit::TASK_FAILED,
            _ => exit::OK,
        }
    }
}

/// A node's own error in words (with its causes).
fn words(e: impl Into<anyhow::Error>) -> String {
    format!("{:#}", e.into())
}

/// A node built from its command line, before it is handed to the executor.
enum Built {
    Vllc(Box<(Process, vllc::VllcNode<vllc::sim::SimFinger>)>),
    LlcFinger(Box<LlcNode<llc_finger::FingerCore>>),
    LlcArm(Box<LlcNode<llc_arm::ArmCore>>),
    Mlc(Box<mlc::MlcNode>, Box<mlc::Cli>),
    Recorder(Box<(Process, recorder::RecorderNode)>),
}

/// A node's state while the executor runs its cycle.
enum Running {
    Vllc(Box<vllc::VllcNode<vllc::sim::SimFinger>>),
    LlcFinger(Box<LlcShell<llc_finger::FingerCore>>),
    LlcArm(Box<LlcShell<llc_arm::ArmCore>>),
    Mlc(Box<mlc::MlcMaster>, Box<mlc::Cli>),
    Recorder(Option<Box<recorder::RecorderNode>>),
}

fn parse_node<C: clap::Parser>(spec: &NodeSpec) -> Result<C, FusedError> {
    C::try_parse_from(spec.argv()).map_err(|e| FusedError::Node {
        node: spec.name.clone(),
        bin: spec.bin.clone(),
        what: e.to_string(),
    })
}

/// `--check`: each node's binary's own check, in this process (nothing joins the domain).
fn check(cli: &Cli) -> Result<(), FusedError> {
    for spec in &cli.nodes {
        let failed = |what: String| FusedError::Node {
            node: spec.name.clone(),
            bin: spec.bin.clone(),
            what,
        };
        match spec.kind() {
            "plant-sim" => {
                let mut c: plant::Cli = parse_node(spec)?;
                c.rt.check = true;
                plant::run(&c).map_err(|e| failed(words(e)))?;
            }
            "vllc-finger" => {
                let mut c: vllc::Cli = parse_node(spec)?;
                c.rt.check = true;
                vllc::run(&c).map_err(|e| failed(words(e)))?;
            }
            "llc-finger" => {
                let mut c: llc_finger::Cli = parse_node(spec)?;
                c.rt.check = true;
                check_llc(llc_finger::run(&c), &failed)?;
            }
            "llc-arm" => {
                let mut c: llc_arm::Cli = parse_node(spec)?;
                c.rt.check = true;
                check_llc(llc_arm::run(&c), &failed)?;
            }
            "recorder" => {
                let c: recorder::Cli = parse_node(spec)?;
                recorder::check(&c).map_err(|e| failed(words(e)))?;
            }
            _ => {
                let mut c: mlc::Cli = parse_node(spec)?;
                c.rt.check = true;
                mlc::run(&c).map_err(|e| failed(words(e)))?;
            }
        }
    }
    Ok(())
}

/// An LLC's `--check` result; a second tracing set-up in this process is no failure.
fn check_llc<E: Into<anyhow::Error>>(
    r: Result<handarm_runtime::RunSummary, E>,
    failed: &dyn Fn(String) -> FusedError,
) -> Result<(), FusedError> {
    r.map(|_| ()).map_err(|e| failed(words(e)))
}

/// Runs every node of `cli` in this process until the task ends, a node fails (and the
/// others had their grace), a signal, or the plant's `--duration`; writes the plant's and
/// mlc-master's summaries (their `--run-dir`) and, with `--report`, the report.
pub fn run(cli: &Cli) -> Result<Outcome, FusedError> {
    if cli.check {
        check(cli)?;
        return Ok(Outcome {
            end: plant::EndReason::Checked,
            task: None,
            nodes: Vec::new(),
            failures: Vec::new(),
        });
    }
    let wall = std::time::Instant::now();
    let plant_spec = &cli.nodes[0];
    let plant_cli: plant::Cli = parse_node(plant_spec)?;
    let args = &plant_cli.rt;
    handarm_runtime::init_tracing(args.log_format)?;
    // mlc-master's set-up (its task, the grasp force and the reach checks) needs no port:
    // it runs beside the building of the others
    let mlc_setup = cli
        .nodes
        .iter()
        .find(|n| n.kind() == "mlc-master")
        .map(|spec| {
            let c: Result<mlc::Cli, _> = parse_node(spec);
            c.map(|c| std::thread::spawn(move || (mlc::sequencer(&c).map_err(words), c)))
        })
        .transpose()?;
    let setup = plant::Setup::load(&plant_cli)?;
    // the robot description, loaded once for every node that names the same files
    let mut robots = Robots::default();
    robots.insert(
        (&plant_cli.robot_urdf, &plant_cli.robot_tendons),
        setup.model.clone(),
    );
    // the handlers before the node exists, as every process does
    let stop = StopFlag::from_signals()?;
    let rt = Runtime::new(&args.domain, PROCESS_NAME)?;
    // the nodes' samples go straight from node to node; iceoryx2 carries what other
    // processes (the launcher, the recorder) subscribe to
    rt.deliver_in_process();
    let mut p = Process::on_runtime(plant::PROCESS_NAME, args, &rt, stop.clone())?;
    let mut world = plant::ConnectedPlant::new(&setup, p.runtime())?;
    let mut built = Vec::with_capacity(cli.nodes.len() - 1);
    let mut mlc_setup = mlc_setup;
    for spec in &cli.nodes[1..] {
        let b = match (spec.kind(), mlc_setup.take()) {
            ("mlc-master", Some(handle)) => build_mlc(spec, handle, &rt, &stop, &args.domain)?,
            (_, pending) => {
                mlc_setup = pending;
                build(spec, &rt, &stop, &args.domain, &mut robots)?
            }
        };
        built.push((spec, b));
    }
    let tick_ns = (1e9 / f64::from(setup.tick_hz)).round() as u64;
    let mut procs = Vec::with_capacity(built.len());
    let mut nodes = Vec::with_capacity(built.len());
    for (_, b) in built {
        let (process, rate, node) = match b {
            Built::Vllc(b) => {
                let (process, v) = *b;
                (process, v.rate_hz(), Running::Vllc(Box::new(v)))
            }
            Built::LlcFinger(n) => {
                let n = *n;
                (n.process, n.rate_hz, Running::LlcFinger(Box::new(n.shell)))
            }
            Built::LlcArm(n) => {
                let n = *n;
                (n.process, n.rate_hz, Running::LlcArm(Box::new(n.shell)))
            }
            Built::Mlc(n, c) => {
                let n = *n;
                (n.process, n.rate_hz, Running::Mlc(Box::new(n.mlc), c))
            }
            Built::Recorder(b) => {
                let (process, r) = *b;
                (process, r.rate_hz(), Running::Recorder(Some(Box::new(r))))
            }
        };
        procs.push((process, rate));
        nodes.push(node);
    }
    let (end, ends, failures, (setup_s, loop_s, loop_sched)) = {
        let mut fused = Fused::new(&rt, tick_ns)?;
        for (node, (process, rate)) in nodes.iter_mut().zip(procs) {
            match node {
                Running::Vllc(v) => fused.add(process, rate, |t, h| v.cycle(t, h))?,
                Running::LlcFinger(s) => fused.add(process, rate, |t, h| s.cycle(t, h))?,
                Running::LlcArm(s) => fused.add(process, rate, |t, h| s.cycle(t, h))?,
                Running::Mlc(m, _) => fused.add(process, rate, |t, h| m.cycle(t, h))?,
                Running::Recorder(r) => fused.add(process, rate, |t, _| match r {
                    Some(r) => r.cycle(t),
                    None => Ok(handarm_runtime::Flow::Stop),
                })?,
            }
        }
        let started = std::time::Instant::now();
        let setup_s = started.duration_since(wall).as_secs_f64();
        let sched0 = sched_times();
        let end = plant::run_fused(&plant_cli, &setup, &mut p, &mut world, &mut fused);
        let sched1 = sched_times();
        let loop_s = started.elapsed().as_secs_f64();
        let loop_sched = sched0.zip(sched1).map(|(a, b)| (b.0 - a.0, b.1 - a.1));
        let failures: Vec<(String, u64, String)> = fused
            .failures()
            .iter()
            .map(|f| (f.name.clone(), f.tick, f.error.to_string()))
            .collect();
        let ends = fused.finish()?;
        (end?, ends, failures, (setup_s, loop_s, loop_sched))
    };
    let mut task = None;
    let mut close_error = None;
    for node in &mut nodes {
        match node {
            Running::Vllc(v) => {
                if let Err(e) = v.close() {
                    close_error.get_or_insert(FusedError::Node {
                        node: "vllc-finger".into(),
                        bin: "vllc-finger".into(),
                        what: words(e),
                    });
                }
            }
            Running::Mlc(m, c) => {
                task = Some(mlc::outcome(c, m).map_err(|e| FusedError::Node {
                    node: mlc::PROCESS_NAME.into(),
                    bin: "mlc-master".into(),
                    what: words(e),
                })?);
            }
            Running::LlcFinger(_) | Running::LlcArm(_) | Running::Recorder(_) => {}
        }
    }
    // the recording last: its summary is read from the files the plant and the MLC wrote
    for node in &mut nodes {
        if let Running::Recorder(r) = node
            && let Some(r) = r.take()
            && let Err(e) = r.finish()
        {
            close_error.get_or_insert(FusedError::Node {
                node: recorder::PROCESS_NAME.into(),
                bin: "recorder".into(),
                what: words(e),
            });
        }
    }
    for (name, tick, error) in &failures {
        handarm_runtime::eprintln_quiet!(
            "{PROCESS_NAME}: node {name} failed at tick {tick}: {error}"
        );
    }
    let sim_s = world.plant().time();
    let wall_s = wall.elapsed().as_secs_f64();
    let outcome = Outcome {
        end,
        task,
        nodes: ends,
        failures,
    };
    if let Some(file) = &cli.report {
        let times = Times {
            sim_s,
            wall_s,
            setup_s,
            loop_s,
            loop_sched,
        };
        write_report(file, &outcome, &times)?;
    }
    if let Some(e) = close_error {
        return Err(e);
    }
    Ok(outcome)
}

/// The robot descriptions loaded so far, by their files (a handful at most).
#[derive(Default)]
struct Robots {
    loaded: Vec<((PathBuf, PathBuf), HandArm)>,
}

impl Robots {
    fn insert(&mut self, files: (&std::path::Path, &std::path::Path), robot: HandArm) {
        self.loaded
            .push(((files.0.to_owned(), files.1.to_owned()), robot));
    }

    /// The description of these files, loaded the first time they are named.
    fn get(
        &mut self,
        urdf: &std::path::Path,
        tendons: &std::path::Path,
    ) -> Result<&HandArm, handarm_model::ModelError> {
        let at = match self
            .loaded
            .iter()
            .position(|((u, t), _)| u == urdf && t == tendons)
        {
            Some(i) => i,
            None => {
                let robot = HandArm::load(urdf, tendons)?;
                self.insert((urdf, tendons), robot);
                self.loaded.len() - 1
            }
        };
        Ok(&self.loaded[at].1)
    }
}

/// The checks every node's command line gets: the plant's domain, its own process name.
struct Spec<'a> {
    spec: &'a NodeSpec,
    domain: &'a str,
}

impl Spec<'_> {
    fn failed(&self, what: String) -> FusedError {
        FusedError::Node {
            node: self.spec.name.clone(),
            bin: self.spec.bin.clone(),
            what,
        }
    }

    fn same_domain(&self, d: &str) -> Result<(), FusedError> {
        if d == self.domain {
            Ok(())
        } else {
            Err(self.failed(format!(
                "--domain {d} differs from the plant's {}",
                self.domain
            )))
        }
    }

    fn named(&self, want: &str) -> Result<(), FusedError> {
        if self.spec.name == want {
            Ok(())
        } else {
            Err(self.failed(format!(
                "its process name is {want:?}, not {:?}",
                self.spec.name
            )))
        }
    }
}

/// Builds one node (not the plant) from its command line on the shared runtime, its robot
/// description from `robots`.
fn build(
    spec: &NodeSpec,
    rt: &Runtime,
    stop: &StopFlag,
    domain: &str,
    robots: &mut Robots,
) -> Result<Built, FusedError> {
    let s = Spec { spec, domain };
    let failed = |e: anyhow::Error| s.failed(words(e));
    Ok(match spec.kind() {
        "vllc-finger" => {
            let c: vllc::Cli = parse_node(spec)?;
            s.same_domain(&c.rt.domain)?;
            s.named(&vllc::process_name(c.finger))?;
            let robot = robots
                .get(&c.robot_urdf, &c.robot_tendons)
                .map_err(|e| failed(e.into()))?;
            let loaded = vllc::Loaded::with_robot(&c, robot).map_err(|e| failed(e.into()))?;
            let process = Process::on_runtime(&spec.name, &c.rt, rt, stop.clone())?;
            let node =
                vllc::sim_node_from(&c, loaded, process.runtime()).map_err(|e| failed(e.into()))?;
            Built::Vllc(Box::new((process, node)))
        }
        "llc-finger" => {
            let c: llc_finger::Cli = parse_node(spec)?;
            s.same_domain(&c.rt.domain)?;
            s.named(&llc_finger::process_name(usize::from(c.finger)))?;
            let (urdf, tendons) = llc_finger::robot_files(&c);
            let robot = robots.get(&urdf, &tendons).map_err(|e| failed(e.into()))?;
            Built::LlcFinger(Box::new(
                llc_finger::node_on(&c, rt, stop.clone(), robot).map_err(|e| failed(e.into()))?,
            ))
        }
        "llc-arm" => {
            let c: llc_arm::Cli = parse_node(spec)?;
            s.same_domain(&c.rt.domain)?;
            s.named(llc_arm::PROCESS_NAME)?;
            let (urdf, tendons) = llc_arm::robot_files(&c);
            let robot = robots.get(&urdf, &tendons).map_err(|e| failed(e.into()))?;
            Built::LlcArm(Box::new(
                llc_arm::node_on(&c, rt, stop.clone(), robot).map_err(|e| failed(e.into()))?,
            ))
        }
        "recorder" => {
            let c: recorder::Cli = parse_node(spec)?;
            s.same_domain(&c.rt.domain)?;
            s.named(recorder::PROCESS_NAME)?;
            let process = Process::on_runtime(&spec.name, &c.rt, rt, stop.clone())?;
            let node =
                recorder::RecorderNode::new(&c, process.runtime()).map_err(|e| failed(e.into()))?;
            Built::Recorder(Box::new((process, node)))
        }
        _ => {
            let c: mlc::Cli = parse_node(spec)?;
            s.same_domain(&c.rt.domain)?;
            s.named(mlc::PROCESS_NAME)?;
            let node = mlc::node(&c, rt, stop.clone()).map_err(|e| failed(e.into()))?;
            Built::Mlc(Box::new(node), Box::new(c))
        }
    })
}

/// mlc-master's set-up made in its own thread: the sequencer (or its error in words) and
/// the command line.
type MlcSetup = std::thread::JoinHandle<(Result<mlc::Sequencer, String>, mlc::Cli)>;

/// Builds mlc-master's node on the sequencer its thread made.
fn build_mlc(
    spec: &NodeSpec,
    setup: MlcSetup,
    rt: &Runtime,
    stop: &StopFlag,
    domain: &str,
) -> Result<Built, FusedError> {
    let s = Spec { spec, domain };
    let (seq, c) = setup
        .join()
        .map_err(|_| s.failed("its set-up panicked".into()))?;
    s.same_domain(&c.rt.domain)?;
    s.named(mlc::PROCESS_NAME)?;
    let seq = seq.map_err(|what| s.failed(what))?;
    let node = mlc::node_from(&c, rt, stop.clone(), seq).map_err(|e| s.failed(words(e)))?;
    Ok(Built::Mlc(Box::new(node), Box::new(c)))
}

/// The times of a run, s.
struct Times {
    /// simulated
    sim_s: f64,
    /// wall clock, from the start of `run`
    wall_s: f64,
    /// wall clock from the start of `run` to the plant's loop (loading, building the nodes)
    setup_s: f64,
    /// wall clock of the plant's loop (tick 0 to the end)
    loop_s: f64,
    /// of the loop's wall clock: on a CPU, and waiting for one
    loop_sched: Option<(f64, f64)>,
}

/// This thread's time on a CPU and waiting for one (`/proc/thread-self/schedstat`), s.
fn sched_times() -> Option<(f64, f64)> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let mut it = text.split_whitespace().map(|v| v.parse::<u64>().ok());
    let on_cpu = it.next()??;
    let waiting = it.next()??;
    Some((on_cpu as f64 * 1e-9, waiting as f64 * 1e-9))
}

/// The report: how each node ended, the failures, simulated and wall time, and where the
/// wall time of the loop went (the nodes' cycles; the rest is the plant and the hand-offs).
fn write_report(
    file: &std::path::Path,
    outcome: &Outcome,
    times: &Times,
) -> Result<(), FusedError> {
    let Times {
        sim_s,
        wall_s,
        setup_s,
        loop_s,
        loop_sched,
    } = *times;
    use serde_json::json;
    let state = |s: NodeState| match s {
        NodeState::Running => "running",
        NodeState::Stopped => "stopped",
        NodeState::Failed => "failed",
    };
    let nodes: Vec<_> = outcome
        .nodes
        .iter()
        .map(|n| {
            json!({
                "name": n.name,
                "state": state(n.state),
                "cycles": n.summary.cycles,
                "safe": n.summary.safe.map(|(r, i)| json!({"reason": format!("{r:?}"), "input": i})),
                "busy_s": n.busy_ns as f64 * 1e-9,
            })
        })
        .collect();
    let failures: Vec<_> = outcome
        .failures
        .iter()
        .map(|(name, tick, error)| json!({"node": name, "tick": tick, "error": error}))
        .collect();
    let nodes_s: f64 = outcome.nodes.iter().map(|n| n.busy_ns as f64 * 1e-9).sum();
    let (cpu_s, waiting_s) = loop_sched.unwrap_or((f64::NAN, f64::NAN));
    let doc = json!({
        "end": format!("{:?}", outcome.end),
        "setup_s": setup_s,
        "loop_s": loop_s,
        "loop_on_cpu_s": cpu_s,
        "loop_waiting_for_cpu_s": waiting_s,
        "loop_real_time_factor_on_cpu": sim_s / cpu_s,
        "nodes_busy_s": nodes_s,
        "plant_and_rest_s": loop_s - nodes_s,
        "nodes": nodes,
        "failures": failures,
        "sim_s": sim_s,
        "wall_s": wall_s,
        "real_time_factor": sim_s / wall_s.max(1e-9),
    });
    let text = serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n";
    std::fs::write(file, text).map_err(|source| FusedError::Report {
        file: file.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_command_line_splits_into_nodes_at_each_node_flag() {
        let cli = Cli::parse(&strings(&[
            "--report",
            "r.json",
            "--node",
            "plant-sim",
            "/x/plant-sim",
            "--scene",
            "s.toml",
            "--node",
            "llc-arm",
            "llc-arm",
        ]))
        .unwrap();
        assert_eq!(cli.report, Some(PathBuf::from("r.json")));
        assert!(!cli.check);
        assert_eq!(cli.nodes.len(), 2);
        assert_eq!(cli.nodes[0].kind(), "plant-sim");
        assert_eq!(cli.nodes[0].args, ["--scene", "s.toml"]);
        assert_eq!(
            cli.nodes[0].argv().collect::<Vec<_>>(),
            ["plant-sim", "--scene", "s.toml"]
        );
        assert!(cli.nodes[1].args.is_empty());
    }

    #[test]
    fn a_plan_without_the_plant_first_or_with_an_unknown_binary_is_refused() {
        let bad = |a: &[&str]| Cli::parse(&strings(a)).unwrap_err().to_string();
        assert!(bad(&[]).contains("no --node"));
        assert!(bad(&["--node", "llc-arm", "llc-arm"]).contains("first node must be the plant"));
        assert!(
            bad(&["--node", "p", "plant-sim", "--node", "r", "dxl-emu"])
                .contains("cannot run in one process")
        );
        assert!(
            bad(&["--node", "p", "plant-sim", "--node", "p", "llc-arm"]).contains("given twice")
        );
        assert!(bad(&["--node", "p"]).contains("NAME and a BIN"));
        assert!(bad(&["--bogus"]).contains("unknown argument"));
    }
}
