//! The grasp force from the load: how hard each fingertip must press so that the object
//! stays in the hand through every planned motion, and whether this hand can press that
//! hard.
//!
//! - [`plan`]: robot-independent. From the object's mass and inertia (the task's prior),
//!   the contact points and normals, the accelerations of every planned coordinated
//!   segment, gravity, and the friction coefficient and safety factor the task assumes,
//!   the motion forces `F_m` (the least-norm contact forces that carry the load, (2.96)),
//!   and the internal forces `Phi = gamma g(F_m) Psi_o_bar` ((2.99)-(2.105)) that keep
//!   every contact force inside its friction cone with margin `(gamma - 1) g(F_m)`.
//!   The normal component of `Phi` is each finger's normal force ref.
//! - [`capacity`]: where mlc-master looks at the hand (the arm's reach is
//!   [`crate::arm_reach`]). For each grasping finger at its contact posture, the largest
//!   multiple of its worst planned contact force that its tendons can transmit
//!   (`tau = J_L^T F = -A^T f`, (4.63)) with every tendon tense and every motor within its
//!   stall torque (less a headroom for the VLLC's loops). A task whose force exceeds it is
//!   refused before anything moves.
//!
//! The sequencer ramps the normal force refs in once the fingertips are on the surface and
//! keeps them through the loaded grasp; llc-finger's force loop realises them from the
//! tendon tensions ([`handarm_control::force`]).

pub mod capacity;
pub mod plan;

pub use capacity::{Capacity, FingerCapacity, check_capacity};
pub use plan::{GraspPlan, plan_grasp};

/// The shipped thesis task, for the tests of this module.
#[cfg(test)]
pub(crate) fn thesis_task() -> crate::Task {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tasks/thesis.toml");
    crate::Task::load(&path).unwrap()
}
