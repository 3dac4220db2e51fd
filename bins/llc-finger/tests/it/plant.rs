//! Finger I as the tests play it (the testkit's LLC harness): joints that follow
//! `finger/<I>/joint_vel_ref` exactly, the start posture and a reachable contact point.

use handarm_llc_finger::{FingerCore, FingerVector, process_name};
use handarm_model::HandArm;
use handarm_msgs::{FingerJointState, FingerJointVelRef, FingertipRef, Header};
use handarm_testkit::llc::{KinematicPlant, LlcBinary};
use nalgebra::Vector3;

/// The kinematic finger `I`; every command must be finger `I`'s.
pub(crate) struct Finger<const I: usize>;

impl<const I: usize> KinematicPlant<4> for Finger<I> {
    type Task = FingerCore;

    fn joint_state(q: &FingerVector, qd: &FingerVector) -> FingerJointState {
        FingerJointState::new(Header::default(), I as u32, q, qd)
    }

    fn velocity(cmd: &FingerJointVelRef) -> FingerVector {
        assert_eq!(cmd.finger, I as u32, "a command for another finger");
        cmd.q_dot_ref_vec()
    }
}

/// The `llc-finger --finger i` binary, i the finger of the law it sets up (`core`).
pub(crate) fn binary(core: &FingerCore) -> LlcBinary<'_, FingerCore> {
    LlcBinary {
        exe: env!("CARGO_BIN_EXE_llc-finger"),
        args: vec!["--finger".to_owned(), core.finger().to_string()],
        name: process_name(core.finger()),
        task: core,
    }
}

/// The start posture.
pub(crate) fn q0() -> FingerVector {
    FingerVector::new(0.0, 0.2, 0.3, 0.2)
}

/// A reachable contact-point ref of finger `i` at rest: the tip at q0 + (0.1, 0.2, 0.15, 0.1).
pub(crate) fn reference(model: &HandArm, i: usize) -> FingertipRef {
    let q = q0() + FingerVector::new(0.1, 0.2, 0.15, 0.1);
    let x = model.fingers[i].fk(&q).translation.vector;
    FingertipRef::new(Header::default(), i as u32, &x, &Vector3::zeros())
}
