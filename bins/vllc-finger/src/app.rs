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

use handarm_dynamixel::BusConfig;
use handarm_model::HandArm;
use handarm_msgs::{FingerJointState, FingerJointVelRef, Header, TendonState};
use handarm_runtime::{
    Args, ClockMode, Flow, Input, InputKind, Process, RunSummary, Runtime, RuntimeError,
    init_tracing,
};

use crate::cycle::{FingerVllc, guard, run_cycle};
use crate::dynamixel::DxlFinger;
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
            let exit_after = config.hardware.exit_after_fault_s;
            let stats = cli.bus_stats.clone();
            let open = move |finger, safety: &SafetyConfig| {
                Ok::<_, VllcError>(
                    DxlFinger::open(finger, &bus, cli.port.as_deref(), exit_after)?
                        .with_hold(safety.sensor_max_age_s)
                        .with_stats_file(stats),
                )
            };
            match config.hardware.joint_sensors {
                JointSensors::None => run_with(cli, |_rt, finger, safety| open(finger, safety)),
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

/// `--check`: the finger index, the robot description, the finger's VLLC built from it and
/// `config` (which checks the gains), the bus file of a Dynamixel backend and, in lockstep,
/// the rate against the tick rate; nothing joins the domain or opens a port.
pub fn check(cli: &Cli, config: &Config) -> Result<(), VllcError> {
    let finger = cli.finger;
    if finger >= 4 {
        return Err(VllcError::Finger { finger });
    }
    let model = HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?;
    FingerVllc::from_model(&model, finger, config)?;
    if config.hardware.backend == Backend::Dynamixel {
        dynamixel_bus(cli, config)?;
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
    let finger = cli.finger;
    if finger >= 4 {
        return Err(VllcError::Finger { finger });
    }
    let config = Config::load_or_default(cli.config.as_deref())?;
    let model = HandArm::load(&cli.robot_urdf, &cli.robot_tendons)?;
    let mut core = FingerVllc::from_model(&model, finger, &config)?;
    let tendons = model.tendons[finger].clone();
    let s = &config.safety;

    let mut process = Process::new(&process_name(finger), &cli.rt)?;
    let rt = process.runtime();
    let names = rt.names().clone();
    let mut hw = guard(open(rt, finger, s)?, &model, finger, &config);
    let ref_sub =
        rt.subscriber::<FingerJointVelRef>(&names.finger_joint_vel_ref(finger), InputKind::Peer)?;
    let mut refs = Input::new(ref_sub, REF_INPUT, secs_to_ns(s.ref_max_age_s))
        .with_startup_grace(secs_to_ns(s.startup_grace_s));
    let mut joint_pub = rt.publisher::<FingerJointState>(&names.finger_joint_state(finger))?;
    let mut tendon_pub = rt.publisher::<TendonState>(&names.finger_tendon_state(finger))?;

    let rate = cli.rt.rate_or(DEFAULT_RATE_HZ);
    tracing::info!(
        finger,
        rate,
        backend = hw.backend(),
        config = ?cli.config,
        "vllc-finger starting"
    );
    hw.enable(0)?;
    let mut last_t_ns = 0;
    let summary = process.run(rate, |tick, health| {
        last_t_ns = tick.t_ns;
        let q_dot_ref = refs.read(tick, health)?.map(|r| r.q_dot_ref_vec());
        let out = run_cycle(&mut hw, &mut core, tick, q_dot_ref.as_ref(), health)
            .map_err(|e| to_runtime(e, tick.k))?;
        if let Some((q, q_dot)) = out.joints {
            let mut s = FingerJointState::new(Header::default(), finger as u32, &q, &q_dot);
            if let Some(law) = &out.law {
                // (4.63): what the tensions put on the joints, for the fingertip force
                s = s.with_tendon_torque(&tendons.joint_torque(&law.tension));
            }
            joint_pub.publish_at(tick, s)?;
        }
        if let Some(law) = out.law {
            let s = TendonState {
                finger: finger as u32,
                pretension_active: u32::from(law.pretension_active),
                elongation: law.elongation.into(),
                tension: law.tension.into(),
                ..Default::default()
            };
            tendon_pub.publish_at(tick, s)?;
        }
        Ok(Flow::Continue)
    });
    // Power off on every exit path; a failed run's error wins over a failed disable.
    let disabled = hw.disable(last_t_ns);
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
