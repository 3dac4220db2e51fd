//! Robot descriptions, kinematics, dynamics and tendon maps of the PUMA 260 + DIST-Hand: the
//! one source of geometry, inertia and tendon routing that every controller and the plant read.
//!
//! - [`Chain`]: a serial chain of revolute joints with [`Chain::fk`], the geometric
//!   [`Chain::jacobian`] (rows 0..3 linear velocity of the end-frame origin, rows 3..6 angular
//!   velocity, base frame), its time derivative [`Chain::jacobian_dot`] (2.85)-(2.87), the point
//!   Jacobian [`Chain::jacobian_at_point`] (4.59) and its [`JointLimit`]s; [`transfer`] is the
//!   velocity transfer matrix S of (4.26), (4.56).
//! - [`puma260`]: the arm's DH model, base -> flange.
//! - [`HandArm::load`] / [`HandArm::load_shipped`]: the URDF + TOML of `robots/`, validated;
//!   a [`HandArm`] holds the arm chain, the tool offset of (4.55), the four finger chains
//!   (palm -> fingertip contact point), the fingertip radius, per-finger [`FingerTendons`]
//!   (A, B of (4.61)-(4.62), stiffness, pretension, the pretension direction of (4.79)-(4.83)),
//!   the [`MotorModel`] and the 22-DOF dynamics [`Tree`].
//! - [`Tree`]: RNEA ([`Tree::rnea`]) and CRBA ([`Tree::mass_matrix`]) over the whole tree, body
//!   poses, energies; all per-cycle calls use a preallocated [`TreeWorkspace`].
//! - [`cli`]: the `handarm-model` command line (check, fk, jacobian, gravity, mass).
//!
//! Every error is a [`ModelError`] naming file, element and defect; the plausible range of
//! every physical figure is in [`bounds`].
pub mod bounds;
pub mod chain;
pub mod cli;
pub mod description;
pub mod error;
pub mod puma;
pub mod tendons;
pub mod tree;

pub use chain::{Chain, Dh, JointLimit, guard_position_limits, linear_transfer, skew, transfer};
pub use description::{FINGER_NAMES, HandArm, shipped_toml, shipped_urdf};
pub use error::ModelError;
pub use puma::puma260;
pub use tendons::{FingerTendons, MotorModel};
pub use tree::{Body, RigidInertia, Tree, TreeWorkspace};

#[cfg(test)]
mod tests;
