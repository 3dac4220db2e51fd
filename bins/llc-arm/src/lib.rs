//! `llc-arm`: the arm's low-level controller process (thesis Section 4.2, (4.33),
//! (4.53)-(4.57)), a thin shell over [`handarm_control::llc::ArmLlc`].
//!
//! Reads `arm/joint_state` (sensor, from plant-sim) and `arm/palm_goal` (peer, from
//! mlc-master: pose of p' in frame 0 and its twist); publishes `arm/joint_vel_ref` and
//! `arm/palm_state` (palm pose in frame 0 and the twist J_p q_dot) at 500 Hz by default.
//!
//! - palm_state goes out from the first valid joint state on: mlc-master initialises p' from
//!   it (4.28).
//! - Before the first palm goal the arm holds (zero joint velocity).
//! - SAFE (stale, missing after the start-up grace, NaN/Inf or out-of-range input, estop,
//!   a failing law) is latched: zero joint velocity refs from then on; palm_state keeps
//!   going out while the joint state is valid.
//! - Commands are scaled into the URDF velocity limits (direction kept) and cut at the
//!   position limits; every clamped command is counted (`Health::count_clamps`).
//!
//! Modules: [`config`] (the `--config` TOML), [`law`] (the pure cycle, unit-tested in a
//! kinematic loop), [`LlcArm`] (the runtime's LLC shell over [`ArmCore`]: ports + the cycle
//! the runtime calls), [`run`] (what `main` does: the runtime's `run_llc` over the arm law,
//! `--check` included), [`node`] (the same shell as a node of a process that runs several).

pub mod config;
mod error;
pub mod law;

use handarm_model::{HandArm, shipped_toml, shipped_urdf};
use handarm_msgs::{ArmJointState, ArmJointVelRef, Header, PalmGoal, PalmState, Pose, Twist};
use handarm_runtime::llc::{LlcFiles, LlcNode, LlcShell, LlcTask, LlcTopics, llc_node, run_llc};
use handarm_runtime::{Args, Health, InputKind, RangeCheck, RunSummary, Runtime, StopFlag};

pub use config::{Config, Safety};
pub use error::LlcArmError;
pub use law::{ArmCore, ArmInputs, ArmOutputs, JOINT_STATE, PALM_GOAL};

/// Process name: `status/llc-arm`, lockstep participant `llc-arm`.
pub const PROCESS_NAME: &str = "llc-arm";
/// Default cycle rate, Hz (docs/DESIGN.md).
pub const DEFAULT_RATE_HZ: f64 = 500.0;

/// The command line of `llc-arm`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "llc-arm",
    about = "Arm low-level controller (thesis (4.53)-(4.57))"
)]
pub struct Cli {
    /// The shared runtime arguments (`--domain`, `--clock`, `--rate`, `--check`, ...).
    #[command(flatten)]
    pub rt: Args,
    /// The robot description (arm chain, tool offset, limits) and the `--config` file.
    #[command(flatten)]
    pub files: LlcFiles,
}

/// llc-arm's ports and law: [`LlcShell::cycle`] is the function the runtime runs. It reads
/// `arm/joint_state` and `arm/palm_goal`, and publishes `arm/joint_vel_ref` (always: zero when
/// holding or SAFE) and `arm/palm_state` (when the joint state is valid).
pub type LlcArm = LlcShell<ArmCore>;

impl LlcTask for ArmCore {
    type JointState = ArmJointState;
    type Goal = PalmGoal;
    type Command = ArmJointVelRef;
    type State = PalmState;
    type Outputs = ArmOutputs;

    fn topics(&self, names: &handarm_msgs::ServiceNames) -> LlcTopics {
        LlcTopics {
            joint_state: names.arm_joint_state(),
            joint_state_kind: InputKind::Sensor,
            goal: names.arm_palm_goal(),
            command: names.arm_joint_vel_ref(),
            state: names.arm_palm_state(),
        }
    }

    fn goal_range(&self) -> Option<RangeCheck<PalmGoal>> {
        Some(goal_in_range)
    }

    fn step(
        &mut self,
        joints: Option<ArmJointState>,
        goal: Option<PalmGoal>,
        dt_s: f64,
        health: &mut Health,
    ) -> ArmOutputs {
        ArmCore::step(self, &ArmInputs { joints, goal }, dt_s, health)
    }

    fn command(&self, out: &ArmOutputs) -> ArmJointVelRef {
        ArmJointVelRef::new(Header::default(), &out.vel_ref)
    }

    fn state(&self, out: &ArmOutputs) -> Option<PalmState> {
        out.palm.as_ref().map(|(pose, twist)| PalmState {
            header: Header::default(),
            pose: Pose::from(pose),
            twist: Twist::from(twist),
        })
    }

    fn clamped(&self, out: &ArmOutputs) -> bool {
        out.clamped
    }
}

/// Range check of a palm goal: a usable orientation quaternion (norm within 10 % of 1).
pub fn goal_in_range(g: &PalmGoal) -> bool {
    let n = g.pose.orientation.iter().map(|x| x * x).sum::<f64>().sqrt();
    (0.9..=1.1).contains(&n)
}

/// What `main` does: load config and robot (with `--check`, stop there), join the domain,
/// run until SIGINT/SIGTERM (or the lockstep master leaves).
pub fn run(cli: &Cli) -> Result<RunSummary, LlcArmError> {
    run_llc(
        PROCESS_NAME,
        &cli.rt,
        &cli.files,
        DEFAULT_RATE_HZ,
        |config: &Config| setup(cli, config),
    )
}

/// llc-arm as a node of a process that runs several (`handarm_runtime::fused`): the same
/// config, robot and law as [`run`], its ports on `rt`.
pub fn node(cli: &Cli, rt: &Runtime, stop: StopFlag) -> Result<LlcNode<ArmCore>, LlcArmError> {
    llc_node(
        PROCESS_NAME,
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
) -> Result<LlcNode<ArmCore>, LlcArmError> {
    llc_node(
        PROCESS_NAME,
        &cli.rt,
        &cli.files,
        DEFAULT_RATE_HZ,
        rt,
        stop,
        |config: &Config| ArmCore::new(robot, config),
    )
}

/// The robot description files of `cli`: the URDF and the tendon TOML.
pub fn robot_files(cli: &Cli) -> (std::path::PathBuf, std::path::PathBuf) {
    cli.files.robot_or(shipped_urdf, shipped_toml)
}

/// The arm law on the robot description of `cli`.
fn setup(cli: &Cli, config: &Config) -> Result<ArmCore, LlcArmError> {
    let (urdf, tendons) = robot_files(cli);
    ArmCore::new(&HandArm::load(&urdf, &tendons)?, config)
}

#[cfg(test)]
mod tests {
    //! The cycle through real ports, in one process: the test publishes the inputs with
    //! chosen stamps, calls [`LlcArm::cycle`] with hand-made ticks and reads the outputs
    //! (the runtime's shell on the testkit's rig).
    use super::*;
    use handarm_msgs::codes::SafeReason;
    use handarm_runtime::llc::LlcConfig;
    use handarm_testkit::llc::{MS, Rig, tick};
    use nalgebra::{Isometry3, Translation3, Vector3, Vector6};

    fn rig(test: &str) -> Rig<ArmCore> {
        let config = Config::default();
        let core = ArmCore::new(&HandArm::load_shipped().unwrap(), &config).unwrap();
        Rig::new(&format!("arm-{test}"), core, config.freshness())
    }

    fn q0() -> Vector6<f64> {
        Vector6::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2)
    }

    fn js(q: &Vector6<f64>) -> ArmJointState {
        ArmJointState::new(Header::default(), q, &Vector6::zeros())
    }

    fn goal_near(palm: &PalmState) -> PalmGoal {
        let p = Isometry3::from(&palm.pose);
        let g = Isometry3::from_parts(
            Translation3::from(p.translation.vector + Vector3::new(0.0, 0.0, 0.02)),
            p.rotation,
        );
        PalmGoal {
            header: Header::default(),
            pose: Pose::from(&g),
            twist: Twist::default(),
        }
    }

    #[test]
    fn holds_until_the_first_goal_then_tracks() {
        let mut r = rig("hold");
        // nothing yet: zero command, no palm state, not SAFE (start-up grace)
        let (cmd, palm) = r.cycle(&tick(0, 100 * MS));
        assert_eq!(cmd.q_dot_ref, [0.0; 6]);
        assert!(palm.is_none());
        // first joint state: palm state out, still holding
        r.joints(101 * MS, js(&q0()));
        let (cmd, palm) = r.cycle(&tick(1, 102 * MS));
        assert_eq!(cmd.q_dot_ref, [0.0; 6]);
        let palm = palm.expect("palm_state from the first joint state on");
        assert!(!r.health.is_safe());
        // a goal 2 cm above: the command moves the palm up
        r.goal(103 * MS, goal_near(&palm));
        r.joints(103 * MS, js(&q0()));
        let (cmd, _) = r.cycle(&tick(2, 104 * MS));
        let qd = cmd.q_dot_ref_vec();
        let (_, j_p) = r.llc.core().palm_kinematics(&q0());
        let v = j_p * qd;
        assert!(
            v[2] > 0.05 && v[2] < 0.2,
            "palm moves up at ~gamma * 2 cm/s: {v}"
        );
        assert!(v.fixed_rows::<2>(0).norm() < 1e-3 * v[2].abs() + 1e-9);
        assert!(!r.health.is_safe());
    }

    #[test]
    fn nan_in_joint_state_latches_safe_and_zero_output() {
        let mut r = rig("nan");
        r.joints(MS, js(&q0()));
        let (_, palm) = r.cycle(&tick(0, 2 * MS));
        r.goal(3 * MS, goal_near(&palm.unwrap()));
        r.joints(3 * MS, js(&q0()));
        let (cmd, _) = r.cycle(&tick(1, 4 * MS));
        assert!(
            cmd.q_dot_ref_vec().norm() > 1e-3,
            "tracking before the fault"
        );
        let mut bad = js(&q0());
        bad.q[3] = f64::NAN;
        r.joints(5 * MS, bad);
        let (cmd, palm) = r.cycle(&tick(2, 6 * MS));
        assert_eq!(
            r.health.safe_reason(),
            Some((SafeReason::NonFinite, JOINT_STATE))
        );
        assert_eq!(cmd.q_dot_ref, [0.0; 6]);
        assert!(palm.is_none(), "no palm state from an invalid joint state");
        // latched: valid inputs again, still zero
        r.joints(7 * MS, js(&q0()));
        let (cmd, palm) = r.cycle(&tick(3, 8 * MS));
        assert_eq!(cmd.q_dot_ref, [0.0; 6]);
        assert!(palm.is_some());
        assert!(r.health.is_safe());
    }

    #[test]
    fn stale_goal_latches_safe() {
        let mut r = rig("stale");
        r.joints(MS, js(&q0()));
        let (_, palm) = r.cycle(&tick(0, 2 * MS));
        r.goal(2 * MS, goal_near(&palm.unwrap()));
        let bound = Safety::default().palm_goal_max_age_ms * MS;
        let mut k = 1;
        let mut t = 4 * MS;
        // joint state keeps coming, the goal does not
        while t <= 2 * MS + bound {
            r.joints(t - MS, js(&q0()));
            let (cmd, _) = r.cycle(&tick(k, t));
            assert!(!r.health.is_safe(), "SAFE at {t} ns, before the bound");
            assert!(cmd.q_dot_ref_vec().norm() > 0.0);
            k += 1;
            t += 2 * MS;
        }
        r.joints(t - MS, js(&q0()));
        let (cmd, palm) = r.cycle(&tick(k, t));
        assert_eq!(
            r.health.safe_reason(),
            Some((SafeReason::StaleInput, PALM_GOAL))
        );
        assert_eq!(cmd.q_dot_ref, [0.0; 6]);
        assert!(palm.is_some(), "palm state keeps going out");
    }

    #[test]
    fn stale_joint_state_latches_safe() {
        let mut r = rig("stalejs");
        r.joints(MS, js(&q0()));
        r.cycle(&tick(0, 2 * MS));
        let bound = Safety::default().joint_state_max_age_ms * MS;
        r.cycle(&tick(1, MS + bound));
        assert!(!r.health.is_safe(), "at the bound is still fresh");
        let (cmd, palm) = r.cycle(&tick(2, MS + bound + 1));
        assert_eq!(
            r.health.safe_reason(),
            Some((SafeReason::StaleInput, JOINT_STATE))
        );
        assert_eq!(cmd.q_dot_ref, [0.0; 6]);
        assert!(palm.is_none());
    }

    #[test]
    fn missing_inputs_trip_after_the_grace_only() {
        let mut r = rig("missing");
        let grace = Safety::default().startup_grace_ms * MS;
        r.cycle(&tick(0, 10 * MS));
        r.joints(20 * MS, js(&q0()));
        r.cycle(&tick(1, 20 * MS));
        // joint state fresh all along, the goal never comes
        r.joints(10 * MS + grace, js(&q0()));
        r.cycle(&tick(2, 10 * MS + grace));
        assert!(!r.health.is_safe(), "within the grace");
        r.joints(12 * MS + grace, js(&q0()));
        r.cycle(&tick(3, 12 * MS + grace));
        assert_eq!(
            r.health.safe_reason(),
            Some((SafeReason::MissingInput, PALM_GOAL))
        );
    }

    #[test]
    fn a_goal_with_a_broken_quaternion_is_out_of_range() {
        let mut r = rig("quat");
        r.joints(MS, js(&q0()));
        let (_, palm) = r.cycle(&tick(0, 2 * MS));
        let mut g = goal_near(&palm.unwrap());
        g.pose.orientation = [0.0; 4];
        r.goal(3 * MS, g);
        r.joints(3 * MS, js(&q0()));
        let (cmd, _) = r.cycle(&tick(1, 4 * MS));
        assert_eq!(
            r.health.safe_reason(),
            Some((SafeReason::OutOfRange, PALM_GOAL))
        );
        assert_eq!(cmd.q_dot_ref, [0.0; 6]);
    }
}
