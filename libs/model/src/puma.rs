//! The PUMA 260 arm as a standard-DH chain (MEAM 520 course model), base -> flange.
//!
//! The same numbers are in `robots/handarm.urdf` (test `urdf_arm_matches_puma260` holds
//! them together).

use std::f64::consts::PI;

use crate::chain::{Chain, Dh, JointLimit};

/// DH rows (a, alpha, d) of the PUMA 260, metres and radians.
pub const PUMA260_DH: [Dh; 6] = [
    Dh {
        a: 0.0,
        alpha: PI / 2.0,
        d: 0.3302,
    },
    Dh {
        a: 0.2032,
        alpha: 0.0,
        d: -0.0635,
    },
    Dh {
        a: 0.0,
        alpha: -PI / 2.0,
        d: -0.0635,
    },
    Dh {
        a: 0.0,
        alpha: PI / 2.0,
        d: 0.2032,
    },
    Dh {
        a: 0.0,
        alpha: -PI / 2.0,
        d: 0.0,
    },
    Dh {
        a: 0.0,
        alpha: 0.0,
        d: 0.0635,
    },
];

/// Joint limits of the arm. Ranges are the PUMA 560 ones of the Robotics Toolbox model
/// (same joint conventions); speeds and torques are chosen for a PUMA 260-sized arm.
pub const PUMA260_LIMITS: [JointLimit; 6] = [
    JointLimit {
        lower: -160.0 * PI / 180.0,
        upper: 160.0 * PI / 180.0,
        velocity: 2.0,
        effort: 20.0,
    },
    JointLimit {
        lower: -45.0 * PI / 180.0,
        upper: 225.0 * PI / 180.0,
        velocity: 2.0,
        effort: 40.0,
    },
    JointLimit {
        lower: -225.0 * PI / 180.0,
        upper: 45.0 * PI / 180.0,
        velocity: 2.0,
        effort: 20.0,
    },
    JointLimit {
        lower: -110.0 * PI / 180.0,
        upper: 170.0 * PI / 180.0,
        velocity: 3.0,
        effort: 5.0,
    },
    JointLimit {
        lower: -100.0 * PI / 180.0,
        upper: 100.0 * PI / 180.0,
        velocity: 3.0,
        effort: 5.0,
    },
    JointLimit {
        lower: -266.0 * PI / 180.0,
        upper: 266.0 * PI / 180.0,
        velocity: 3.0,
        effort: 5.0,
    },
];

/// The PUMA 260 arm, base frame 0 -> flange (DH frame 6).
pub fn puma260() -> Chain<6> {
    Chain::from_dh(PUMA260_DH, PUMA260_LIMITS)
}
