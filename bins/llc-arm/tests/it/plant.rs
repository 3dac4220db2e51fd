//! The arm as the tests play it (the testkit's LLC harness): joints that follow
//! `arm/joint_vel_ref` exactly, the start posture and a reachable palm goal.

use handarm_llc_arm::{ArmCore, PROCESS_NAME};
use handarm_model::HandArm;
use handarm_msgs::{ArmJointState, ArmJointVelRef, Header, PalmGoal, Pose, Twist};
use handarm_testkit::llc::{KinematicPlant, LlcBinary};
use nalgebra::Vector6;

/// The kinematic arm.
pub(crate) struct Arm;

impl KinematicPlant<6> for Arm {
    type Task = ArmCore;

    fn joint_state(q: &Vector6<f64>, qd: &Vector6<f64>) -> ArmJointState {
        ArmJointState::new(Header::default(), q, qd)
    }

    fn velocity(cmd: &ArmJointVelRef) -> Vector6<f64> {
        cmd.q_dot_ref_vec()
    }
}

/// The `llc-arm` binary with the law it sets up.
pub(crate) fn binary(core: &ArmCore) -> LlcBinary<'_, ArmCore> {
    LlcBinary {
        exe: env!("CARGO_BIN_EXE_llc-arm"),
        args: Vec::new(),
        name: PROCESS_NAME.to_owned(),
        task: core,
    }
}

/// The start posture.
pub(crate) fn q0() -> Vector6<f64> {
    Vector6::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2)
}

/// A reachable palm goal at rest: the palm pose at q0 + (0.05, -0.1, 0.1, 0.05, -0.05, 0.1)
/// (about 3 cm and 0.15 rad from the start).
pub(crate) fn goal(model: &HandArm) -> PalmGoal {
    let q = q0() + Vector6::new(0.05, -0.1, 0.1, 0.05, -0.05, 0.1);
    PalmGoal {
        header: Header::default(),
        pose: Pose::from(&model.palm_chain().fk(&q)),
        twist: Twist::default(),
    }
}
