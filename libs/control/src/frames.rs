//! Rigid-body velocity maps: the body Jacobian J_b at the contact points (2.5)-(2.7), its
//! time derivative (2.88), the velocity transfer S_pb between two frames on one link
//! (4.26), (4.56), its linear restriction (4.59), and the goal-frame integration (4.29).
//!
//! Twists are (v, w), linear first: v is the velocity of the frame origin, w the angular
//! velocity, both projected on the same frame as the position vectors given.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, OMatrix, Rotation3, SMatrix, Translation3, U6, UnitQuaternion,
    Vector3, Vector6,
};

/// The cross-product matrix [v x] (skew-symmetric), so that `skew(a) * b == a.cross(&b)`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The body Jacobian J_b of a rigid object at `H` contact points (2.6).
///
/// Stored as the difference vectors s_i = x_i - x (contact point minus object origin),
/// projected on the frame in which twists are given. Row block i is [I_3 | -[s_i x]],
/// so `x_i_dot = v + w x s_i` (2.5). No dense 3H x 6 matrix is built per cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyJacobian<const H: usize> {
    /// s_i = x_i - x, m, in the frame of the twists.
    pub s: [Vector3<f64>; H],
}

impl<const H: usize> BodyJacobian<H> {
    /// J_b from the difference vectors s_i = x_i - x (2.6).
    pub fn new(s: [Vector3<f64>; H]) -> Self {
        Self { s }
    }

    /// J_b(R) = R^(h) G R^(2)T (2.7): s_i = R sigma_i, with sigma_i the constant contact
    /// points in the object frame `<b>`.
    pub fn from_rotation(r: &Rotation3<f64>, sigma: &[Vector3<f64>; H]) -> Self {
        Self {
            s: std::array::from_fn(|i| r * sigma[i]),
        }
    }

    /// Contact point velocities X_dot = J_b q_b_dot (2.5), m/s.
    pub fn apply(&self, twist: &Vector6<f64>) -> [Vector3<f64>; H] {
        let v = twist.fixed_rows::<3>(0).into_owned();
        let w = twist.fixed_rows::<3>(3).into_owned();
        std::array::from_fn(|i| v + w.cross(&self.s[i]))
    }

    /// Wrench reduction to the object origin, J_b^T F = col(f, tau) (2.8).
    pub fn transpose_apply(&self, forces: &[Vector3<f64>; H]) -> Vector6<f64> {
        let mut f = Vector3::zeros();
        let mut tau = Vector3::zeros();
        for (s, fi) in self.s.iter().zip(forces) {
            f += fi;
            tau += s.cross(fi);
        }
        crate::errors::stack(&f, &tau)
    }

    /// Row block i, [I_3 | -[s_i x]] (2.6).
    pub fn block(&self, i: usize) -> SMatrix<f64, 3, 6> {
        let mut m = SMatrix::<f64, 3, 6>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        m.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-skew(&self.s[i])));
        m
    }

    /// The dense 3H x 6 matrix. Allocates: for analysis and tests, not for the cycle.
    pub fn dense(&self) -> OMatrix<f64, nalgebra::Dyn, U6> {
        let mut m = OMatrix::<f64, nalgebra::Dyn, U6>::zeros(3 * H);
        for i in 0..H {
            m.fixed_view_mut::<3, 6>(3 * i, 0).copy_from(&self.block(i));
        }
        m
    }

    /// The time derivative J_b_dot for the object angular velocity `w` (2.88): row block i
    /// is [0_3 | -[s_i_dot x]] with s_i_dot = [w x] R sigma_i = w x s_i.
    pub fn derivative(&self, w: &Vector3<f64>) -> BodyJacobianRate<H> {
        BodyJacobianRate {
            s_dot: std::array::from_fn(|i| w.cross(&self.s[i])),
        }
    }
}

/// The time derivative J_b_dot of a [`BodyJacobian`] (2.88).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyJacobianRate<const H: usize> {
    /// s_i_dot = w x s_i, m/s, in the frame of the twists.
    pub s_dot: [Vector3<f64>; H],
}

impl<const H: usize> BodyJacobianRate<H> {
    /// J_b_dot q_b_dot: w x s_i_dot per contact (the linear blocks of J_b_dot are zero).
    pub fn apply(&self, twist: &Vector6<f64>) -> [Vector3<f64>; H] {
        let w = twist.fixed_rows::<3>(3).into_owned();
        std::array::from_fn(|i| w.cross(&self.s_dot[i]))
    }

    /// The dense 3H x 6 matrix. Allocates: for analysis and tests, not for the cycle.
    pub fn dense(&self) -> OMatrix<f64, nalgebra::Dyn, U6> {
        let mut m = OMatrix::<f64, nalgebra::Dyn, U6>::zeros(3 * H);
        for i in 0..H {
            m.fixed_view_mut::<3, 3>(3 * i, 3)
                .copy_from(&(-skew(&self.s_dot[i])));
        }
        m
    }
}

/// Velocity transfer S_pb between two frames on the same rigid link (4.26):
/// `[I_3, [r x]; 0, I_3]` with r = O_b - O_p, so that the twist of `<p>` is S_pb times the
/// twist of `<b>` (v_p = v_b + w x (O_p - O_b)). The same matrix with r = O_t - O_p is
/// S_tp of (4.56).
pub fn velocity_transfer(r: &Vector3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::identity();
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(r));
    m
}

/// S_pb applied to a twist without building the matrix: (v + r x w, w), r = O_b - O_p.
pub fn transfer_twist(r: &Vector3<f64>, twist: &Vector6<f64>) -> Vector6<f64> {
    let v = twist.fixed_rows::<3>(0).into_owned();
    let w = twist.fixed_rows::<3>(3).into_owned();
    crate::errors::stack(&(v + r.cross(&w)), &w)
}

/// Linear Jacobian at a point P from the full Jacobian of a frame `<e>` on the same link
/// (4.59): J_L = [I_3, [r x]] J_e with r = O_e - P.
pub fn linear_jacobian_at<const N: usize>(
    j_e: &SMatrix<f64, 6, N>,
    r: &Vector3<f64>,
) -> SMatrix<f64, 3, N> {
    j_e.fixed_rows::<3>(0) + skew(r) * j_e.fixed_rows::<3>(3)
}

/// Jacobian of another frame on the same link, J_p = S_tp J_t (4.56), r = O_t - O_p.
pub fn transfer_jacobian<const N: usize>(
    j_t: &SMatrix<f64, 6, N>,
    r: &Vector3<f64>,
) -> SMatrix<f64, 6, N> {
    let mut j = *j_t;
    let lin = j_t.fixed_rows::<3>(0) + skew(r) * j_t.fixed_rows::<3>(3);
    j.fixed_rows_mut::<3>(0).copy_from(&lin);
    j
}

/// One step of the goal-frame integration (4.29) for a twist (v, w) held over `dt` s:
/// x <- x + v dt, R <- exp([w dt x]) R. The rotation is composed as unit quaternions and
/// renormalized every step, so R stays orthonormal over any number of steps.
pub fn integrate_pose(pose: &Isometry3<f64>, twist: &Vector6<f64>, dt: f64) -> Isometry3<f64> {
    let v = twist.fixed_rows::<3>(0).into_owned();
    let w = twist.fixed_rows::<3>(3).into_owned();
    let dq = UnitQuaternion::from_scaled_axis(w * dt);
    let q = UnitQuaternion::new_normalize((dq * pose.rotation).into_inner());
    Isometry3::from_parts(Translation3::from(pose.translation.vector + v * dt), q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skew_is_cross() {
        let a = Vector3::new(0.3, -1.2, 2.0);
        let b = Vector3::new(-0.7, 0.1, 0.4);
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-15);
    }

    #[test]
    fn body_jacobian_dense_matches_apply() {
        let jb = BodyJacobian::new([
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.0, 0.2, 0.0),
            Vector3::new(0.0, 0.0, -0.3),
        ]);
        let t = Vector6::new(0.1, 0.2, 0.3, -0.4, 0.5, 0.6);
        let dense = jb.dense() * t;
        let blocks = jb.apply(&t);
        for (i, b) in blocks.iter().enumerate() {
            assert!((dense.fixed_rows::<3>(3 * i) - b).norm() < 1e-15);
        }
        // Duality (2.8): F . (J_b t) == (J_b^T F) . t
        let f = [
            Vector3::new(1.0, 2.0, 3.0),
            Vector3::new(-1.0, 0.5, 0.0),
            Vector3::new(0.0, 0.0, 2.0),
        ];
        let lhs: f64 = f.iter().zip(blocks.iter()).map(|(a, b)| a.dot(b)).sum();
        assert!((lhs - jb.transpose_apply(&f).dot(&t)).abs() < 1e-14);
    }

    #[test]
    fn transfer_matches_rigid_motion() {
        let r = Vector3::new(0.2, -0.1, 0.05);
        let t = Vector6::new(0.1, 0.2, 0.3, -0.4, 0.5, 0.6);
        assert!((velocity_transfer(&r) * t - transfer_twist(&r, &t)).norm() < 1e-15);
    }
}
