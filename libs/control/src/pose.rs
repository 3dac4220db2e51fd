//! Object pose in the palm frame from the grasping fingertips.
//!
//! - Three fingertips, (4.12)-(4.23): an intermediate frame `<b'>` = {t, w, n} on the
//!   triangle P1 P2 P3 is built both from the constant contact points sigma_i (object
//!   frame) and from the measured fingertips (palm frame); the rotation is
//!   pR_b = pR_b' (bR_b')^T (4.22) and the origin follows from (4.16)-(4.20).
//! - All h >= 3 fingertips, least squares: minimise sum_i |R sigma_i + x - P_i|^2 over
//!   rigid motions (Kabsch/Horn fit by a 3x3 SVD), the default when h > 3, since it
//!   averages the measurement noise of every fingertip.
//!
//! The triple used by the three-point method is the one of largest triangle area among
//! the sigma_i, chosen once when the grasp is set.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::ControlError;

/// Which estimate [`GraspGeometry::estimate`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseMethod {
    /// three-point method for h = 3, least squares for h > 3 (default).
    #[default]
    Auto,
    /// always the three-point method (4.12)-(4.23) on the best-conditioned triple.
    ThreePoint,
    /// always the least-squares fit over all fingertips.
    LeastSquares,
}

/// Minimum |v1 x v2| (m^2) of a fingertip triangle: below it the plane (4.14) is undefined.
pub const MIN_TRIANGLE_CROSS: f64 = 1e-10;

/// The constant grasp: contact points sigma_i on the object, object frame `<b>` (m), and what
/// the estimate precomputes from them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspGeometry<const H: usize> {
    /// sigma_i, contact point i in the object frame `<b>`, m.
    pub sigma: [Vector3<f64>; H],
    /// indices of the triple used by the three-point method.
    triple: [usize; 3],
    /// bR_b' of (4.15): columns t, w, n of the triple in `<b>`.
    r_b_bp: Matrix3<f64>,
    /// coefficients a, b, k of (4.17)-(4.19).
    abk: Vector3<f64>,
    /// centroid of the sigma_i.
    sigma_mean: Vector3<f64>,
}

/// Frame {t, w, n} of (4.12)-(4.14)/(4.21) as the columns of a rotation matrix, or None if
/// the triangle is degenerate (the cross-product norm is returned alongside).
fn triangle_frame(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    p3: &Vector3<f64>,
) -> (Option<Matrix3<f64>>, f64) {
    let v1 = p2 - p1; // (4.13)
    let v2 = p3 - p1;
    let c = v1.cross(&v2);
    let cn = c.norm();
    if cn.is_nan() || cn < MIN_TRIANGLE_CROSS {
        return (None, cn);
    }
    let n = c / cn;
    let t = v1 / v1.norm();
    let w = n.cross(&t);
    (Some(Matrix3::from_columns(&[t, w, n])), cn)
}

impl<const H: usize> GraspGeometry<H> {
    /// Set the grasp from the contact points sigma_i (object frame, m). Errors if H < 3,
    /// if a sigma_i is non-finite, or if all triples are collinear.
    pub fn new(sigma: [Vector3<f64>; H]) -> Result<Self, ControlError> {
        if H < 3 {
            return Err(ControlError::TooFewFingertips { got: H });
        }
        if !sigma.iter().all(|s| s.iter().all(|x| x.is_finite())) {
            return Err(ControlError::NonFinite { what: "sigma" });
        }
        // Best-conditioned triple: largest |v1 x v2|.
        let mut best = ([0, 1, 2], -1.0);
        for i in 0..H {
            for j in i + 1..H {
                for k in j + 1..H {
                    let cn = (sigma[j] - sigma[i]).cross(&(sigma[k] - sigma[i])).norm();
                    if cn > best.1 {
                        best = ([i, j, k], cn);
                    }
                }
            }
        }
        let [i, j, k] = best.0;
        let (frame, cn) = triangle_frame(&sigma[i], &sigma[j], &sigma[k]);
        let r_b_bp = frame.ok_or(ControlError::DegenerateFingertips {
            frame: "object",
            first: i,
            second: j,
            third: k,
            cross_norm: cn,
        })?;
        // (4.17)-(4.19), all in <b>; sigma_1 there is P1 - x with x the object origin (0).
        let s1 = sigma[i];
        let (t, w, n) = (r_b_bp.column(0), r_b_bp.column(1), r_b_bp.column(2));
        let kk = s1.dot(&n);
        let inplane = -s1 + n * kk;
        let abk = Vector3::new(inplane.dot(&t), inplane.dot(&w), kk);
        let sigma_mean = sigma.iter().sum::<Vector3<f64>>() / H as f64;
        Ok(Self {
            sigma,
            triple: best.0,
            r_b_bp,
            abk,
            sigma_mean,
        })
    }

    /// Indices of the fingertip triple used by the three-point method.
    pub fn triple(&self) -> [usize; 3] {
        self.triple
    }

    /// Reference mutual distances d_ij = |sigma_j - sigma_i| (4.4), m.
    pub fn distance(&self, i: usize, j: usize) -> f64 {
        (self.sigma[j] - self.sigma[i]).norm()
    }

    /// Contact point positions pT_b sigma_i (4.11), in the frame of `pose`.
    pub fn contact_points(&self, pose: &Isometry3<f64>) -> [Vector3<f64>; H] {
        std::array::from_fn(|i| pose * nalgebra::Point3::from(self.sigma[i])).map(|p| p.coords)
    }

    /// Object pose pT_b (4.23) from the measured fingertips `tips` (palm frame, m).
    pub fn estimate(
        &self,
        tips: &[Vector3<f64>; H],
        method: PoseMethod,
    ) -> Result<Isometry3<f64>, ControlError> {
        if !tips.iter().all(|s| s.iter().all(|x| x.is_finite())) {
            return Err(ControlError::NonFinite { what: "fingertips" });
        }
        match method {
            PoseMethod::ThreePoint => self.three_point(tips),
            PoseMethod::LeastSquares => self.least_squares(tips),
            PoseMethod::Auto if H > 3 => self.least_squares(tips),
            PoseMethod::Auto => self.three_point(tips),
        }
    }

    /// Three-point method (4.12)-(4.23) on [`Self::triple`].
    pub fn three_point(&self, tips: &[Vector3<f64>; H]) -> Result<Isometry3<f64>, ControlError> {
        let [i, j, k] = self.triple;
        let (frame, cn) = triangle_frame(&tips[i], &tips[j], &tips[k]);
        let r_p_bp = frame.ok_or(ControlError::DegenerateFingertips {
            frame: "measured",
            first: i,
            second: j,
            third: k,
            cross_norm: cn,
        })?; // (4.21)
        let r = r_p_bp * self.r_b_bp.transpose(); // (4.22)
        let (t, w, n) = (r_p_bp.column(0), r_p_bp.column(1), r_p_bp.column(2));
        let x = tips[i] + t * self.abk.x + w * self.abk.y - n * self.abk.z; // (4.20)
        Ok(isometry(&r, &x))
    }

    /// Least-squares rigid fit over all H fingertips (Kabsch: SVD of the 3x3 covariance).
    pub fn least_squares(&self, tips: &[Vector3<f64>; H]) -> Result<Isometry3<f64>, ControlError> {
        let p_mean = tips.iter().sum::<Vector3<f64>>() / H as f64;
        let mut cov = Matrix3::zeros();
        for (s, p) in self.sigma.iter().zip(tips) {
            cov += (p - p_mean) * (s - self.sigma_mean).transpose();
        }
        // cov = sum (p_i - p)(s_i - s)^T = U S V^T; R = U diag(1, 1, det(U V^T)) V^T.
        let svd = cov.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return Err(ControlError::SvdNoConvergence {
                what: "fingertip covariance",
            });
        };
        let sv = svd.singular_values;
        // Rank < 2 means collinear fingertips: the rotation about their line is unknown.
        let mut order = [0usize, 1, 2];
        order.sort_by(|a, b| sv[*b].total_cmp(&sv[*a]));
        let second = sv[order[1]];
        if second.is_nan() || second <= MIN_TRIANGLE_CROSS {
            let [a, b, c] = self.triple;
            return Err(ControlError::DegenerateFingertips {
                frame: "measured",
                first: a,
                second: b,
                third: c,
                cross_norm: second,
            });
        }
        let mut d = Matrix3::identity();
        if (u * v_t).determinant() < 0.0 {
            // flip the direction of the smallest singular value
            d[(order[2], order[2])] = -1.0;
        }
        let r = u * d * v_t;
        let x = p_mean - r * self.sigma_mean;
        Ok(isometry(&r, &x))
    }
}

/// Isometry from a (numerically) orthonormal matrix and a translation.
fn isometry(r: &Matrix3<f64>, x: &Vector3<f64>) -> Isometry3<f64> {
    let rot = Rotation3::from_matrix_unchecked(*r);
    Isometry3::from_parts(
        Translation3::from(*x),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collinear_grasp_is_refused() {
        let g = GraspGeometry::new([
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(2.0, 0.0, 0.0),
        ]);
        assert!(matches!(g, Err(ControlError::DegenerateFingertips { .. })));
    }

    #[test]
    fn identity_pose_from_sigma() {
        let s = [
            Vector3::new(0.03, 0.0, 0.01),
            Vector3::new(-0.02, 0.025, 0.0),
            Vector3::new(-0.01, -0.03, -0.01),
            Vector3::new(0.0, 0.0, 0.04),
        ];
        let g = GraspGeometry::new(s).unwrap();
        for m in [PoseMethod::ThreePoint, PoseMethod::LeastSquares] {
            let p = g.estimate(&s, m).unwrap();
            assert!(p.translation.vector.norm() < 1e-14, "{m:?}");
            assert!(p.rotation.angle() < 1e-7, "{m:?}");
        }
    }
}
