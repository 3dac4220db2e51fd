//! Regularized (damped) pseudoinverse by SVD (4.42)-(4.52), with per-singular-value damping
//! factors k_i(s_i) of raised-cosine shape (Fig. 4.8), and an optional joint-space weight W.
//!
//! For J (M x N) and weight W = Sigma^T Sigma (4.38), the weighted Jacobian
//! J_bar = J Sigma^-1 is decomposed as U S V^T (4.45); the regularized inverse is
//! J_bar* = V S* U^T (4.50) with s_i* = s_i / (s_i^2 + k_i(s_i)) (4.49), and the joint
//! velocity is q_dot = Sigma^-1 J_bar* X_dot (4.52). With every k_i = 0 and W = I this is
//! the Moore-Penrose pseudoinverse (4.40), (4.42).
//!
//! Everything is fixed-size: no allocation per call.

use nalgebra::allocator::Allocator;
use nalgebra::{
    Const, DefaultAllocator, DimDiff, DimMin, DimMinimum, DimSub, SMatrix, SVD, SVector, U1,
};
use serde::Deserialize;

use crate::ControlError;

/// Damping factor shape of Fig. 4.8: k(s) = k_min + (k_max - k_min) (1 + cos(pi s / s_max)) / 2
/// for s < s_max, and k_min for s >= s_max.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Damping {
    /// k_M = k(0), the damping at the singularity, in units of s^2 (default 1e-4, which
    /// with s_max = 0.01 caps the gain s / (s^2 + k) at about 1 / (2 sqrt(k_M)) = 50
    /// near s = 0 and about 57 overall).
    pub k_max: f64,
    /// the small floor k(s) for s >= s_max (default 1e-12: Moore-Penrose to 1e-8
    /// relative for s >= s_max).
    pub k_min: f64,
    /// s_M, the singular value below which damping starts (default 0.01; the PUMA 260
    /// Jacobian, metres and radians, has its smallest singular value ~0.1 |q5| near the
    /// wrist singularity and ~0.02-0.03 in ordinary postures).
    pub s_max: f64,
}

impl Default for Damping {
    fn default() -> Self {
        Self {
            k_max: 1e-4,
            k_min: 1e-12,
            s_max: 0.01,
        }
    }
}

impl Damping {
    /// No damping at all: the exact Moore-Penrose pseudoinverse (for full-rank matrices).
    pub const NONE: Self = Self {
        k_max: 0.0,
        k_min: 0.0,
        s_max: 0.0,
    };

    /// Check the ranges: 0 <= k_min <= k_max, s_max >= 0, all finite.
    pub fn validate(&self) -> Result<(), ControlError> {
        if !(self.k_max.is_finite() && self.k_min.is_finite() && self.s_max.is_finite()) {
            return Err(ControlError::InvalidConfig {
                field: "damping",
                reason: "k_max, k_min and s_max must be finite",
            });
        }
        if self.k_min < 0.0 || self.k_max < self.k_min {
            return Err(ControlError::InvalidConfig {
                field: "damping",
                reason: "need 0 <= k_min <= k_max",
            });
        }
        if self.s_max < 0.0 {
            return Err(ControlError::InvalidConfig {
                field: "damping.s_max",
                reason: "must be >= 0",
            });
        }
        Ok(())
    }

    /// The damping factor k_i(s_i) of Fig. 4.8.
    pub fn factor(&self, s: f64) -> f64 {
        if s >= self.s_max {
            self.k_min
        } else {
            let c = (std::f64::consts::PI * s / self.s_max).cos();
            self.k_min + (self.k_max - self.k_min) * 0.5 * (1.0 + c)
        }
    }

    /// The regularized inverse singular value s* = s / (s^2 + k(s)) (4.49); 0 for s = 0.
    pub fn inverse_gain(&self, s: f64) -> f64 {
        let den = s * s + self.factor(s);
        if den > 0.0 { s / den } else { 0.0 }
    }

    /// An upper bound of s / (s^2 + k(s)) over s >= 0, i.e. of the 2-norm of J_bar*.
    ///
    /// Sampled on [0, s_max] (where the sup lies when k_max > 0) and bounded by
    /// 1 / s_max beyond; infinite without damping. Not for the cycle (a few hundred samples).
    pub fn gain_bound(&self) -> f64 {
        if self.k_max <= 0.0 || self.s_max <= 0.0 {
            return f64::INFINITY;
        }
        let n = 2000;
        let mut sup = 1.0 / self.s_max;
        for i in 0..=n {
            let s = self.s_max * i as f64 / n as f64;
            sup = sup.max(self.inverse_gain(s));
        }
        // The sampled sup may miss the peak by a tiny amount; be conservative.
        sup * 1.001
    }
}

/// Joint-space weight W = Sigma^T Sigma (4.37)-(4.38), stored as Sigma^-1 and Sigma.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weight<const N: usize> {
    /// Sigma^-1 (upper triangular), maps z_dot to q_dot.
    pub sigma_inv: SMatrix<f64, N, N>,
    /// Sigma (upper triangular), maps q_dot to z_dot.
    pub sigma: SMatrix<f64, N, N>,
}

impl<const N: usize> Weight<N> {
    /// From a symmetric positive definite W, by Cholesky W = L L^T, Sigma = L^T.
    pub fn new(w: &SMatrix<f64, N, N>) -> Result<Self, ControlError> {
        if !w.iter().all(|x| x.is_finite()) {
            return Err(ControlError::NonFinite { what: "weight W" });
        }
        if (w - w.transpose()).amax() > 1e-12 * w.amax().max(1.0) {
            return Err(ControlError::InvalidConfig {
                field: "weight",
                reason: "W must be symmetric",
            });
        }
        let chol = w.cholesky().ok_or(ControlError::InvalidConfig {
            field: "weight",
            reason: "W must be positive definite",
        })?;
        let sigma = chol.l().transpose();
        let sigma_inv = sigma.try_inverse().ok_or(ControlError::InvalidConfig {
            field: "weight",
            reason: "W must be positive definite",
        })?;
        Ok(Self { sigma_inv, sigma })
    }

    /// A diagonal weight W = diag(w), every w_i > 0.
    pub fn diagonal(w: &SVector<f64, N>) -> Result<Self, ControlError> {
        if w.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(ControlError::InvalidConfig {
                field: "weight",
                reason: "diagonal weights must be finite and > 0",
            });
        }
        Ok(Self {
            sigma_inv: SMatrix::from_diagonal(&w.map(|x| 1.0 / x.sqrt())),
            sigma: SMatrix::from_diagonal(&w.map(f64::sqrt)),
        })
    }
}

/// The result of one regularized pseudo-inversion of J (M x N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegularizedPinv<const M: usize, const N: usize> {
    /// Sigma^-1 J_bar* (N x M): q_dot = pinv * X_dot (4.52).
    pub pinv: SMatrix<f64, N, M>,
    /// Projector on the null space of J: J * null_projector = 0 (to rounding), for
    /// secondary tasks. Sigma^-1 (I - V V^T) Sigma over all min(M, N) right singular
    /// vectors, so directions that are merely damped are excluded too.
    pub null_projector: SMatrix<f64, N, N>,
    /// smallest singular value of J_bar.
    pub min_singular_value: f64,
    /// how many singular values lie below s_max (are damped).
    pub damped: usize,
}

impl<const M: usize, const N: usize> RegularizedPinv<M, N>
where
    Const<M>: DimMin<Const<N>>,
    DimMinimum<Const<M>, Const<N>>: DimSub<U1>,
    DefaultAllocator: Allocator<DimDiff<DimMinimum<Const<M>, Const<N>>, U1>>
        + Allocator<DimMinimum<Const<M>, Const<N>>, Const<N>>
        + Allocator<Const<M>, DimMinimum<Const<M>, Const<N>>>
        + Allocator<DimMinimum<Const<M>, Const<N>>>,
{
    /// Regularized pseudoinverse of `j` (4.43)-(4.50), weighted by `weight` if given
    /// (4.44), (4.52). Errors on non-finite input or SVD failure.
    ///
    /// # Examples
    ///
    /// ```
    /// use handarm_control::pinv::{Damping, RegularizedPinv};
    /// use nalgebra::{SMatrix, SVector};
    ///
    /// // a 3 x 4 Jacobian, every singular value above s_max: nothing is damped, J J* = I
    /// let j = SMatrix::<f64, 3, 4>::new(
    ///     0.20, 0.08, 0.04, 0.0,
    ///     0.0, 0.16, 0.12, 0.08,
    ///     0.04, 0.0, 0.08, 0.12,
    /// );
    /// let p = RegularizedPinv::new(&j, &Damping::default(), None).unwrap();
    /// assert_eq!(p.damped, 0);
    /// let x_dot = SVector::<f64, 3>::new(0.01, -0.02, 0.005);
    /// // (exact up to the floor k_min of the damping: Moore-Penrose to 1e-8 relative)
    /// assert!((j * p.apply(&x_dot) - x_dot).norm() < 1e-9 * x_dot.norm());
    /// // the secondary task's projector stays in the null space of J
    /// assert!((j * p.null_projector).norm() < 1e-12);
    /// ```
    pub fn new(
        j: &SMatrix<f64, M, N>,
        damping: &Damping,
        weight: Option<&Weight<N>>,
    ) -> Result<Self, ControlError> {
        if !j.iter().all(|x| x.is_finite()) {
            return Err(ControlError::NonFinite { what: "Jacobian" });
        }
        let j_bar = match weight {
            Some(w) => j * w.sigma_inv,
            None => *j,
        };
        // Unordered: the damping is per singular value, no sorting needed.
        let svd = SVD::try_new_unordered(j_bar, true, true, f64::EPSILON, 500).ok_or(
            ControlError::SvdNoConvergence {
                what: "weighted Jacobian",
            },
        )?;
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return Err(ControlError::SvdNoConvergence {
                what: "weighted Jacobian",
            });
        };
        let mut pinv = SMatrix::<f64, N, M>::zeros();
        let mut vvt = SMatrix::<f64, N, N>::zeros();
        let mut min_sv = f64::INFINITY;
        let mut damped = 0;
        for (i, &s) in svd.singular_values.iter().enumerate() {
            min_sv = min_sv.min(s);
            if s < damping.s_max {
                damped += 1;
            }
            let g = damping.inverse_gain(s); // (4.49)
            let v = v_t.row(i).transpose();
            pinv += (v * g) * u.column(i).transpose(); // (4.50)
            vvt += v * v.transpose();
        }
        let proj_bar = SMatrix::<f64, N, N>::identity() - vvt;
        let (pinv, null_projector) = match weight {
            Some(w) => (w.sigma_inv * pinv, w.sigma_inv * proj_bar * w.sigma),
            None => (pinv, proj_bar),
        };
        Ok(Self {
            pinv,
            null_projector,
            min_singular_value: if min_sv.is_finite() { min_sv } else { 0.0 },
            damped,
        })
    }

    /// q_dot = Sigma^-1 J_bar* X_dot (4.51)-(4.52).
    pub fn apply(&self, x_dot: &SVector<f64, M>) -> SVector<f64, N> {
        self.pinv * x_dot
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raised_cosine_shape() {
        let d = Damping::default();
        assert!((d.factor(0.0) - d.k_max).abs() < 1e-18);
        assert!((d.factor(d.s_max) - d.k_min).abs() < 1e-18);
        assert!((d.factor(10.0 * d.s_max) - d.k_min).abs() < 1e-18);
        // monotone non-increasing on [0, s_max]
        let mut prev = f64::INFINITY;
        for i in 0..=100 {
            let k = d.factor(d.s_max * i as f64 / 100.0);
            assert!(k <= prev);
            prev = k;
        }
    }

    #[test]
    fn singular_matrix_gives_bounded_inverse() {
        let j =
            SMatrix::<f64, 3, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let d = Damping::default();
        let p = RegularizedPinv::new(&j, &d, None).unwrap();
        assert_eq!(p.damped, 1);
        assert!(p.pinv.norm() < 2.0);
        assert!((j * p.null_projector).amax() < 1e-12);
    }
}
