//! Rotation error rho by the Versors Lemma (2.22), (2.56)-(2.58) against the axis-angle
//! vector of R R_a^T, in every branch; rho-dot (2.74), (2.76) and J_b-dot (2.88) against
//! finite differences.

use std::f64::consts::PI;

use crate::common::{axis, config, rotation, vec3};
use handarm_control::errors::{
    DEFAULT_SIN_EPS, RotationBranch, rotation_error, rotation_error_rate,
};
use handarm_control::frames::BodyJacobian;
use nalgebra::{Rotation3, Vector3, Vector6};
use proptest::prelude::*;

/// R(t) = exp([w t]) R: the attitude after time t at constant angular velocity w (base frame).
fn advance(r: &Rotation3<f64>, w: &Vector3<f64>, t: f64) -> Rotation3<f64> {
    Rotation3::new(w * t) * r
}

/// Central finite difference of rho along (w, w_a); eps chosen by the caller.
fn rho_fd(
    r: &Rotation3<f64>,
    r_a: &Rotation3<f64>,
    w: &Vector3<f64>,
    w_a: &Vector3<f64>,
    eps: f64,
    h: f64,
) -> Vector3<f64> {
    let p = rotation_error(&advance(r, w, h), &advance(r_a, w_a, h), eps).rho;
    let m = rotation_error(&advance(r, w, -h), &advance(r_a, w_a, -h), eps).rho;
    (p - m) / (2.0 * h)
}

proptest! {
    #![proptest_config(config(256, 0x5eed_0001))]

    /// Regular branch: rho is exactly theta u of R R_a^T.
    #[test]
    fn rho_regular_is_axis_angle(r_a in rotation(), u in axis(), theta in 1e-4..(PI - 1e-4)) {
        let rel = Rotation3::from_axis_angle(&u, theta);
        let r = rel * r_a;
        let e = rotation_error(&r, &r_a, DEFAULT_SIN_EPS);
        prop_assert_eq!(e.branch, RotationBranch::Regular);
        let expected = u.into_inner() * theta;
        prop_assert!((e.rho - expected).norm() < 1e-9, "rho {:?} expected {:?}", e.rho, expected);
        prop_assert!((e.rho - (r * r_a.inverse()).scaled_axis()).norm() < 1e-7);
    }

    /// Small-angle branch (2.57): u sin(theta), within theta^3 / 6 of the axis-angle vector.
    #[test]
    fn rho_small_angle(r_a in rotation(), u in axis(), theta in 0.0..0.9e-6) {
        let r = Rotation3::from_axis_angle(&u, theta) * r_a;
        let e = rotation_error(&r, &r_a, DEFAULT_SIN_EPS);
        prop_assert_eq!(e.branch, RotationBranch::SmallAngle);
        prop_assert!((e.rho - u.into_inner() * theta).norm() < 1e-15);
    }

    /// Near pi (|sin theta| < eps, cos < 0): the axis from the symmetric part; exp(rho)
    /// reproduces R R_a^T and |rho| = theta. Up to theta = pi exactly.
    #[test]
    fn rho_near_pi(r_a in rotation(), u in axis(), delta in 0.0..0.9e-6, exact in any::<bool>()) {
        let theta = if exact { PI } else { PI - delta };
        let rel = Rotation3::from_axis_angle(&u, theta);
        let r = rel * r_a;
        let e = rotation_error(&r, &r_a, DEFAULT_SIN_EPS);
        prop_assert_eq!(e.branch, RotationBranch::NearPi);
        prop_assert!((e.rho.norm() - theta).abs() < 1e-9);
        let back = Rotation3::new(e.rho);
        prop_assert!((back.matrix() - (r * r_a.inverse()).matrix()).amax() < 1e-9);
        // the axis is +-u; away from exactly pi its sign must be the one of u sin(theta)
        prop_assert!((e.axis.dot(&u).abs() - 1.0).abs() < 1e-9);
        if !exact && delta > 1e-8 {
            prop_assert!(e.axis.dot(&u) > 0.0);
        }
    }

    /// Across the branch switch near pi (both branches): rho is continuous, exact axis-angle.
    #[test]
    fn rho_around_the_pi_switch(r_a in rotation(), u in axis(), delta in 0.0..1e-3) {
        let theta = PI - delta;
        let r = Rotation3::from_axis_angle(&u, theta) * r_a;
        let e = rotation_error(&r, &r_a, DEFAULT_SIN_EPS);
        prop_assert!((e.rho.norm() - theta).abs() < 1e-9);
        prop_assert!((Rotation3::new(e.rho).matrix() - (r * r_a.inverse()).matrix()).amax() < 1e-9);
    }

    /// (2.74) against finite differences, regular branch.
    #[test]
    fn rho_dot_regular(r_a in rotation(), u in axis(), theta in 0.05..(PI - 0.05),
                       w in vec3(1.0), w_a in vec3(1.0)) {
        let r = Rotation3::from_axis_angle(&u, theta) * r_a;
        let e = rotation_error(&r, &r_a, DEFAULT_SIN_EPS);
        let rate = rotation_error_rate(&r, &r_a, &e, &w, &w_a);
        let fd = rho_fd(&r, &r_a, &w, &w_a, DEFAULT_SIN_EPS, 1e-6);
        prop_assert!((rate - fd).norm() < 1e-6 * (1.0 + fd.norm()), "rate {:?} fd {:?}", rate, fd);
        // the (2.27) identity behind every Lyapunov argument: rho . rho_dot = rho . (w - w_a)
        prop_assert!((e.rho.dot(&rate) - e.rho.dot(&(w - w_a))).abs() < 1e-9);
    }

    /// (2.76) against finite differences of u sin(theta), small-angle branch.
    #[test]
    fn rho_dot_small_angle(r_a in rotation(), u in axis(), theta in 0.0..5e-3,
                           w in vec3(1.0), w_a in vec3(1.0)) {
        let eps = 1e-2;
        let r = Rotation3::from_axis_angle(&u, theta) * r_a;
        let e = rotation_error(&r, &r_a, eps);
        prop_assert_eq!(e.branch, RotationBranch::SmallAngle);
        let rate = rotation_error_rate(&r, &r_a, &e, &w, &w_a);
        let fd = rho_fd(&r, &r_a, &w, &w_a, eps, 1e-6);
        prop_assert!((rate - fd).norm() < 1e-7 * (1.0 + fd.norm()), "rate {:?} fd {:?}", rate, fd);
    }

    /// (2.74) with the near-pi axis against finite differences.
    #[test]
    fn rho_dot_near_pi(r_a in rotation(), u in axis(), delta in 1e-4..5e-3,
                       w in vec3(1.0), w_a in vec3(1.0)) {
        let eps = 1e-2;
        let r = Rotation3::from_axis_angle(&u, PI - delta) * r_a;
        let e = rotation_error(&r, &r_a, eps);
        prop_assert_eq!(e.branch, RotationBranch::NearPi);
        let rate = rotation_error_rate(&r, &r_a, &e, &w, &w_a);
        let fd = rho_fd(&r, &r_a, &w, &w_a, eps, 1e-7);
        prop_assert!((rate - fd).norm() < 1e-4 * (1.0 + fd.norm()), "rate {:?} fd {:?}", rate, fd);
    }

    /// J_b-dot (2.88) against a finite difference of J_b(R(t)) (2.7) at constant twist.
    #[test]
    fn body_jacobian_rate(r in rotation(), s0 in vec3(0.1), s1 in vec3(0.1), s2 in vec3(0.1),
                          v in vec3(1.0), w in vec3(2.0)) {
        let sigma = [s0, s1, s2];
        let twist = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        let h = 1e-6;
        let jp = BodyJacobian::from_rotation(&advance(&r, &w, h), &sigma).apply(&twist);
        let jm = BodyJacobian::from_rotation(&advance(&r, &w, -h), &sigma).apply(&twist);
        let rate = BodyJacobian::from_rotation(&r, &sigma).derivative(&w).apply(&twist);
        for ((ri, p), m) in rate.iter().zip(&jp).zip(&jm) {
            let fd = (p - m) / (2.0 * h);
            prop_assert!((ri - fd).norm() < 1e-7, "{:?} vs {:?}", ri, fd);
        }
        let dense = BodyJacobian::from_rotation(&r, &sigma).derivative(&w).dense() * twist;
        for (i, ri) in rate.iter().enumerate() {
            prop_assert!((dense.fixed_rows::<3>(3 * i) - ri).norm() < 1e-12);
        }
    }
}

proptest! {
    #![proptest_config(config(256, 0x5eed_0007))]

    /// Small angles in the regular branch (theta just above eps = 1e-6): (2.74) stays exact
    /// (the thesis' (2.72) solve would lose all digits here).
    #[test]
    fn rho_dot_regular_small_angles(r_a in rotation(), u in axis(), log_theta in -5.7..-1.0f64,
                                    w in vec3(1.0), w_a in vec3(1.0)) {
        let theta = 10f64.powf(log_theta);
        let r = Rotation3::from_axis_angle(&u, theta) * r_a;
        let e = rotation_error(&r, &r_a, DEFAULT_SIN_EPS);
        prop_assert_eq!(e.branch, RotationBranch::Regular);
        let rate = rotation_error_rate(&r, &r_a, &e, &w, &w_a);
        let h = theta * 1e-3;
        let fd = rho_fd(&r, &r_a, &w, &w_a, DEFAULT_SIN_EPS, h);
        prop_assert!((rate - fd).norm() < 1e-6 * (1.0 + fd.norm()), "theta {}: rate {:?} fd {:?}", theta, rate, fd);
    }

    /// The closed form of the axis rate equals the thesis' (2.66)-(2.72) solution where
    /// that one is well conditioned.
    #[test]
    fn axis_rate_closed_form_equals_2_72(r_a in rotation(), u in axis(), theta in 0.1..(PI - 0.1),
                                         w in vec3(1.0), w_a in vec3(1.0)) {
        let r = Rotation3::from_axis_angle(&u, theta) * r_a;
        let e = rotation_error(&r, &r_a, DEFAULT_SIN_EPS);
        let rate = rotation_error_rate(&r, &r_a, &e, &w, &w_a);
        let u_dot = handarm_control::errors::axis_rate_by_2_72(&r, &r_a, &e.axis, &w, &w_a).unwrap();
        let thesis = u_dot * e.theta + e.axis * e.axis.dot(&(w - w_a)); // (2.74)
        prop_assert!((rate - thesis).norm() < 1e-9 * (1.0 + rate.norm()));
    }
}
