//! Robot descriptions, kinematics, dynamics and tendon maps of the PUMA 260 + DIST-Hand.
//!
//! - [`Chain`]: a serial chain of revolute joints with [`Chain::fk`], the geometric
//!   [`Chain::jacobian`] (rows: linear then angular velocity, base frame), its time
//!   derivative [`Chain::jacobian_dot`] (2.85)-(2.87), the point Jacobian
//!   [`Chain::jacobian_at_point`] (4.59) and [`JointLimit`]s; [`transfer`] is S of (4.26).
//! - [`puma260`]: the arm's DH model, base -> flange.
pub mod chain;
pub mod error;
pub mod puma;

pub use chain::{Chain, Dh, JointLimit, linear_transfer, skew, transfer};
pub use error::ModelError;
pub use puma::puma260;

#[cfg(test)]
mod tests;
