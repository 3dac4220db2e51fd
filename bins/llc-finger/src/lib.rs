//! `llc-finger --finger i`: the low-level controller process of finger i (thesis Section
//! 4.2, (4.58)-(4.59)), a thin shell over [`handarm_control::llc::FingerLlc`].
//!
//! Reads `finger/<i>/joint_state` (peer, from vllc-finger) and `finger/<i>/tip_ref` (peer,
//! from mlc-master: contact-point position and velocity refs, palm frame); publishes
//! `finger/<i>/joint_vel_ref` and `finger/<i>/tip_state` (contact point, palm frame) at
//! 500 Hz by default.
//!
//! - tip_state goes out from the first valid joint state on (mlc-master needs it before it
//!   sends refs).
//! - Before the first tip ref the finger holds (zero joint velocity).
//! - SAFE (stale, missing after the start-up grace, NaN/Inf or out-of-range input, a sample
//!   of another finger, estop, a failing law) is latched: zero joint velocity refs from
//!   then on; tip_state keeps going out while the joint state is valid.
//! - Commands are scaled into the URDF velocity limits (direction kept) and cut at the
//!   position limits; every clamped command is counted (`Health::count_clamps`).
//!
//! Modules: [`config`] (the `--config` TOML), [`law`] (the pure cycle, unit-tested in a
//! kinematic loop), [`LlcFinger`] (the runtime's LLC shell over [`FingerCore`]: ports + the
//! cycle the runtime calls), [`run`] (what `main` does: the runtime's `run_llc` over the
//! finger law, `--check` included), [`node`] (the same shell as a node of a process that
//! runs several).

pub mod config;
mod error;
pub mod law;

use handarm_model::{HandArm, shipped_toml, shipped_urdf};
use handarm_msgs::{FingerJointState, FingerJointVelRef, FingertipRef, FingertipState, Header};
use handarm_runtime::llc::{LlcFiles, LlcNode, LlcShell, LlcTask, LlcTopics, llc_node, run_llc};
use handarm_runtime::{Args, Health, InputKind, RunSummary, Runtime, StopFlag};

pub use config::{Config, Safety};
pub use error::LlcFingerError;
pub use law::{FingerCore, FingerInputs, FingerOutputs, FingerVector, JOINT_STATE, TIP_REF};

/// Default cycle rate, Hz (docs/DESIGN.md).
pub const DEFAULT_RATE_HZ: f64 = 500.0;

/// Process name of finger `i`: `llc-finger-<i>` (status topic, lockstep participant).
pub fn process_name(finger: usize) -> String {
    format!("llc-finger-{finger}")
}

/// The command line of `llc-finger`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "llc-finger",
    about = "Finger low-level controller (thesis (4.58)-(4.59))"
)]
pub struct Cli {
    /// The shared runtime arguments (`--domain`, `--clock`, `--rate`, `--check`, ...).
    #[command(flatten)]
    pub rt: Args,
    /// Finger index i (0 thumb, 1 index, 2 middle, 3 ring).
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..4))]
    pub finger: u8,
    /// The robot description (finger chains, limits) and the `--config` file.
    #[command(flatten)]
    pub files: LlcFiles,
}

/// The ports and law of finger i: [`LlcShell::cycle`] is the function the runtime runs. It
/// reads `finger/<i>/joint_state` and `finger/<i>/tip_ref`, and publishes
/// `finger/<i>/joint_vel_ref` (always: zero when holding or SAFE) and `finger/<i>/tip_state`
/// (when the joint state is valid).
pub type LlcFinger = LlcShell<FingerCore>;

impl LlcTask for FingerCore {
    type JointState = FingerJointState;
    type Goal = FingertipRef;
    type Command = FingerJointVelRef;
    type State = FingertipState;
    type Outputs = FingerOutputs;

    fn topics(&self, names: &handarm_msgs::ServiceNames) -> LlcTopics {
        let i = self.finger();
        LlcTopics {
            joint_state: names.finger_joint_state(i),
            joint_state_kind: InputKind::Peer,
            goal: names.finger_tip_ref(i),
            command: names.finger_joint_vel_ref(i),
            state: names.finger_tip_state(i),
        }
    }

    fn step(
        &mut self,
        joints: Option<FingerJointState>,
        tip_ref: Option<FingertipRef>,
        dt_s: f64,
        health: &mut Health,
    ) -> FingerOutputs {
        FingerCore::step(self, &FingerInputs { joints, tip_ref }, dt_s, health)
    }

    fn command(&self, out: &FingerOutputs) -> FingerJointVelRef {
        FingerJointVelRef::new(Header::default(), self.finger() as u32, &out.vel_ref)
    }

    fn state(&self, out: &FingerOutputs) -> Option<FingertipState> {
        let i = self.finger() as u32;
        out.tip.as_ref().map(|tip| {
            let s = FingertipState::new(Header::default(), i, tip);
            match &out.force {
                Some(f) => s.with_force(&f.force, f.squeeze),
                None => s,
            }
        })
    }

    fn clamped(&self, out: &FingerOutputs) -> bool {
        out.clamped
    }
}

/// What `main` does: load config and robot (with `--check`, stop there), join the domain
/// as `llc-finger-<i>`, run until SIGINT/SIGTERM (or the lockstep master leaves).
pub fn run(cli: &Cli) -> Result<RunSummary, LlcFingerError> {
    let name = process_name(usize::from(cli.finger));
    run_llc(
        &name,
        &cli.rt,
        &cli.files,
        DEFAULT_RATE_HZ,
        |config: &Config| setup(cli, config),
    )
}

/// llc-finger i as a node of a process that runs several (`handarm_runtime::fused`): the
/// same config, robot and law as [`run`], its ports on `rt`.
pub fn node(
    cli: &Cli,
    rt: &Runtime,
    stop: StopFlag,
) -> Result<LlcNode<FingerCore>, LlcFingerError> {
    let name = process_name(usize::from(cli.finger));
    llc_node(
        &name,
        &cli.rt,
        &cli.files,
        DEFAULT_RATE_HZ,
        rt,
        stop,
        |config: &Config| setup(cli, config),
    )
}

/// [`node`] on `robot`, the description loaded from [`robot_files`] of `cli` (a process that
/// runs several nodes loads it once for all of them).
pub fn node_on(
    cli: &Cli,
    rt: &Runtime,
    stop: StopFlag,
    robot: &HandArm,
) -> Result<LlcNode<FingerCore>, LlcFingerError> {
    let name = process_name(usize::from(cli.finger));
    llc_node(
        &name,
        &cli.rt,
        &cli.files,
        DEFAULT_RATE_HZ,
        rt,
        stop,
        |config: &Config| FingerCore::new(robot, usize::from(cli.finger), config),
    )
}

/// The robot description files of `cli`: the URDF and the tendon TOML.
pub fn robot_files(cli: &Cli) -> (std::path::PathBuf, std::path::PathBuf) {
    cli.files.robot_or(shipped_urdf, shipped_toml)
}

/// Finger i's law on the robot description of `cli`.
fn setup(cli: &Cli, config: &Config) -> Result<FingerCore, LlcFingerError> {
    let (urdf, tendons) = robot_files(cli);
    FingerCore::new(
        &HandArm::load(&urdf, &tendons)?,
        usize::from(cli.finger),
        config,
    )
}

#[cfg(test)]
mod tests {
    //! The cycle through real ports, in one process: the test publishes the inputs with
    //! chosen stamps, calls [`LlcFinger::cycle`] with hand-made ticks and reads the outputs
    //! (the runtime's shell on the testkit's rig; every command must be finger I's).
    use super::*;
    use handarm_msgs::codes::SafeReason;
    use handarm_runtime::llc::LlcConfig;
    use handarm_testkit::llc::{MS, Rig, tick};
    use nalgebra::Vector3;

    const I: usize = 2;

    fn rig(test: &str) -> Rig<FingerCore> {
        let config = Config::default();
        let model = HandArm::load_shipped().unwrap();
        let core = FingerCore::new(&model, I, &config).unwrap();
        Rig::new(&format!("fgr-{test}"), core, config.freshness())
            .with_command_check(|cmd| assert_eq!(cmd.finger, I as u32))
    }

    fn joints(q: &FingerVector) -> FingerJointState {
        FingerJointState::new(Header::default(), I as u32, q, &FingerVector::zeros())
    }

    fn reference(x: &Vector3<f64>) -> FingertipRef {
        FingertipRef::new(Header::default(), I as u32, x, &Vector3::zeros())
    }

    fn q0() -> FingerVector {
        FingerVector::new(0.0, 0.2, 0.3, 0.2)
    }

    #[test]
    fn holds_until_the_first_ref_then_tracks() {
        let mut r = rig("hold");
        let (cmd, tip) = r.cycle(&tick(0, 10 * MS));
        assert_eq!(cmd.q_dot_ref, [0.0; 4]);
        assert!(tip.is_none());
        r.joints(11 * MS, joints(&q0()));
        let (cmd, tip) = r.cycle(&tick(1, 12 * MS));
        assert_eq!(cmd.q_dot_ref, [0.0; 4], "no ref yet: hold");
        let tip = tip.expect("tip_state from the first joint state on");
        let x = tip.position_vec();
        assert_eq!(tip.finger, I as u32);
        // a ref 5 mm away along the palm frame's z: the tip moves toward it
        let target = x + Vector3::new(0.0, 0.0, 0.005);
        r.goal(13 * MS, reference(&target));
        r.joints(13 * MS, joints(&q0()));
        let (cmd, _) = r.cycle(&tick(2, 14 * MS));
        let (_, j) = r.llc.core().tip_kinematics(&q0());
        let v = j * cmd.q_dot_ref_vec();
        assert!(v.dot(&(target - x)) > 0.0, "tip velocity {v} points away");
        assert!((v[2] - 0.05).abs() < 0.01, "~gamma * 5 mm/s: {v}");
        assert!(!r.health.is_safe());
    }

    #[test]
    fn nan_in_tip_ref_latches_safe_and_zero_output() {
        let mut r = rig("nan");
        r.joints(MS, joints(&q0()));
        let (_, tip) = r.cycle(&tick(0, 2 * MS));
        let x = tip.unwrap().position_vec() + Vector3::new(0.0, 0.004, 0.0);
        r.goal(3 * MS, reference(&x));
        r.joints(3 * MS, joints(&q0()));
        let (cmd, _) = r.cycle(&tick(1, 4 * MS));
        assert!(
            cmd.q_dot_ref_vec().norm() > 1e-3,
            "tracking before the fault"
        );
        r.goal(5 * MS, reference(&Vector3::new(0.0, f64::NAN, 0.0)));
        r.joints(5 * MS, joints(&q0()));
        let (cmd, tip) = r.cycle(&tick(2, 6 * MS));
        assert_eq!(
            r.health.safe_reason(),
            Some((SafeReason::NonFinite, TIP_REF))
        );
        assert_eq!(cmd.q_dot_ref, [0.0; 4]);
        assert!(tip.is_some(), "tip state keeps going out");
        r.goal(7 * MS, reference(&x));
        r.joints(7 * MS, joints(&q0()));
        let (cmd, _) = r.cycle(&tick(3, 8 * MS));
        assert_eq!(cmd.q_dot_ref, [0.0; 4], "SAFE is latched");
    }

    #[test]
    fn stale_joint_state_latches_safe() {
        let mut r = rig("stale");
        r.joints(MS, joints(&q0()));
        let (_, tip) = r.cycle(&tick(0, 2 * MS));
        let x = tip.unwrap().position_vec() + Vector3::new(0.003, 0.0, 0.0);
        let bound = Safety::default().joint_state_max_age_ms * MS;
        // the ref keeps coming, the joint state does not
        r.goal(2 * MS, reference(&x));
        let (cmd, _) = r.cycle(&tick(1, MS + bound));
        assert!(!r.health.is_safe(), "at the bound is still fresh");
        assert!(cmd.q_dot_ref_vec().norm() > 0.0);
        r.goal(MS + bound, reference(&x));
        let (cmd, tip) = r.cycle(&tick(2, MS + bound + 1));
        assert_eq!(
            r.health.safe_reason(),
            Some((SafeReason::StaleInput, JOINT_STATE))
        );
        assert_eq!(cmd.q_dot_ref, [0.0; 4]);
        assert!(tip.is_none());
    }

    #[test]
    fn cli_takes_the_finger_and_refuses_a_fifth() {
        use clap::Parser;
        let c = Cli::parse_from(["llc-finger", "--finger", "3", "--rate", "250"]);
        assert_eq!(c.finger, 3);
        assert_eq!(c.rt.rate_or(DEFAULT_RATE_HZ), 250.0);
        assert!(Cli::try_parse_from(["llc-finger", "--finger", "4"]).is_err());
        assert!(
            Cli::try_parse_from(["llc-finger"]).is_err(),
            "--finger is required"
        );
        assert_eq!(process_name(3), "llc-finger-3");
    }
}
