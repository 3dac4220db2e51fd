//! Pose errors between a frame and its goal: position error d (2.20), rotation error rho
//! by the Versors Lemma (2.21)-(2.22) with the small-angle branch (2.56)-(2.58), and the
//! rate of rho by (2.74) (the axis rate of (2.61)-(2.72) in closed form) and by (2.76).
//!
//! Conventions: every vector is projected on the base frame `<0>`; rho is the axis-angle
//! vector of the rotation `R R_a^T` that carries the goal attitude `R_a` onto the actual
//! attitude `R`, with angle in [0, pi]. The global error is e = col(d, rho) (2.24),
//! linear part first, like every twist in this crate.
//!
//! Branches (decided on |sin theta| as in (2.58)):
//! - regular, |sin theta| >= eps: exact rho = u theta from the Versors Lemma;
//! - small angle, |sin theta| < eps and cos theta > 0: rho ~ u sin theta (2.57), whose
//!   error |theta - sin theta| <= eps^3 / 6;
//! - near pi, |sin theta| < eps and cos theta < 0: the Versors Lemma's u sin theta
//!   vanishes while rho does not; the axis comes from the symmetric part of `R R_a^T`
//!   (which is `cos theta I + (1 - cos theta) u u^T`), its sign from u sin theta. The
//!   thesis does not treat this case.

use nalgebra::{Isometry3, Matrix3, Rotation3, Vector3, Vector6};

/// Default threshold eps on |sin theta| of (2.58).
pub const DEFAULT_SIN_EPS: f64 = 1e-6;

/// Position error d = x - x_a (2.20), m, base frame.
pub fn position_error(x: &Vector3<f64>, x_a: &Vector3<f64>) -> Vector3<f64> {
    x - x_a
}

/// Which formula produced rho (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RotationBranch {
    /// |sin theta| >= eps: rho = u theta exactly, rate by (2.74).
    Regular,
    /// |sin theta| < eps, theta near 0: rho ~ u sin theta (2.57), rate by (2.76).
    SmallAngle,
    /// |sin theta| < eps, theta near pi: axis from the symmetric part, rate by (2.74).
    NearPi,
}

/// The rotation error of `R` with respect to `R_a` and the by-products the rate needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationError {
    /// rho, rad, base frame: axis-angle vector of `R R_a^T` (2.21); u sin theta in the
    /// small-angle branch (2.57).
    pub rho: Vector3<f64>,
    /// unit rotation axis u (2.56), base frame; zero in the small-angle branch when
    /// the rotation is exactly the identity.
    pub axis: Vector3<f64>,
    /// rotation angle theta in [0, pi], rad.
    pub theta: f64,
    /// u sin theta, from the first Versors Lemma equation (2.22).
    pub u_sin: Vector3<f64>,
    /// alpha = 1 + 2 cos theta, from the second Versors Lemma equation (2.22), (2.77).
    pub alpha: f64,
    /// which formula produced rho.
    pub branch: RotationBranch,
}

/// Rotation error by the Versors Lemma (2.22), branching on |sin theta| < eps (2.58).
///
/// `r` is the actual attitude R (columns i_b, j_b, k_b), `r_a` the goal attitude R_a
/// (columns i_a, j_a, k_a), both rotations from their frame to `<0>`. `eps` is the
/// threshold of (2.58) (use [`DEFAULT_SIN_EPS`]).
///
/// # Examples
///
/// ```
/// use handarm_control::errors::{DEFAULT_SIN_EPS, RotationBranch, rotation_error};
/// use nalgebra::{Rotation3, Vector3};
///
/// // the actual attitude is the goal turned by 0.3 rad about z: rho = 0.3 z (2.21)
/// let goal = Rotation3::from_euler_angles(0.1, -0.2, 0.4);
/// let actual = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3) * goal;
/// let e = rotation_error(&actual, &goal, DEFAULT_SIN_EPS);
/// assert!((e.rho - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
/// assert!((e.theta - 0.3).abs() < 1e-12);
/// assert_eq!(e.branch, RotationBranch::Regular);
/// ```
pub fn rotation_error(r: &Rotation3<f64>, r_a: &Rotation3<f64>, eps: f64) -> RotationError {
    let b = r.matrix();
    let a = r_a.matrix();
    // (2.22): sum_k a_k x b_k = 2 u sin(theta); sum_k a_k . b_k = 1 + 2 cos(theta).
    let mut two_u_sin = Vector3::zeros();
    let mut alpha = 0.0;
    for k in 0..3 {
        let ak = a.column(k);
        let bk = b.column(k);
        two_u_sin += ak.cross(&bk);
        alpha += ak.dot(&bk);
    }
    let u_sin = 0.5 * two_u_sin;
    let sin = u_sin.norm();
    let cos = (0.5 * (alpha - 1.0)).clamp(-1.0, 1.0);
    // atan2 keeps full precision of theta over the whole range [0, pi].
    let theta = sin.atan2(cos);
    if sin >= eps {
        let axis = u_sin / sin;
        RotationError {
            rho: axis * theta,
            axis,
            theta,
            u_sin,
            alpha,
            branch: RotationBranch::Regular,
        }
    } else if cos > 0.0 {
        let axis = if sin > 0.0 {
            u_sin / sin
        } else {
            Vector3::zeros()
        };
        RotationError {
            rho: u_sin,
            axis,
            theta,
            u_sin,
            alpha,
            branch: RotationBranch::SmallAngle,
        }
    } else {
        // R R_a^T = sum_k b_k a_k^T; its symmetric part is cos(theta) I + (1 - cos) u u^T.
        let rel = b * a.transpose();
        let sym = 0.5 * (rel + rel.transpose());
        let uu = (sym - Matrix3::identity() * cos) / (1.0 - cos);
        // The column with the largest diagonal entry is the best-conditioned multiple of u.
        let mut best = 0;
        for k in 1..3 {
            if uu[(k, k)] > uu[(best, best)] {
                best = k;
            }
        }
        let mut axis = uu.column(best).into_owned();
        let n = axis.norm();
        axis /= n;
        if axis.dot(&u_sin) < 0.0 {
            axis = -axis;
        }
        RotationError {
            rho: axis * theta,
            axis,
            theta,
            u_sin,
            alpha,
            branch: RotationBranch::NearPi,
        }
    }
}

/// Time derivative of rho, base frame, rad/s.
///
/// `w` is the angular velocity omega of the actual frame, `w_a` that of the goal
/// (omega*), both in `<0>`. `err` must come from [`rotation_error`] on the same `r`, `r_a`.
///
/// - Regular and near-pi branches, (2.74): rho_dot = u_dot theta + u u^T (omega - omega*),
///   theta_dot = u^T (omega - omega*) (2.73). The axis rate u_dot is the solution of
///   (2.66)-(2.72) (see [`axis_rate_by_2_72`]), computed here in closed form because the
///   thesis' system (2.70) has condition number ~ 1/theta^2: solved by (2.72) it loses
///   all precision for small angles above eps (measured: rho_dot off by 0.46 rad/s at
///   theta = 2e-6). With Omega = omega - R R*^T omega* (the angular velocity of R R*^T)
///   and Omega_perp its part orthogonal to u,
///   `theta u_dot = (theta / 2) cot(theta / 2) Omega_perp - (theta / 2) u x Omega`,
///   well conditioned on the whole (0, pi].
/// - Small-angle branch, (2.76):
///   rho~_dot = 1/2 (alpha I - R R*^T)(omega - omega*) + 1/2 (R* R^T - R R*^T) omega*.
pub fn rotation_error_rate(
    r: &Rotation3<f64>,
    r_a: &Rotation3<f64>,
    err: &RotationError,
    w: &Vector3<f64>,
    w_a: &Vector3<f64>,
) -> Vector3<f64> {
    let rm = r.matrix();
    let ram = r_a.matrix();
    let rel = rm * ram.transpose();
    match err.branch {
        RotationBranch::SmallAngle => {
            0.5 * (Matrix3::identity() * err.alpha - rel) * (w - w_a)
                + 0.5 * (rel.transpose() - rel) * w_a
        }
        RotationBranch::Regular | RotationBranch::NearPi => {
            let u = err.axis;
            let half = 0.5 * err.theta;
            let omega = w - rel * w_a;
            let theta_dot = u.dot(&(w - w_a)); // (2.73), equal to u . omega
            let omega_perp = omega - u * u.dot(&omega);
            let theta_u_dot =
                omega_perp * (half * half.cos() / half.sin()) - u.cross(&omega) * half;
            theta_u_dot + u * theta_dot // (2.74)
        }
    }
}

/// The axis rate u_dot (base frame) as the thesis computes it, (2.61)-(2.72): `*u = R^T u`
/// (2.61) and `*u_dot` from `[(I - R_ba); *u^T] *u_dot = [R^T (omega* - omega) x *u; 0]`
/// by the left pseudoinverse (2.72), `R_ba = R^T R_a`; then u_dot = R *u_dot + omega x u.
///
/// The thesis writes `*u_dot + [omega x] u` in (2.64), leaving the projection R of
/// `*u_dot` onto `<0>` implicit; it is explicit here. Ill-conditioned for small theta (see
/// [`rotation_error_rate`], which uses the equivalent closed form); kept as the reference
/// the closed form is tested against. Returns None if theta = 0 (u undefined).
pub fn axis_rate_by_2_72(
    r: &Rotation3<f64>,
    r_a: &Rotation3<f64>,
    axis: &Vector3<f64>,
    w: &Vector3<f64>,
    w_a: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let rm = r.matrix();
    let u_star = rm.transpose() * axis; // (2.61)
    let r_ba = rm.transpose() * r_a.matrix();
    // (2.70)-(2.71): A (4x3), b (4); solve by (A^T A)^-1 A^T b (2.72).
    let i_minus = Matrix3::identity() - r_ba;
    let rhs = (rm.transpose() * (w_a - w)).cross(&u_star);
    let ata = i_minus.transpose() * i_minus + u_star * u_star.transpose();
    let atb = i_minus.transpose() * rhs; // the fourth row of b is 0
    let u_star_dot = ata.try_inverse()? * atb;
    Some(rm * u_star_dot + w.cross(axis)) // (2.64), projected on <0>
}

/// Global pose error e = col(d, rho) (2.24) of `actual` with respect to `goal`, both poses
/// of a frame in `<0>`; linear part first, m and rad.
pub fn pose_error(actual: &Isometry3<f64>, goal: &Isometry3<f64>, eps: f64) -> Vector6<f64> {
    let d = position_error(&actual.translation.vector, &goal.translation.vector);
    let rot = rotation_error(
        &actual.rotation.to_rotation_matrix(),
        &goal.rotation.to_rotation_matrix(),
        eps,
    );
    stack(&d, &rot.rho)
}

/// col(top, bottom) of two 3-vectors, the (v, w) layout of every twist in this crate.
pub fn stack(top: &Vector3<f64>, bottom: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(top.x, top.y, top.z, bottom.x, bottom.y, bottom.z)
}

/// The linear (first three) and angular (last three) parts of a twist or error.
pub fn split(v: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        v.fixed_rows::<3>(0).into_owned(),
        v.fixed_rows::<3>(3).into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_is_zero_error() {
        let r = Rotation3::identity();
        let e = rotation_error(&r, &r, DEFAULT_SIN_EPS);
        assert_eq!(e.branch, RotationBranch::SmallAngle);
        assert!(e.rho.norm() < 1e-15);
    }

    #[test]
    fn exactly_pi_about_z() {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        let e = rotation_error(&r, &Rotation3::identity(), DEFAULT_SIN_EPS);
        assert_eq!(e.branch, RotationBranch::NearPi);
        assert!((e.theta - std::f64::consts::PI).abs() < 1e-12);
        assert!((e.axis.z.abs() - 1.0).abs() < 1e-12);
    }
}
