//! The vllc-finger process: command line, wiring of topics, the 1 kHz cycle.
//!
//! Per cycle (both clock modes, [`Process::run`]): read `hw/finger/<i>/sensors` (through the
//! hardware stack: [`SimFinger`] inside [`crate::Checked`] inside [`crate::Saturating`]) and
//! `finger/<i>/joint_vel_ref` (a peer input with freshness bound and start-up grace), run
//! [`run_cycle`], which writes `hw/finger/<i>/motor_cmd`, then publish
//! `finger/<i>/joint_state` and `finger/<i>/tendon_state`, all stamped with the cycle's tick.
//! The runtime publishes `status/vllc-finger-<i>` (SAFE reason, stale inputs, clamp count)
//! and obeys `system/estop`.

use std::path::PathBuf;

use handarm_control::vllc::ServoVelocityLoop;
use handarm_dynamixel::BusConfig;
use handarm_model::{FingerTendons, HandArm};
use handarm_msgs::{FINGERS, FingerJointState, FingerJointVelRef, Header, TendonState};
use handarm_runtime::{
    Args, ClockMode, Flow, Health, Input, InputKind, Process, Publisher, RunSummary, Runtime,
    RuntimeError, Tick, init_tracing,
};

use crate::cycle::{FingerVllc, Guarded, guard, run_cycle};
use crate::dynamixel::{DxlFinger, EffortScale, TorqueDemand};
use crate::hardware::{FingerHardware, REF_INPUT};
use crate::joint_sensors::WithJointSensors;
use crate::sim::SimFinger;
use crate::{Backend, Config, JointSensors, SafetyConfig, VllcError};

/// Default cycle rate, Hz (docs/DESIGN.md).
pub const DEFAULT_RATE_HZ: f64 = 1000.0;

/// The command line of `vllc-finger`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "vllc-finger",
    about = "VLLC (4.60)-(4.84) of one DIST-Hand finger"
)]
pub struct Cli {
    /// Shared runtime arguments (domain, clock, rate, ...).
    #[command(flatten)]
    pub rt: Args,
    /// Finger index 0-3 (0 = thumb).
    #[arg(long)]
    pub finger: usize,
    /// The robot's URDF.
    #[arg(long)]
    pub robot_urdf: PathBuf,
    /// The robot's tendon and motor TOML.
    #[arg(long)]
    pub robot_tendons: PathBuf,
    /// VLLC gains and safety bounds (TOML); the documented defaults when absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Dynamixel backend: the serial port (overrides the bus file's `port`).
    #[arg(long)]
    pub port: Option<PathBuf>,
    /// Dynamixel backend: write bus timing and fault counts as JSON here on exit.
    #[arg(long)]
    pub bus_stats: Option<PathBuf>,
}

/// The process name of finger `i`: `vllc-finger-<i>` (status topic, lockstep name, logs).
pub fn process_name(finger: usize) -> String {
    format!("vllc-finger-{finger}")
}

fn secs_to_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

fn to_runtime(e: VllcError, cycle: u64) -> RuntimeError {
    match e {
        VllcError::Runtime(e) => e,
        other => RuntimeError::Cycle {
            cycle,
            what: other.to_string(),
        },
    }
}

/// Loads everything, then runs the finger's VLLC on the backend of the config's
/// `[hardware]` section (the simulated finger, [`SimFinger`], by default; a Dynamixel bus,
/// [`DxlFinger`]) until a signal, the end of lockstep, or a fatal error.
///
/// With `--check` it only loads and validates the inputs ([`check`]) and returns an empty
/// summary.
pub fn run(cli: &Cli) -> Result<RunSummary, VllcError> {
    let config = Config::load_or_default(cli.config.as_deref())?;
    if cli.rt.check {
        check(cli, &config)?;
        handarm_runtime::eprintln_quiet!("{}: inputs valid", process_name(cli.finger));
        return Ok(RunSummary {
            cycles: 0,
            overruns: 0,
            safe: None,
        });
    }
    match config.hardware.backend {
        Backend::Sim => run_with(cli, |rt, finger, safety| {
            SimFinger::new(
                rt,
                finger,
                secs_to_ns(safety.sensor_max_age_s),
                secs_to_ns(safety.startup_grace_s),
            )
        }),
        Backend::Dynamixel => {
            let bus = dynamixel_bus(cli, &config)?;
            let loaded = loaded_estimate(cli, &config, &bus)?;
            let demand = torque_demand(cli, &config)?;
            let exit_after = config.hardware.exit_after_fault_s;
            let stats = cli.bus_stats.clone();
            let bus_file = config.hardware.bus.clone();
            let open = move |finger, safety: &SafetyConfig| {
                Ok::<_, VllcError>(
                    DxlFinger::open_file(
                        finger,
                        &bus,
                        bus_file.as_deref(),
                        cli.port.as_deref(),
                        exit_after,
                        Some(&demand),
                    )?
                    .with_hold(safety.sensor_max_age_s)
                    .with_stats_file(stats),
                )
            };
            match config.hardware.joint_sensors {
                JointSensors::None => run_with(cli, move |_rt, finger, safety| {
                    let hw = open(finger, safety)?;
                    match loaded {
                        Some((scale, noise, servo)) => {
                            hw.with_effort(scale).with_observer(noise, Some(servo))
                        }
                        None => Ok(hw),
                    }
                }),
                JointSensors::Hall => run_with(cli, |rt, finger, safety| {
                    WithJointSensors::new(
                        open(finger, safety)?,
                        rt,
                        finger,
                        secs_to_ns(safety.sensor_max_age_s),
                        secs_to_ns(safety.startup_grace_s),
                    )
                }),
            }
        }
    }
}

/// The bus file of the Dynamixel backend, loaded and validated; the bus runs in real time
/// only.
fn dynamixel_bus(cli: &Cli, config: &Config) -> Result<BusConfig, VllcError> {
    if cli.rt.clock != ClockMode::Realtime {
        return Err(VllcError::Hardware {
            finger: cli.finger,
            backend: "dynamixel",
            what: "a servo bus runs in real time only (--clock realtime)".into(),
        });
    }
    let bus_file = config.hardware.bus.clone().unwrap_or_default();
    BusConfig::load(&bus_file).map_err(|e| VllcError::Hardware {
        finger: cli.finger,
        backend: "dynamixel",
        what: format!(
            "{e}: {}",
            std::error::Error::source(&e)
                .map(|s| s.to_string())
                .unwrap_or_default()
        ),
    })
}

/// The scale of the servos' effort register for the loaded joint estimate (4.68), the
/// observer's acceleration noise and the servos' velocity loop, when the config uses the
/// estimate ([`Config::loaded_estimate`]): `[hardware.loaded_estimate]` against the bus
/// file's servo model (which of its scales the model needs); the loop is the VLLC's motor
/// velocity PID (`[law.pid]`, which the emulated servo runs) on the robot description's
/// motor line.
fn loaded_estimate(
    cli: &Cli,
    config: &Config,
    bus: &BusConfig,
) -> Result<Option<(EffortScale, f64, ServoVelocityLoop)>, VllcError> {
    let origin = cli
        .config
        .as_ref()
        .map_or_else(|| "defaults".to_owned(), |p| p.display().to_string());
    config
        .loaded_estimate()
        .map(|e| {
            let motor = HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?.motor;
            let pid = &config.law.pid;
            Ok((
                EffortScale::new(bus.model, e, &origin)?,
                e.motor_acceleration_noise,
                ServoVelocityLoop {
                    kff: pid.kff,
                    kp: pid.kp,
                    ki: pid.ki,
                    stall_torque: motor.stall_torque,
                    no_load_speed: motor.no_load_speed,
                },
            ))
        })
        .transpose()
}

/// What finger `cli.finger`'s VLLC may command of its motors under `config`, on the robot
/// of `cli` (its motor and tendon map), for the servo bus's start-up torque check.
fn torque_demand(cli: &Cli, config: &Config) -> Result<TorqueDemand, VllcError> {
    let finger = cli.finger;
    if finger >= FINGERS {
        return Err(VllcError::Finger { finger });
    }
    let model = HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?;
    let origin = cli
        .config
        .as_ref()
        .map_or_else(|| "defaults".to_owned(), |p| p.display().to_string());
    Ok(TorqueDemand::new(&model, finger, config, &origin))
}

/// `--check`: the finger index, the robot description, the finger's VLLC built from it and
/// `config` (which checks the gains), the bus file of a Dynamixel backend (and the effort
/// section against its servo model) and, in lockstep, the rate against the tick rate;
/// nothing joins the domain or opens a port.
pub fn check(cli: &Cli, config: &Config) -> Result<(), VllcError> {
    let finger = cli.finger;
    if finger >= FINGERS {
        return Err(VllcError::Finger { finger });
    }
    let model = HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?;
    FingerVllc::from_model(&model, finger, config)?;
    if config.hardware.backend == Backend::Dynamixel {
        let bus = dynamixel_bus(cli, config)?;
        loaded_estimate(cli, config, &bus)?;
    }
    if cli.rt.clock == ClockMode::Lockstep {
        cli.rt.period_ticks(cli.rt.rate_or(DEFAULT_RATE_HZ))?;
    }
    Ok(())
}

/// [`run`] with the backend `open` builds (on the process's runtime, for `finger`, with the
/// safety bounds of the config): the seam where a hardware backend (the Dynamixel servo
/// bus, [`DxlFinger`], or another) comes in. The backend is wrapped in [`guard`] (sensor
/// checks, command limit) like any other.
pub fn run_with<H, F>(cli: &Cli, open: F) -> Result<RunSummary, VllcError>
where
    H: FingerHardware,
    F: FnOnce(&Runtime, usize, &SafetyConfig) -> Result<H, VllcError>,
{
    init_tracing(cli.rt.log_format)?;
    let loaded = Loaded::load(cli)?;
    let mut process = Process::new(&process_name(cli.finger), &cli.rt)?;
    let mut node = VllcNode::new(cli, loaded, process.runtime(), open)?;
    let summary = process.run(node.rate_hz(), |tick, health| node.cycle(tick, health));
    // Power off on every exit path; a failed run's error wins over a failed disable.
    let disabled = node.close();
    let summary = summary?;
    disabled?;
    tracing::info!(
        cycles = summary.cycles,
        overruns = summary.overruns,
        safe = ?summary.safe,
        "vllc-finger stopped"
    );
    Ok(summary)
}

/// The simulated finger's VLLC as a node of a process that runs several
/// ([`handarm_runtime::fused`]): the config and the robot of `cli` loaded and checked as
/// [`run`] does, its ports on `rt`. Only the simulated backend runs this way (a servo bus
/// runs in real time only). The caller runs [`VllcNode::cycle`] under its
/// [`Process`] and calls [`VllcNode::close`] at the end.
pub fn sim_node(cli: &Cli, rt: &Runtime) -> Result<VllcNode<SimFinger>, VllcError> {
    sim_node_from(cli, Loaded::load(cli)?, rt)
}

/// [`sim_node`] from what is already loaded (a process that runs several nodes loads the
/// robot once for all of them: [`Loaded::with_robot`]).
pub fn sim_node_from(
    cli: &Cli,
    loaded: Loaded,
    rt: &Runtime,
) -> Result<VllcNode<SimFinger>, VllcError> {
    if loaded.config.hardware.backend != Backend::Sim {
        return Err(VllcError::Hardware {
            finger: cli.finger,
            backend: "dynamixel",
            what: "a servo bus runs in real time only, not in one process with the plant".into(),
        });
    }
    VllcNode::new(cli, loaded, rt, |rt, finger, safety| {
        SimFinger::new(
            rt,
            finger,
            secs_to_ns(safety.sensor_max_age_s),
            secs_to_ns(safety.startup_grace_s),
        )
    })
}

/// What a VLLC needs before it opens a port: the config, the robot and the finger's law.
#[derive(Debug)]
pub struct Loaded {
    config: Config,
    model: HandArm,
    core: FingerVllc,
}

impl Loaded {
    /// Loads and checks the config and the robot of `cli` and builds the finger's law.
    pub fn load(cli: &Cli) -> Result<Self, VllcError> {
        Self::from_files(cli, || {
            Ok(HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?)
        })
    }

    /// [`Loaded::load`] on `robot`, the description loaded from `cli`'s `--robot-urdf` and
    /// `--robot-tendons`.
    pub fn with_robot(cli: &Cli, robot: &HandArm) -> Result<Self, VllcError> {
        Self::from_files(cli, || Ok(robot.clone()))
    }

    fn from_files(
        cli: &Cli,
        robot: impl FnOnce() -> Result<HandArm, VllcError>,
    ) -> Result<Self, VllcError> {
        let finger = cli.finger;
        if finger >= FINGERS {
            return Err(VllcError::Finger { finger });
        }
        let config = Config::load_or_default(cli.config.as_deref())?;
        let model = robot()?;
        let core = FingerVllc::from_model(&model, finger, &config)?;
        Ok(Self {
            config,
            model,
            core,
        })
    }
}

/// The VLLC of one finger on its ports: [`VllcNode::cycle`] is the function the runtime
/// runs, in a process of its own ([`run`]) or beside the other nodes in one
/// ([`sim_node`]).
pub struct VllcNode<H: FingerHardware> {
    finger: usize,
    hw: Guarded<H>,
    core: FingerVllc,
    tendons: FingerTendons,
    refs: Input<FingerJointVelRef>,
    joint_pub: Publisher<FingerJointState>,
    tendon_pub: Publisher<TendonState>,
    last_t_ns: u64,
    rate_hz: f64,
}

impl<H: FingerHardware> std::fmt::Debug for VllcNode<H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VllcNode")
            .field("finger", &self.finger)
            .field("rate_hz", &self.rate_hz)
            .field("last_t_ns", &self.last_t_ns)
            .finish_non_exhaustive()
    }
}

impl<H: FingerHardware> VllcNode<H> {
    /// Opens the backend (`open`, wrapped in [`guard`]) and the ports on `rt`, and enables
    /// the actuators.
    pub fn new<F>(cli: &Cli, loaded: Loaded, rt: &Runtime, open: F) -> Result<Self, VllcError>
    where
        F: FnOnce(&Runtime, usize, &SafetyConfig) -> Result<H, VllcError>,
    {
        let finger = cli.finger;
        let Loaded {
            config,
            model,
            core,
        } = loaded;
        let s = &config.safety;
        let names = rt.names().clone();
        let mut hw = guard(open(rt, finger, s)?, &model, finger, &config);
        let ref_sub = rt.subscriber::<FingerJointVelRef>(
            &names.finger_joint_vel_ref(finger),
            InputKind::Peer,
        )?;
        let refs = Input::new(ref_sub, REF_INPUT, secs_to_ns(s.ref_max_age_s))
            .with_startup_grace(secs_to_ns(s.startup_grace_s));
        let joint_pub = rt.publisher::<FingerJointState>(&names.finger_joint_state(finger))?;
        let tendon_pub = rt.publisher::<TendonState>(&names.finger_tendon_state(finger))?;
        let rate_hz = cli.rt.rate_or(DEFAULT_RATE_HZ);
        tracing::info!(
            finger,
            rate = rate_hz,
            backend = hw.backend(),
            config = ?cli.config,
            "vllc-finger starting"
        );
        hw.enable(0)?;
        Ok(Self {
            finger,
            hw,
            core,
            tendons: model.tendons[finger].clone(),
            refs,
            joint_pub,
            tendon_pub,
            last_t_ns: 0,
            rate_hz,
        })
    }

    /// The cycle rate, Hz (`--rate`, else [`DEFAULT_RATE_HZ`]).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// One cycle: read the reference, run [`run_cycle`] (sensors, law, motor command),
    /// publish the joint state and the tendon state, all stamped with the tick.
    pub fn cycle(&mut self, tick: &Tick, health: &mut Health) -> Result<Flow, RuntimeError> {
        let finger = self.finger;
        self.last_t_ns = tick.t_ns;
        let q_dot_ref = self.refs.read(tick, health)?.map(|r| r.q_dot_ref_vec());
        let out = run_cycle(
            &mut self.hw,
            &mut self.core,
            tick,
            q_dot_ref.as_ref(),
            health,
        )
        .map_err(|e| to_runtime(e, tick.k))?;
        if let Some((q, q_dot)) = out.joints {
            let mut s = FingerJointState::new(Header::default(), finger as u32, &q, &q_dot);
            if let Some(law) = &out.law {
                // (4.63): what the tensions put on the joints, for the fingertip force
                s = s.with_tendon_torque(&self.tendons.joint_torque(&law.tension));
            }
            self.joint_pub.publish_at(tick, s)?;
        }
        if let Some(law) = out.law {
            let s = TendonState {
                finger: finger as u32,
                pretension_active: u32::from(law.pretension_active),
                elongation: law.elongation.into(),
                tension: law.tension.into(),
                ..Default::default()
            };
            self.tendon_pub.publish_at(tick, s)?;
        }
        Ok(Flow::Continue)
    }

    /// Powers the actuators off (at the last cycle's time).
    pub fn close(&mut self) -> Result<(), VllcError> {
        self.hw.disable(self.last_t_ns)
    }
}
