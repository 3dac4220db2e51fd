//! Fingertip force from the tendons and the grasp-force loop of one finger.
//!
//! The DIST-Hand has no fingertip force sensor: what it measures is the tendons. Their
//! tensions f (4.65) apply the joint torques `tau = -A^T f` (4.63); in a quasi-static
//! grasp these balance the contact force through the finger's Jacobian, `tau = J_L^T F`
//! ((2.26): the fingertip pushes the object with F, the object pushes back with -F), so the
//! force the fingertip applies is the least-squares solution [`tip_force`],
//! `F = (J_L J_L^T + lambda^2 I)^-1 J_L tau`, with a small damping against a singular
//! posture. Gravity on the phalanges, joint friction and the tendons' model error make
//! `J_L^+T tau` read a force with the finger free; [`ForceLoop`] tares it while no contact
//! normal is given (the hand open) and holds the tare from the moment one is (the hand
//! closing on the object, before it touches).
//!
//! The loop realises a normal force ref `N_ref` along the contact normal `n` (inward, palm
//! frame) on a position-controlled finger: it moves the fingertip's position ref along `n` by
//! the offset `s`, `s_dot = k (N_ref - n . F)` (rate- and range-limited), so the finger
//! presses the contact until the tendons say the force is there. The position loops below
//! it (4.58), (4.84) stay what they are. The tendons stretch before the fingertip moves, so
//! the fingertip can trail the offset by a lot while the motors wind the tension up; the
//! offset is kept within `max_lead` of where the fingertip is along the normal, so that it
//! does not run ahead (and overshoot once the fingertip catches up, or strike a surface it
//! has not reached yet).
//!
//! # Examples
//!
//! ```
//! use handarm_control::force::{ForceLoop, ForceLoopConfig};
//! use nalgebra::Vector3;
//!
//! let mut force = ForceLoop::new(ForceLoopConfig::default()).unwrap();
//! let n = Vector3::x();
//! // a contact of 2000 N/m: the force is the stiffness times the offset
//! let mut f = Vector3::zeros();
//! // where the fingertip is along the normal: here it follows the offset at once
//! let s_tip = |f: &Vector3<f64>| f.x / 2000.0;
//! for _ in 0..5000 {
//!     let s = force.step(&f, &n, 1.0, s_tip(&f), 2e-3).squeeze;
//!     f = n * (2000.0 * s).max(0.0);
//! }
//! assert!((f.x - 1.0).abs() < 1e-3, "1 N reached: {f}");
//! ```

use nalgebra::{Matrix3, SMatrix, Vector3, Vector4};
use serde::Deserialize;

use crate::ControlError;

/// Damping lambda^2 of [`tip_force`], m^2: negligible against `J_L J_L^T` of a finger a few
/// centimetres long (its eigenvalues are 1e-4 m^2 and more away from a singular posture).
pub const TIP_FORCE_DAMPING: f64 = 1e-8;

/// The force a fingertip applies, N (same frame as the Jacobian's rows), from the joint
/// torques `tau` (N m) of its tendons: the least-squares solution of `J_L^T F = tau`,
/// `F = (J_L J_L^T + lambda^2 I)^-1 J_L tau` ((2.26), (4.63)).
///
/// # Examples
///
/// ```
/// use handarm_control::force::tip_force;
/// use nalgebra::{SMatrix, Vector3};
///
/// let j = SMatrix::<f64, 3, 4>::new(
///     0.0, 0.05, 0.03, 0.01,
///     0.04, 0.0, 0.0, 0.0,
///     0.0, -0.02, 0.03, 0.02,
/// );
/// let f = Vector3::new(1.0, -0.5, 2.0);
/// let tau = j.transpose() * f;
/// assert!((tip_force(&j, &tau) - f).norm() < 1e-4);
/// ```
pub fn tip_force(jacobian: &SMatrix<f64, 3, 4>, tau: &Vector4<f64>) -> Vector3<f64> {
    let jjt = jacobian * jacobian.transpose() + Matrix3::identity() * TIP_FORCE_DAMPING;
    let rhs = jacobian * tau;
    jjt.cholesky()
        .map(|c| c.solve(&rhs))
        .unwrap_or_else(Vector3::zeros)
}

/// Gains and limits of [`ForceLoop`] (`[force]` of llc-finger's config).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceLoopConfig {
    /// k of `s_dot = k (N_ref - N)`, m/(N s) (default 3e-3: with a contact of 2000 N/m
    /// in series, a loop of 6 rad/s, below the fingertip position loop's 10 rad/s; the
    /// finger's own compliance in series makes it slower still).
    pub gain: f64,
    /// largest |s|, m (default 0.004: twice what 3 N needs on a 2000 N/m contact).
    pub max_squeeze: f64,
    /// largest |s_dot|, m/s (default 0.01).
    pub max_rate: f64,
    /// time constant of the low-pass on the measured force, s (default 0.01).
    pub filter_s: f64,
    /// time constant of the tare's average while no force is commanded, s (default 0.05).
    pub tare_s: f64,
    /// largest lead of the offset over the fingertip's own displacement along the normal,
    /// m (default 0.0005: 1 N on a 2000 N/m contact).
    pub max_lead: f64,
}

impl Default for ForceLoopConfig {
    fn default() -> Self {
        Self {
            gain: 3e-3,
            max_squeeze: 0.004,
            max_rate: 0.01,
            filter_s: 0.01,
            tare_s: 0.05,
            max_lead: 5e-4,
        }
    }
}

impl ForceLoopConfig {
    /// Every value finite and within its range.
    pub fn validate(&self) -> Result<(), ControlError> {
        let check = |ok: bool, field: &'static str, reason: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(ControlError::InvalidConfig { field, reason })
            }
        };
        check(
            self.gain.is_finite() && self.gain > 0.0 && self.gain <= 0.1,
            "force.gain",
            "must be in (0, 0.1] m/(N s)",
        )?;
        check(
            self.max_squeeze.is_finite() && self.max_squeeze > 0.0 && self.max_squeeze <= 0.02,
            "force.max_squeeze",
            "must be in (0, 0.02] m",
        )?;
        check(
            self.max_rate.is_finite() && self.max_rate > 0.0 && self.max_rate <= 0.1,
            "force.max_rate",
            "must be in (0, 0.1] m/s",
        )?;
        check(
            self.filter_s.is_finite() && (0.0..=1.0).contains(&self.filter_s),
            "force.filter_s",
            "must be in [0, 1] s",
        )?;
        check(
            self.tare_s.is_finite() && self.tare_s > 0.0 && self.tare_s <= 10.0,
            "force.tare_s",
            "must be in (0, 10] s",
        )?;
        check(
            self.max_lead.is_finite() && self.max_lead > 0.0 && self.max_lead <= 0.01,
            "force.max_lead",
            "must be in (0, 0.01] m",
        )
    }
}

/// What one [`ForceLoop::step`] gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLoopOutput {
    /// offset of the position ref along the normal, m (0 without a force ref)
    pub squeeze: f64,
    /// the fingertip force, tare removed, filtered, N
    pub force: Vector3<f64>,
    /// its component along the normal, N (0 without a normal)
    pub normal_force: f64,
}

/// The grasp-force loop of one finger: tare, filter, and the offset `s` along the normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLoop {
    config: ForceLoopConfig,
    squeeze: f64,
    filtered: Option<Vector3<f64>>,
    tare: Option<Vector3<f64>>,
}

impl ForceLoop {
    /// A loop at rest (no tare yet).
    pub fn new(config: ForceLoopConfig) -> Result<Self, ControlError> {
        config.validate()?;
        Ok(Self {
            config,
            squeeze: 0.0,
            filtered: None,
            tare: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ForceLoopConfig {
        &self.config
    }

    /// The offset along the normal, m.
    pub fn squeeze(&self) -> f64 {
        self.squeeze
    }

    /// One step of period `dt` (s) with the raw fingertip force `raw` (N, from
    /// [`tip_force`]), the inward contact normal `normal` (unit, or zero), the normal force
    /// ref `n_ref` (N) and where the fingertip is along the normal relative to its position
    /// ref, `along` (m). Without a normal the tare follows the raw force; with one it is
    /// held. Without a ref (`n_ref <= 0` or no normal) the offset is zero.
    pub fn step(
        &mut self,
        raw: &Vector3<f64>,
        normal: &Vector3<f64>,
        n_ref: f64,
        along: f64,
        dt: f64,
    ) -> ForceLoopOutput {
        let c = self.config;
        let raw = if raw.iter().all(|x| x.is_finite()) {
            *raw
        } else {
            self.filtered.unwrap_or_else(Vector3::zeros)
        };
        let a = if c.filter_s > 0.0 {
            (dt / (c.filter_s + dt)).min(1.0)
        } else {
            1.0
        };
        let filtered = match self.filtered {
            Some(f) => f + (raw - f) * a,
            None => raw,
        };
        self.filtered = Some(filtered);
        let norm = normal.norm();
        let closing = (0.5..=1.5).contains(&norm);
        let active = n_ref.is_finite() && n_ref > 0.0 && closing;
        if !closing || self.tare.is_none() {
            let b = (dt / (c.tare_s + dt)).min(1.0);
            self.tare = Some(match self.tare {
                Some(t) => t + (filtered - t) * b,
                None => filtered,
            });
        }
        if !active {
            self.squeeze = 0.0;
        }
        let force = filtered - self.tare.unwrap_or_else(Vector3::zeros);
        let (normal_force, squeeze) = if active {
            let n = normal / norm;
            let measured = n.dot(&force);
            let rate = (c.gain * (n_ref - measured)).clamp(-c.max_rate, c.max_rate);
            let along = if along.is_finite() { along } else { 0.0 };
            self.squeeze = (self.squeeze + rate * dt)
                .clamp(along - c.max_lead, along + c.max_lead)
                .clamp(-c.max_squeeze, c.max_squeeze);
            (measured, self.squeeze)
        } else {
            (0.0, 0.0)
        };
        ForceLoopOutput {
            squeeze,
            force,
            normal_force,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tare_removes_what_the_free_finger_reads() {
        let mut f = ForceLoop::new(ForceLoopConfig::default()).unwrap();
        let bias = Vector3::new(0.1, -0.05, 0.2);
        let n = Vector3::y();
        for _ in 0..1000 {
            f.step(&bias, &Vector3::zeros(), 0.0, 0.0, 2e-3);
        }
        // closing (a normal, no force yet): a touch is not tared away
        for _ in 0..1000 {
            let out = f.step(&(bias + n * 0.2), &n, 0.0, 0.0, 2e-3);
            assert_eq!(out.squeeze, 0.0);
        }
        let out = f.step(&(bias + n * 0.5), &n, 1.0, 0.0, 2e-3);
        // the first active step sees part of the step through the filter
        assert!(out.normal_force > 0.0 && out.normal_force <= 0.5 + 1e-12);
        for _ in 0..100 {
            f.step(&(bias + n * 0.5), &n, 1.0, 0.0, 2e-3);
        }
        let out = f.step(&(bias + n * 0.5), &n, 1.0, 0.0, 2e-3);
        assert!((out.normal_force - 0.5).abs() < 1e-6, "{out:?}");
        assert!(out.squeeze > 0.0, "too little force: press further");
    }

    #[test]
    fn offset_is_limited_and_zero_without_a_ref() {
        let c = ForceLoopConfig::default();
        let mut f = ForceLoop::new(c).unwrap();
        let n = Vector3::z();
        let mut last = 0.0;
        for _ in 0..5000 {
            // a fingertip that follows the offset
            let s = f.step(&Vector3::zeros(), &n, 3.0, last, 1e-3).squeeze;
            assert!(s - last <= c.max_rate * 1e-3 + 1e-15, "rate limit");
            last = s;
        }
        assert_eq!(
            last, c.max_squeeze,
            "nothing to push on: the offset stops at its limit"
        );
        assert_eq!(f.step(&Vector3::zeros(), &n, 0.0, 0.0, 1e-3).squeeze, 0.0);
        // a zero normal is no force ref
        assert_eq!(
            f.step(&Vector3::zeros(), &Vector3::zeros(), 2.0, 0.0, 1e-3)
                .squeeze,
            0.0
        );
        // a fingertip that does not follow: the offset leads it by at most max_lead
        for _ in 0..5000 {
            last = f.step(&Vector3::zeros(), &n, 3.0, 0.0, 1e-3).squeeze;
        }
        assert!((last - c.max_lead).abs() < 1e-15, "{last}");
    }

    #[test]
    fn too_much_force_backs_the_fingertip_off() {
        let mut f = ForceLoop::new(ForceLoopConfig::default()).unwrap();
        let n = Vector3::x();
        f.step(&Vector3::zeros(), &n, 0.0, 0.0, 1e-3);
        let mut s = 0.0;
        for _ in 0..100 {
            s = f.step(&(n * 5.0), &n, 1.0, s, 1e-3).squeeze;
        }
        assert!(s < 0.0, "{s}");
    }

    #[test]
    fn bad_gains_are_refused_naming_the_field() {
        let c = ForceLoopConfig {
            gain: -1.0,
            ..Default::default()
        };
        assert!(matches!(
            ForceLoop::new(c),
            Err(ControlError::InvalidConfig {
                field: "force.gain",
                ..
            })
        ));
    }

    #[test]
    fn tip_force_inverts_the_jacobian_transpose() {
        let j = SMatrix::<f64, 3, 4>::new(
            0.01, 0.06, 0.04, 0.02, 0.05, 0.0, 0.0, 0.0, 0.0, -0.03, 0.02, -0.01,
        );
        for f in [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(-0.3, 2.0, 0.7),
            Vector3::new(0.0, 0.0, -4.0),
        ] {
            let tau = j.transpose() * f;
            let back = tip_force(&j, &tau);
            assert!((back - f).norm() < 1e-4 * f.norm(), "{back} vs {f}");
        }
    }
}
