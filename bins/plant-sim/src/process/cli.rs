//! The `plant-sim` command line and the checked set-up of a run: the robot and scene files
//! loaded, the tick rate agreed between the scene and the flags, `--duration` and
//! `--command-max-age-ms` turned into ticks and nanoseconds. Everything that can refuse a
//! run before a port is opened is here; `--check` stops after it.

use std::path::PathBuf;

use clap::Parser;
use handarm_model::HandArm;
use handarm_runtime::{Args, ClockMode};

use super::verdict::VerdictBounds;
use crate::{PlantError, Scene};

/// Freshness bound of the commands, ns: a few producer periods (llc-arm 2 ms, vllc-finger
/// 1 ms), at least the 10 ms floor of the safety contract, with room for real-time jitter
/// on a loaded machine.
pub const COMMAND_MAX_AGE_NS: u64 = 20_000_000;
/// `--wait-for-commands`: the world starts after this long even if a command never came, ns.
pub const POWER_ON_TIMEOUT_NS: u64 = 30_000_000_000;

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
    /// The task file: plant-sim reads only its `[verdict]` table, the bounds the truth holds
    /// the run to (defaults without it).
    #[arg(long)]
    pub task: Option<PathBuf>,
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
    /// ([`LockstepMaster::set_spin`](handarm_runtime::LockstepMaster::set_spin)).
    #[arg(long, default_value_t = 0)]
    pub lockstep_spin_us: u64,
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
    /// the truth's bounds (`--task`'s `[verdict]`)
    pub verdict: VerdictBounds,
}

impl Setup {
    /// Loads the robot and the scene (every field within its plausible range, the contacts and
    /// joint stops against the integration step, see [`Scene::validate_with_robot`]) and
    /// checks the rates against the command line.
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
        scene.validate_with_robot(&cli.scene.display().to_string(), &model)?;
        let verdict = match &cli.task {
            Some(path) => VerdictBounds::from_task_file(path)?,
            None => VerdictBounds::default(),
        };
        Ok(Setup {
            verdict,
            model,
            scene,
            tick_hz,
            tick_limit,
            command_max_age_ns,
            wait_for_commands: cli.wait_for_commands,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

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
