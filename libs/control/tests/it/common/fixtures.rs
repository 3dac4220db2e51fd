//! Plants and parameters that the tests and the benches of the crate share, so that a
//! bench times what a test checks.

use std::f64::consts::FRAC_PI_2;

use handarm_control::vllc::{JointMap, MotorMap, PidGains, VllcGains, VllcParams};
use handarm_model::{Chain, Dh, JointLimit};

/// A DIST-Hand-like finger: abduction joint, then three flexion joints of 45, 30 and 20 mm
/// (standard DH), 3 rad/s on every joint.
pub(crate) fn finger() -> Chain<4> {
    let lim = |lower: f64, upper: f64| JointLimit {
        lower,
        upper,
        velocity: 3.0,
        effort: 1.0,
    };
    let dh = |a: f64, alpha: f64| Dh { a, alpha, d: 0.0 };
    Chain::from_dh(
        [
            dh(0.01, FRAC_PI_2),
            dh(0.045, 0.0),
            dh(0.03, 0.0),
            dh(0.02, 0.0),
        ],
        [lim(-0.5, 0.5), lim(-0.2, 1.5), lim(0.0, 1.6), lim(0.0, 1.4)],
    )
}

/// VLLC parameters of an n+1 routing on joints 2-4 plus the T5/T6 pair of joint 1 (the
/// structure of `vllc_law.rs`'s routings), with 20 kN/m tendons and a full PID.
pub(crate) fn vllc_params() -> VllcParams {
    #[rustfmt::skip]
    let a = JointMap::from_row_slice(&[
        0.0, 0.006, 0.005, 0.004,
        0.0, -0.006, 0.005, 0.004,
        0.0, 0.0, -0.005, 0.004,
        0.0, 0.0, 0.0, -0.004,
        0.006, 0.0, 0.0, 0.0,
        -0.006, 0.0, 0.0, 0.0,
    ]);
    // motors: M1 -> T1, M2 -> T4, M3 -> T3, M4 -> T2, M5 -> T5 (+) and T6 (-)
    let mut b = MotorMap::zeros();
    for (m, t) in [(0, 0), (1, 3), (2, 2), (3, 1), (4, 4)] {
        b[(t, m)] = 0.008;
    }
    b[(5, 4)] = -0.008;
    let gains = VllcGains {
        lambda: 20.0,
        hold_gain: 20.0,
        pid: PidGains {
            kff: 0.5,
            kp: 0.5,
            ki: 5.0,
            kd: 0.01,
            derivative_filter: 0.002,
            u_max: 5.0,
        },
    };
    VllcParams::new(a, b, [2.0e4; 6], [5.0, 5.0, 10.0, 20.0, 5.0, 5.0], gains)
        .expect("a valid routing")
}
