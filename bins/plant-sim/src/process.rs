//! The `plant-sim` process around the [`Plant`]: command line, topics, both clock modes, the
//! actuator watchdogs, and the run summary `plant-sim.json` (docs/DESIGN.md, "Run
//! summaries and verdicts").
//!
//! Each tick k (the scene's `[sim] tick_hz`, 1 kHz; 10 integration steps of 0.1 ms each):
//! 1. publish `arm/joint_state`, `hw/finger/<i>/sensors` and `sim/truth`, stamped t_k;
//! 2. lockstep: [`LockstepMaster::step`] publishes `sim/clock` k and waits for the acks of
//!    the participants due at k (a missing ack within `--lockstep-timeout-ms` is a fault
//!    naming them); real-time: the loop runs on absolute deadlines ([`Process::run`]);
//! 3. read `arm/joint_vel_ref`, `hw/finger/<i>/motor_cmd` (stamped at or before t_k: the
//!    commands computed from the sensors of t_k) and `task/state` (only `grasp_closed`, as
//!    [`PlantInputs::open`]);
//! 4. integrate to t_(k+1) (lockstep), or to the wall-clock time (real-time: at most
//!    [`MAX_CATCHUP_TICKS`] per cycle; the rest is dropped and counted, so an overloaded
//!    machine slows the simulation down instead of spiralling).
//!
//! Watchdogs ([`CommandWatch`]): a command older than [`COMMAND_MAX_AGE_NS`], never received,
//! or with a NaN/Inf is not applied: the PUMA servo is commanded zero joint velocity and the
//! finger motors zero duty, as amplifiers with a watchdog would. plant-sim is the world: it
//! never goes SAFE; stale commands are counted and logged once per transition.
//!
//! End of a run (orderly: SIGINT/SIGTERM, `--duration` reached, every lockstep participant
//! gone): `<run-dir>/plant-sim.json` ([`RunSummary`]). When `task/state` reports the task
//! `Done` (or `Failed`) the simulation freezes at that tick (no more ticks, no more
//! integration) until the launcher stops it, so that the summary does not depend on how
//! fast the other processes are stopped: two lockstep runs give identical bytes.
//!
//! Frames: the scene's world frame (z up); with the thesis scene it is the arm base frame
//! (frame 0).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::Parser;
use handarm_model::HandArm;
use handarm_msgs::codes::TaskPhase;
use handarm_msgs::{
    ArmJointState, ArmJointVelRef, FingerSensors as FingerSensorsMsg, MotorCmd, Pose, SimTruth,
    TaskState, Twist,
};
use handarm_runtime::{
    Args, ClockMode, CycleStats, Finite, Flow, InputKind, LockstepMaster, Process, Publisher,
    Runtime, STATS_WINDOW, StopFlag, Subscriber, Tick, monotonic_ns,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Serialize;

use crate::{Plant, PlantError, PlantInputs, Scene};

/// Process name: `status/plant-sim`, logs.
pub const PROCESS_NAME: &str = "plant-sim";
/// Name of the run summary in `--run-dir`.
pub const SUMMARY_FILE: &str = "plant-sim.json";
/// Freshness bound of the commands, ns: a few producer periods (llc-arm 2 ms, vllc-finger
/// 1 ms), at least the 10 ms floor of the safety contract, with room for real-time jitter
/// on a loaded machine.
pub const COMMAND_MAX_AGE_NS: u64 = 20_000_000;
/// `--wait-for-commands`: the world starts after this long even if a command never came, ns.
pub const POWER_ON_TIMEOUT_NS: u64 = 30_000_000_000;
/// Real-time mode: at most this many ticks are integrated per cycle; time beyond is dropped.
pub const MAX_CATCHUP_TICKS: u64 = 5;

/// The `plant-sim` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "plant-sim",
    about = "The simulated PUMA 260 + DIST-Hand + object world (lockstep clock master)"
)]
pub struct Cli {
    /// The shared handarm arguments.
    #[command(flatten)]
    pub rt: Args,
    /// Robot URDF (arm + hand).
    #[arg(long)]
    pub robot_urdf: PathBuf,
    /// Robot tendon and motor TOML.
    #[arg(long)]
    pub robot_tendons: PathBuf,
    /// Scene TOML (initial state, object, table, support).
    #[arg(long)]
    pub scene: PathBuf,
    /// Folder for `plant-sim.json` (none: no summary file).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Stop by itself after this many simulated seconds (benches, tests).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Lockstep: number of participants to wait for before tick 0 (the full system: 4
    /// vllc-finger, 4 llc-finger, llc-arm, mlc-master).
    #[arg(long, default_value_t = 10)]
    pub participants: usize,
    /// Lockstep: names of the participants to wait for (replaces `--participants`).
    #[arg(long, value_delimiter = ',')]
    pub expect: Vec<String>,
    /// Lockstep: wall-clock time to wait for the registrations, ms.
    #[arg(long, default_value_t = 60_000)]
    pub register_timeout_ms: u64,
    /// Freshness bound of the commands (the actuators' watchdog), ms; default
    /// [`COMMAND_MAX_AGE_NS`]. Real-time runs on a loaded machine give it more room.
    #[arg(long)]
    pub command_max_age_ms: Option<f64>,
    /// Real time: hold the world still (publishing sensors) until every actuator command
    /// (arm and four fingers) has arrived once, as a robot's power and brakes come on only
    /// once its controllers run; starts anyway after [`POWER_ON_TIMEOUT_NS`], with a warning.
    /// Without it the world runs from the first tick (the fingers sag on unpowered motors
    /// until their controllers start).
    #[arg(long)]
    pub wait_for_commands: bool,
    /// Lockstep: spin up to this long for the participants' acks before sleeping, us
    /// ([`LockstepMaster::set_spin`]).
    #[arg(long, default_value_t = 0)]
    pub lockstep_spin_us: u64,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndReason {
    /// SIGINT/SIGTERM.
    Signal,
    /// `--duration` reached.
    Duration,
    /// Every lockstep participant said bye.
    ParticipantsLeft,
}

/// The checked configuration of a run: robot, scene, rates.
#[derive(Debug)]
pub struct Setup {
    /// the robot description
    pub model: HandArm,
    /// the scene
    pub scene: Scene,
    /// sensor / lockstep tick, Hz (the scene's `[sim] tick_hz`)
    pub tick_hz: u32,
    /// ticks to run (`--duration`), if bounded
    pub tick_limit: Option<u64>,
    /// freshness bound of the commands, ns (`--command-max-age-ms`)
    pub command_max_age_ns: u64,
    /// real time: the world waits for every actuator's first command (`--wait-for-commands`)
    pub wait_for_commands: bool,
}

impl Setup {
    /// Loads the robot and the scene and checks the rates against the command line.
    pub fn load(cli: &Cli) -> Result<Setup, PlantError> {
        let scene = Scene::load(&cli.scene)?;
        let tick_hz = scene.sim.tick_hz;
        let agree = |hz: f64| (hz - f64::from(tick_hz)).abs() <= 1e-9 * hz.abs();
        if cli.rt.clock == ClockMode::Lockstep && !agree(cli.rt.tick_rate) {
            return Err(PlantError::TickRate {
                scene: cli.scene.clone(),
                scene_hz: tick_hz,
                flag: "--tick-rate",
                given_hz: cli.rt.tick_rate,
            });
        }
        if let Some(rate) = cli.rt.rate
            && !agree(rate)
        {
            return Err(PlantError::TickRate {
                scene: cli.scene.clone(),
                scene_hz: tick_hz,
                flag: "--rate",
                given_hz: rate,
            });
        }
        let tick_limit = match cli.duration {
            None => None,
            Some(d) if d.is_finite() && d > 0.0 => Some((d * f64::from(tick_hz)).round() as u64),
            Some(d) => {
                return Err(PlantError::Argument {
                    flag: "--duration",
                    value: d.to_string(),
                    reason: "must be a finite number of seconds > 0",
                });
            }
        };
        let command_max_age_ns = match cli.command_max_age_ms {
            None => COMMAND_MAX_AGE_NS,
            Some(ms) if ms.is_finite() && ms > 0.0 => (ms * 1e6).round() as u64,
            Some(ms) => {
                return Err(PlantError::Argument {
                    flag: "--command-max-age-ms",
                    value: ms.to_string(),
                    reason: "not a positive number of milliseconds",
                });
            }
        };
        let model = HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?;
        Ok(Setup {
            model,
            scene,
            tick_hz,
            tick_limit,
            command_max_age_ns,
            wait_for_commands: cli.wait_for_commands,
        })
    }
}

/// Freshness and validity of one command input. The verdict of each tick decides whether
/// the command is applied; transitions are logged once, bad ticks counted.
#[derive(Debug, Clone)]
pub struct CommandWatch {
    name: String,
    max_age_ns: u64,
    bad: bool,
    bad_ticks: u64,
    non_finite: u64,
    last_non_finite_seq: Option<u64>,
    transitions: u64,
    seen: bool,
}

/// What a [`CommandWatch`] made of a tick's sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// fresh and finite: applied
    Fresh,
    /// never received
    Missing,
    /// older than the freshness bound
    Stale,
    /// a NaN or infinite value
    NonFinite,
}

impl CommandWatch {
    /// A watch for the input `name` with freshness bound `max_age_ns`.
    pub fn new(name: impl Into<String>, max_age_ns: u64) -> Self {
        Self {
            name: name.into(),
            max_age_ns,
            bad: false,
            bad_ticks: 0,
            non_finite: 0,
            last_non_finite_seq: None,
            transitions: 0,
            seen: false,
        }
    }

    /// Whether a sample was ever received.
    pub fn seen(&self) -> bool {
        self.seen
    }

    /// Judges the sample used at `now_ns`: `(seq, stamp_ns, finite)` of the newest usable
    /// sample, or `None` if none was ever received.
    pub fn check(&mut self, sample: Option<(u64, u64, bool)>, now_ns: u64) -> Verdict {
        self.seen |= sample.is_some();
        let verdict = match sample {
            None => Verdict::Missing,
            Some((_, stamp, _)) if now_ns.saturating_sub(stamp) > self.max_age_ns => Verdict::Stale,
            Some((_, _, false)) => Verdict::NonFinite,
            Some(_) => Verdict::Fresh,
        };
        if verdict == Verdict::NonFinite {
            let seq = sample.map(|s| s.0);
            if self.last_non_finite_seq != seq {
                self.last_non_finite_seq = seq;
                self.non_finite += 1;
            }
        }
        let bad = verdict != Verdict::Fresh;
        if bad {
            self.bad_ticks += 1;
        }
        if bad != self.bad {
            self.bad = bad;
            self.transitions += 1;
            if bad {
                tracing::warn!(input = %self.name, ?verdict, now_ns,
                    "command not applied: zero command (watchdog)");
            } else {
                tracing::info!(input = %self.name, now_ns, "command fresh again");
            }
        }
        verdict
    }

    /// Ticks whose command was not applied (missing, stale or non-finite).
    pub fn bad_ticks(&self) -> u64 {
        self.bad_ticks
    }

    /// Distinct samples with a NaN or infinite value.
    pub fn non_finite(&self) -> u64 {
        self.non_finite
    }

    /// Fresh <-> not-applied transitions.
    pub fn transitions(&self) -> u64 {
        self.transitions
    }

    /// The input's name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// A pose as written in `plant-sim.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseJson {
    /// position, world, m
    pub position: [f64; 3],
    /// unit quaternion [x, y, z, w], body to world
    pub orientation: [f64; 4],
}

impl From<&Isometry3<f64>> for PoseJson {
    fn from(p: &Isometry3<f64>) -> Self {
        let q = p.rotation.quaternion();
        Self {
            position: p.translation.vector.into(),
            orientation: [q.i, q.j, q.k, q.w],
        }
    }
}

/// `plant-sim.json` (docs/DESIGN.md, "Run summaries and verdicts"): simulated-time,
/// deterministic quantities only.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// simulated time at the end, s
    pub sim_time_s: f64,
    /// ticks integrated
    pub ticks: u64,
    /// object pose at the end, world
    pub final_object_pose: PoseJson,
    /// the object resting centred on the support block ([`support_target`])
    pub support_target: PoseJson,
    /// distance of the final object position from the target, m
    pub final_pos_err_m: f64,
    /// rotation angle between the final object orientation and the target, rad
    pub final_rot_err_rad: f64,
    /// per finger, least T1-T4 tension over every integration step of the run, N
    pub min_tension_t1_t4_n: [f64; 4],
    /// least friction-cone margin over every active fingertip contact and step, rad
    /// (`null` if no contact was ever active)
    pub min_friction_margin_rad: Option<f64>,
    /// slip events per finger
    pub slip_events: [u64; 4],
    /// max over steps and arm joints of |qdot| / URDF velocity limit
    pub max_arm_qdot_ratio: f64,
}

/// Where the task should leave the object: resting centred on the top face of the support
/// block, its initial orientation (scene `object.rpy`) turned by the support's yaw.
pub fn support_target(scene: &Scene) -> Isometry3<f64> {
    let s = &scene.support;
    let o = &scene.object;
    let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, s.yaw);
    let rest = UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]);
    let z = s.position[2] + 0.5 * s.size[2] + 0.5 * o.size[2];
    Isometry3::from_parts(
        Translation3::new(s.position[0], s.position[1], z),
        yaw * rest,
    )
}

/// The run-long extremes the summary reports, updated after every integration step.
#[derive(Debug, Clone)]
pub struct RunRecord {
    velocity_limit: [f64; 6],
    min_tension: [f64; 4],
    min_margin: Option<f64>,
    max_qdot_ratio: f64,
}

impl RunRecord {
    /// A record for an arm with these joint velocity limits, rad/s.
    pub fn new(velocity_limit: [f64; 6]) -> Self {
        Self {
            velocity_limit,
            min_tension: [f64::INFINITY; 4],
            min_margin: None,
            max_qdot_ratio: 0.0,
        }
    }

    /// Takes in the plant's current state.
    pub fn observe(&mut self, plant: &Plant) {
        for i in 0..4 {
            let t = plant.tendon_tensions(i);
            for f in &t[..4] {
                self.min_tension[i] = self.min_tension[i].min(*f);
            }
        }
        let (_, qd) = plant.arm_state();
        for j in 0..6 {
            self.max_qdot_ratio = self
                .max_qdot_ratio
                .max(qd[j].abs() / self.velocity_limit[j]);
        }
        for c in plant.contacts().iter().filter(|c| c.active) {
            self.min_margin = Some(self.min_margin.map_or(c.margin, |m| m.min(c.margin)));
        }
    }

    /// The summary of the run so far, with the plant's final state.
    pub fn summary(&self, plant: &Plant, ticks: u64, target: &Isometry3<f64>) -> RunSummary {
        let pose = plant.object().pose();
        let slips = plant.truth().contacts.map(|c| c.slips);
        RunSummary {
            sim_time_s: plant.time(),
            ticks,
            final_object_pose: PoseJson::from(&pose),
            support_target: PoseJson::from(target),
            final_pos_err_m: (pose.translation.vector - target.translation.vector).norm(),
            final_rot_err_rad: pose.rotation.angle_to(&target.rotation),
            min_tension_t1_t4_n: self.min_tension,
            min_friction_margin_rad: self.min_margin,
            slip_events: slips,
            max_arm_qdot_ratio: self.max_qdot_ratio,
        }
    }
}

/// Writes `summary` as `<dir>/plant-sim.json` (pretty serde_json, trailing newline).
pub fn write_summary(dir: &Path, summary: &RunSummary) -> Result<PathBuf, PlantError> {
    let path = dir.join(SUMMARY_FILE);
    let mut text = serde_json::to_string_pretty(summary).map_err(|e| PlantError::SummaryWrite {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    text.push('\n');
    std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(&path, text))
        .map_err(|source| PlantError::SummaryWrite {
            path: path.clone(),
            source,
        })?;
    Ok(path)
}

/// The plant with its ports, watchdogs and record: one tick's publish / read / advance.
pub struct Shell {
    plant: Plant,
    steps_per_tick: u32,
    ticks: u64,
    inputs: PlantInputs,
    record: RunRecord,
    target: Isometry3<f64>,
    arm_watch: CommandWatch,
    finger_watch: Vec<CommandWatch>,
    task_over: Option<u32>,
    joint_state: Publisher<ArmJointState>,
    sensors: Vec<Publisher<FingerSensorsMsg>>,
    truth: Publisher<SimTruth>,
    arm_cmd: Subscriber<ArmJointVelRef>,
    motor_cmd: Vec<Subscriber<MotorCmd>>,
    task: Subscriber<TaskState>,
}

impl std::fmt::Debug for Shell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shell")
            .field("ticks", &self.ticks)
            .field("plant", &self.plant)
            .finish_non_exhaustive()
    }
}

fn finite(a: &[f64]) -> bool {
    a.iter().all(|x| x.is_finite())
}

impl Shell {
    /// Builds the plant of `setup` and opens its ports on `rt`.
    pub fn new(setup: &Setup, rt: &Runtime) -> Result<Shell, PlantError> {
        let plant = Plant::new(&setup.model, &setup.scene)?;
        let names = rt.names().clone();
        let limits = setup.model.arm.limits();
        let record = RunRecord::new(std::array::from_fn(|j| limits[j].velocity));
        let mut sensors = Vec::with_capacity(4);
        let mut motor_cmd = Vec::with_capacity(4);
        for i in 0..4 {
            sensors.push(rt.publisher::<FingerSensorsMsg>(&names.hw_finger_sensors(i))?);
            motor_cmd
                .push(rt.subscriber::<MotorCmd>(&names.hw_finger_motor_cmd(i), InputKind::Sensor)?);
        }
        let mut shell = Shell {
            steps_per_tick: setup.scene.steps_per_tick(),
            ticks: 0,
            inputs: PlantInputs::default(),
            record,
            target: support_target(&setup.scene),
            arm_watch: CommandWatch::new(names.arm_joint_vel_ref(), setup.command_max_age_ns),
            finger_watch: (0..4)
                .map(|i| CommandWatch::new(names.hw_finger_motor_cmd(i), setup.command_max_age_ns))
                .collect(),
            task_over: None,
            joint_state: rt.publisher::<ArmJointState>(&names.arm_joint_state())?,
            sensors,
            truth: rt.publisher::<SimTruth>(&names.sim_truth())?,
            arm_cmd: rt
                .subscriber::<ArmJointVelRef>(&names.arm_joint_vel_ref(), InputKind::Sensor)?,
            motor_cmd,
            task: rt.subscriber::<TaskState>(&names.task_state(), InputKind::Sensor)?,
            plant,
        };
        shell.record.observe(&shell.plant);
        Ok(shell)
    }

    /// Publishes `arm/joint_state`, `hw/finger/<i>/sensors`, `sim/truth` stamped `stamp_ns`.
    pub fn publish(&mut self, stamp_ns: u64) -> Result<(), PlantError> {
        let (q, q_dot) = self.plant.arm_state();
        self.joint_state.publish(
            stamp_ns,
            ArmJointState {
                q,
                q_dot,
                ..Default::default()
            },
        )?;
        for (i, port) in self.sensors.iter_mut().enumerate() {
            let s = self.plant.finger_sensors(i);
            port.publish(
                stamp_ns,
                FingerSensorsMsg {
                    finger: i as u32,
                    joint_angles: s.joint_angles,
                    motor_angles: s.motor_angles,
                    motor_velocities: s.motor_velocities,
                    ..Default::default()
                },
            )?;
        }
        let t = self.plant.truth();
        let mut truth = SimTruth {
            object_pose: Pose {
                position: t.object_position,
                orientation: t.object_orientation,
            },
            object_twist: Twist {
                linear: t.object_velocity,
                angular: t.object_angular_velocity,
            },
            ..Default::default()
        };
        for (i, c) in t.contacts.iter().enumerate() {
            if c.active {
                truth.contact_force[i] = c.force;
                truth.friction_margin[i] = c.margin;
                truth.contact_active[i] = 1;
            }
            truth.slip_count[i] = c.slips.min(u64::from(u32::MAX)) as u32;
        }
        self.truth.publish(stamp_ns, truth)?;
        Ok(())
    }

    /// Whether every actuator command (arm, four fingers) has arrived at least once.
    pub fn all_commands_seen(&self) -> bool {
        self.arm_watch.seen() && self.finger_watch.iter().all(CommandWatch::seen)
    }

    /// Reads the commands usable at `tick` (stamped at or before t_k in lockstep, the newest
    /// in real time) into the plant inputs; stale, missing or non-finite ones become zero.
    pub fn read_commands(&mut self, tick: &Tick) -> Result<(), PlantError> {
        let now = tick.t_ns;
        let arm = self.arm_cmd.read(tick)?.copied();
        let v = self.arm_watch.check(
            arm.map(|c| (c.header.seq, c.header.stamp_ns, c.is_finite())),
            now,
        );
        self.inputs.arm_qd_ref = match (v, arm) {
            (Verdict::Fresh, Some(c)) => c.q_dot_ref,
            _ => [0.0; 6],
        };
        for i in 0..4 {
            let cmd = self.motor_cmd[i].read(tick)?.copied();
            let v = self.finger_watch[i].check(
                cmd.map(|c| (c.header.seq, c.header.stamp_ns, finite(&c.voltage))),
                now,
            );
            // The `voltage` field carries the duty (fraction of the supply voltage) the
            // vllc-finger PID computes, which is what the plant's motor model takes.
            self.inputs.motor_cmd[i] = match (v, cmd) {
                (Verdict::Fresh, Some(c)) => c.voltage,
                _ => [0.0; 5],
            };
        }
        if let Some(t) = self.task.read(tick)?.copied() {
            for i in 0..4 {
                self.inputs.open[i] = t.grasp_closed[i] == 0;
            }
            let over = [TaskPhase::Done.code(), TaskPhase::Failed.code()];
            if self.task_over.is_none() && over.contains(&t.phase_kind) {
                tracing::info!(
                    tick = tick.k,
                    phase_kind = t.phase_kind,
                    "task over: the simulation holds at this tick"
                );
                self.task_over = Some(t.phase_kind);
            }
        }
        Ok(())
    }

    /// The state-only half of the next step ([`Plant::prepare_step`]), which needs no
    /// commands: in lockstep it overlaps the controllers' cycle.
    pub fn prepare(&mut self) -> Result<(), PlantError> {
        self.plant.prepare_step()
    }

    /// Integrates one tick (`steps_per_tick` steps) under the current inputs, recording the
    /// run's extremes after every step, then samples the sensors.
    pub fn advance(&mut self) -> Result<(), PlantError> {
        for _ in 0..self.steps_per_tick {
            self.plant.step(&self.inputs)?;
            self.record.observe(&self.plant);
        }
        self.plant.sample_sensors();
        self.ticks += 1;
        Ok(())
    }

    /// Ticks integrated so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The inputs the next tick is integrated under.
    pub fn inputs(&self) -> &PlantInputs {
        &self.inputs
    }

    /// Whether `task/state` reported the task over (`Done` or `Failed`).
    pub fn task_over(&self) -> bool {
        self.task_over.is_some()
    }

    /// The run summary at the current state.
    pub fn summary(&self) -> RunSummary {
        self.record.summary(&self.plant, self.ticks, &self.target)
    }

    /// The watchdogs: arm first, then fingers 0-3.
    pub fn watches(&self) -> impl Iterator<Item = &CommandWatch> {
        std::iter::once(&self.arm_watch).chain(self.finger_watch.iter())
    }
}

/// Waits for the expected lockstep participants (names, or a count) before tick 0.
fn wait_registration(
    master: &mut LockstepMaster,
    cli: &Cli,
    stop: &StopFlag,
) -> Result<(), PlantError> {
    let timeout = Duration::from_millis(cli.register_timeout_ms);
    if !cli.expect.is_empty() {
        let names: Vec<&str> = cli.expect.iter().map(String::as_str).collect();
        return master.wait_for(&names, timeout, stop).map_err(Into::into);
    }
    let start = Instant::now();
    loop {
        master.wait_for(&[], timeout, stop)?;
        let have = master.participants();
        if have.len() >= cli.participants || stop.is_set() {
            tracing::info!(participants = ?have, "lockstep participants registered");
            return Ok(());
        }
        if start.elapsed() > timeout {
            return Err(PlantError::Registration {
                expected: cli.participants,
                registered: have.len(),
                names: have,
                missing: Vec::new(),
                timeout_ms: cli.register_timeout_ms,
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn run_lockstep(
    cli: &Cli,
    setup: &Setup,
    p: &mut Process,
    shell: &mut Shell,
) -> Result<EndReason, PlantError> {
    let stop = p.stop_flag().clone();
    let tick_ns = (1e9 / f64::from(setup.tick_hz)).round() as u64;
    let mut master = LockstepMaster::new(p.runtime(), tick_ns, cli.rt.lockstep_timeout())?;
    master.set_spin(Duration::from_micros(cli.lockstep_spin_us));
    wait_registration(&mut master, cli, &stop)?;
    let had_participants = !master.participants().is_empty();
    let mut stats = CycleStats::new(STATS_WINDOW);
    let wall = Instant::now();
    let end = loop {
        if stop.is_set() {
            break EndReason::Signal;
        }
        if setup.tick_limit.is_some_and(|n| shell.ticks() >= n) {
            break EndReason::Duration;
        }
        if shell.task_over() {
            // Hold the clock; keep draining the acks so byes are seen.
            master.wait_for(&[], cli.rt.lockstep_timeout(), &stop)?;
            if had_participants && master.participant_count() == 0 {
                break EndReason::ParticipantsLeft;
            }
            std::thread::sleep(Duration::from_millis(10));
            continue;
        }
        let tick = master.tick();
        // compute = publishing + reading + integrating, not the wait for the acks
        let started = monotonic_ns();
        shell.publish(tick.t_ns)?;
        let published = monotonic_ns();
        // the state-only half of the tick's first step runs while the controllers compute
        let (_, prepared) = master.step_with(|| {
            let t0 = monotonic_ns();
            shell.prepare().map(|()| monotonic_ns() - t0)
        })?;
        let prepared = prepared?;
        let acked = monotonic_ns();
        // byes that came with or after the acks of tick k
        master.poll()?;
        if had_participants && master.participant_count() == 0 {
            // Everyone left. Tick k counts only if the last leaver served it.
            if master.last_bye_tick().is_some_and(|last| last >= tick.k) {
                shell.read_commands(&tick)?;
                shell.advance()?;
            }
            break EndReason::ParticipantsLeft;
        }
        shell.read_commands(&tick)?;
        shell.advance()?;
        stats
            .compute
            .record(published - started + prepared + (monotonic_ns() - acked));
        stats.cycles += 1;
        p.supervise(&tick, &mut stats, tick_ns)?;
    };
    let secs = wall.elapsed().as_secs_f64();
    let sim = shell.plant().time();
    tracing::info!(
        ticks = shell.ticks(),
        sim_s = sim,
        wall_s = secs,
        rtf = sim / secs.max(1e-9),
        ?end,
        "lockstep run ended"
    );
    Ok(end)
}

fn run_realtime(
    setup: &Setup,
    p: &mut Process,
    shell: &mut Shell,
) -> Result<EndReason, PlantError> {
    let tick_ns = (1e9 / f64::from(setup.tick_hz)).round() as u64;
    let mut t0: Option<u64> = None;
    let mut dropped: u64 = 0;
    let mut failure: Option<PlantError> = None;
    let mut reached = false;
    let mut first_ns: Option<u64> = None;
    p.run(f64::from(setup.tick_hz), |tick, _health| {
        let first = *first_ns.get_or_insert(tick.t_ns);
        let step = (|| {
            shell.read_commands(tick)?;
            if t0.is_none() {
                let all = shell.all_commands_seen();
                let waited = tick.t_ns.saturating_sub(first);
                if !setup.wait_for_commands || all || waited > POWER_ON_TIMEOUT_NS {
                    if setup.wait_for_commands {
                        if all {
                            tracing::info!(
                                waited_ms = waited / 1_000_000,
                                "every actuator commanded: the world starts"
                            );
                        } else {
                            tracing::warn!(
                                waited_ms = waited / 1_000_000,
                                "not every actuator commanded: the world starts anyway"
                            );
                        }
                    }
                    t0 = Some(tick.t_ns);
                }
            }
            if let Some(start) = t0
                && !shell.task_over()
            {
                let due = (tick.t_ns - start) / tick_ns;
                let behind = due.saturating_sub(shell.ticks() + dropped);
                let mut n = behind.min(MAX_CATCHUP_TICKS);
                if let Some(limit) = setup.tick_limit {
                    n = n.min(limit.saturating_sub(shell.ticks()));
                }
                if behind > MAX_CATCHUP_TICKS {
                    dropped += behind - MAX_CATCHUP_TICKS;
                    tracing::debug!(dropped, "behind wall-clock time: simulated time dropped");
                }
                for _ in 0..n {
                    shell.advance()?;
                }
            }
            shell.publish(tick.t_ns)
        })();
        if let Err(e) = step {
            failure = Some(e);
            return Ok(Flow::Stop);
        }
        reached = setup.tick_limit.is_some_and(|n| shell.ticks() >= n);
        Ok(if reached { Flow::Stop } else { Flow::Continue })
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    if dropped > 0 {
        tracing::warn!(
            dropped_ticks = dropped,
            "simulation fell behind wall-clock time"
        );
    }
    Ok(if reached {
        EndReason::Duration
    } else {
        EndReason::Signal
    })
}

/// Runs the `plant-sim` process until an orderly stop; writes `plant-sim.json` into
/// `--run-dir`. A lockstep fault (a participant not acking in time) is an error naming it.
pub fn run(cli: &Cli) -> Result<EndReason, PlantError> {
    let setup = Setup::load(cli)?;
    handarm_runtime::init_tracing(cli.rt.log_format)?;
    let mut p = Process::new(PROCESS_NAME, &cli.rt)?;
    let mut shell = Shell::new(&setup, p.runtime())?;
    let end = match cli.rt.clock {
        ClockMode::Lockstep => run_lockstep(cli, &setup, &mut p, &mut shell)?,
        ClockMode::Realtime => run_realtime(&setup, &mut p, &mut shell)?,
    };
    for w in shell.watches() {
        if w.bad_ticks() > 0 {
            tracing::info!(
                input = w.name(),
                ticks_not_applied = w.bad_ticks(),
                non_finite = w.non_finite(),
                transitions = w.transitions(),
                "command watchdog"
            );
        }
    }
    if let Some(dir) = &cli.run_dir {
        let path = write_summary(dir, &shell.summary())?;
        tracing::info!(path = %path.display(), "run summary written");
    }
    Ok(end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watch_judges_missing_stale_nan_and_counts() {
        let mut w = CommandWatch::new("arm", 10);
        assert_eq!(w.check(None, 0), Verdict::Missing);
        assert_eq!(w.check(Some((0, 5, true)), 12), Verdict::Fresh);
        assert_eq!(w.check(Some((0, 5, true)), 15), Verdict::Fresh);
        assert_eq!(w.check(Some((0, 5, true)), 16), Verdict::Stale);
        assert_eq!(w.check(Some((1, 16, false)), 16), Verdict::NonFinite);
        assert_eq!(w.check(Some((1, 16, false)), 17), Verdict::NonFinite);
        assert_eq!(w.check(Some((2, 18, true)), 18), Verdict::Fresh);
        assert_eq!(w.bad_ticks(), 4);
        assert_eq!(w.non_finite(), 1, "one bad sample, seen twice");
        // missing -> fresh -> stale (and NaN) -> fresh
        assert_eq!(w.transitions(), 4);
    }

    #[test]
    fn support_target_rests_on_the_block_top() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
        let mut scene = Scene::load(&path).unwrap();
        scene.support.yaw = 0.5;
        let t = support_target(&scene);
        let s = &scene.support;
        assert_eq!(t.translation.x, s.position[0]);
        assert_eq!(t.translation.y, s.position[1]);
        let bottom = t.translation.z - 0.5 * scene.object.size[2];
        assert!((bottom - (s.position[2] + 0.5 * s.size[2])).abs() < 1e-15);
        assert!((t.rotation.angle() - 0.5).abs() < 1e-12);
        assert!((t.rotation.axis().unwrap().z - 1.0).abs() < 1e-12);
    }

    #[test]
    fn record_tracks_extremes_and_summary_measures_against_target() {
        let model = HandArm::load_shipped().unwrap();
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
        let scene = Scene::load(&path).unwrap();
        let mut plant = Plant::new(&model, &scene).unwrap();
        let limits = model.arm.limits();
        let vmax: [f64; 6] = std::array::from_fn(|j| limits[j].velocity);
        let mut rec = RunRecord::new(vmax);
        rec.observe(&plant);
        let t0 = plant.tendon_tensions(2);
        let inputs = PlantInputs {
            arm_qd_ref: [0.3, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let mut want_ratio: f64 = 0.0;
        let mut want_t: f64 = t0[..4].iter().copied().fold(f64::INFINITY, f64::min);
        for _ in 0..200 {
            plant.step(&inputs).unwrap();
            rec.observe(&plant);
            want_ratio = want_ratio.max(plant.arm_state().1[0].abs() / vmax[0]);
            let t = plant.tendon_tensions(2);
            want_t = t[..4].iter().copied().fold(want_t, f64::min);
        }
        assert!(want_ratio > 0.0);
        let target = support_target(&scene);
        let s = rec.summary(&plant, 20, &target);
        assert_eq!(s.ticks, 20);
        assert_eq!(s.sim_time_s, plant.time());
        assert!(s.max_arm_qdot_ratio >= want_ratio - 1e-15);
        assert_eq!(s.min_tension_t1_t4_n[2], want_t);
        let obj = plant.object().pose();
        let d = (obj.translation.vector - target.translation.vector).norm();
        assert_eq!(s.final_pos_err_m, d);
        assert!(
            s.final_pos_err_m > 0.1,
            "the box starts on the table, not the support"
        );
        assert_eq!(
            s.min_friction_margin_rad, None,
            "no fingertip contact in 20 ms"
        );
        let json = serde_json::to_value(&s).unwrap();
        for key in [
            "sim_time_s",
            "ticks",
            "final_object_pose",
            "support_target",
            "final_pos_err_m",
            "final_rot_err_rad",
            "min_tension_t1_t4_n",
            "min_friction_margin_rad",
            "slip_events",
            "max_arm_qdot_ratio",
        ] {
            assert!(json.get(key).is_some(), "summary lacks {key}");
        }
        assert_eq!(json.as_object().unwrap().len(), 10);
    }

    #[test]
    fn rates_must_agree_with_the_scene() {
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
        let base = |extra: &[&str]| {
            let mut a = vec!["plant-sim", "--robot-urdf"];
            let urdf = handarm_model::shipped_urdf().display().to_string();
            let toml = handarm_model::shipped_toml().display().to_string();
            let scene = scene.display().to_string();
            let mut owned: Vec<String> = a.drain(..).map(String::from).collect();
            owned.extend([
                urdf,
                "--robot-tendons".into(),
                toml,
                "--scene".into(),
                scene,
            ]);
            owned.extend(extra.iter().map(|s| s.to_string()));
            Cli::parse_from(owned)
        };
        let err = Setup::load(&base(&["--clock", "lockstep"])).unwrap_err();
        assert!(
            matches!(
                err,
                PlantError::TickRate {
                    flag: "--tick-rate",
                    scene_hz: 1000,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("thesis.toml"), "{err}");
        let ok = Setup::load(&base(&["--clock", "lockstep", "--tick-rate", "1000"])).unwrap();
        assert_eq!(ok.tick_hz, 1000);
        assert_eq!(ok.tick_limit, None);
        let err = Setup::load(&base(&["--rate", "500"])).unwrap_err();
        assert!(
            matches!(err, PlantError::TickRate { flag: "--rate", .. }),
            "{err}"
        );
        let d = Setup::load(&base(&["--duration", "0.25"])).unwrap();
        assert_eq!(d.tick_limit, Some(250));
        let err = Setup::load(&base(&["--duration=-1"])).unwrap_err();
        assert!(
            matches!(
                err,
                PlantError::Argument {
                    flag: "--duration",
                    ..
                }
            ),
            "{err}"
        );
    }
}
