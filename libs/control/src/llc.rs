//! Low-level controllers (LLC): kinematic joint-velocity laws that make an end-effector
//! track a Cartesian goal (4.33)-(4.59).
//!
//! - Arm, [`ArmLlc`]: palm `<p>` tracks the MLC goal frame `<p'>` with feed-forward twist,
//!   X_p = -gamma e_p'p + X_p' (4.33), (4.54); the palm sits at a tool offset tT_p on the
//!   flange frame `<t>` (4.55), its Jacobian is S_tp J_t (4.56), and q_dot = J_p* X_p with the
//!   regularized pseudoinverse (4.53), (4.57), (4.43)-(4.52). Joint velocity limits scale
//!   the whole vector, so the direction of motion is kept.
//! - Finger, [`FingerLlc`]: linear part only, in the palm frame (4.58), with the linear
//!   Jacobian at the contact point (4.59). The finger is redundant (4 joints, 3 task
//!   coordinates): a secondary task projected on the null space of J_L pulls the joints
//!   toward mid-range without moving the fingertip.
//!
//! Each LLC's Lyapunov function is V = |e|^2 / 2 of its tracking error.

use nalgebra::{Isometry3, Matrix6, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6};
use serde::Deserialize;

use crate::ControlError;
use crate::errors::{DEFAULT_SIN_EPS, RotationBranch, position_error, rotation_error, stack};
use crate::frames::transfer_jacobian;
use crate::pinv::{Damping, RegularizedPinv, Weight};

/// Number of arm joints (PUMA 260).
pub use handarm_dims::ARM_JOINTS;
/// Number of joints of one finger (DIST-Hand).
pub use handarm_dims::FINGER_JOINTS;

/// Palm pose on the flange, tT_p of (4.55), as in TOML.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ToolOffset {
    /// position of the palm origin in the flange frame `<t>`, m (default 0).
    pub translation: [f64; 3],
    /// orientation of the palm in `<t>`, unit quaternion [x, y, z, w] (default identity).
    pub rotation: [f64; 4],
}

impl Default for ToolOffset {
    fn default() -> Self {
        Self {
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl From<&Isometry3<f64>> for ToolOffset {
    /// From tT_p as an isometry (e.g. the robot description's tool frame).
    fn from(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.coords; // [x, y, z, w]
        Self {
            translation: [t.x, t.y, t.z],
            rotation: [q.x, q.y, q.z, q.w],
        }
    }
}

impl ToolOffset {
    /// tT_p as an isometry; errors on non-finite values or a far-from-unit quaternion.
    pub fn isometry(&self) -> Result<Isometry3<f64>, ControlError> {
        if !(self.translation.iter().chain(&self.rotation)).all(|x| x.is_finite()) {
            return Err(ControlError::NonFinite {
                what: "tool offset",
            });
        }
        let [x, y, z, w] = self.rotation;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        if (q.norm() - 1.0).abs() > 1e-6 {
            return Err(ControlError::InvalidConfig {
                field: "tool.rotation",
                reason: "must be a unit quaternion [x, y, z, w]",
            });
        }
        Ok(Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation)),
            UnitQuaternion::new_normalize(q),
        ))
    }
}

/// Arm LLC configuration (TOML).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmLlcConfig {
    /// gamma_A,llc of (4.54), 1/s (default 5.0).
    pub gamma: f64,
    /// damping of the pseudoinverse (4.49), Fig. 4.8.
    pub damping: Damping,
    /// threshold eps on |sin theta| of (2.58) (default 1e-6).
    pub rotation_eps: f64,
    /// palm pose on the flange, tT_p (4.55).
    pub tool: ToolOffset,
}

impl Default for ArmLlcConfig {
    fn default() -> Self {
        Self {
            gamma: 5.0,
            damping: Damping::default(),
            rotation_eps: DEFAULT_SIN_EPS,
            tool: ToolOffset::default(),
        }
    }
}

/// Inputs of one arm LLC cycle: the kinematics at the measured joints and the goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLlcInput {
    /// 0T_t(q_A), flange pose in the base frame `<0>`.
    pub flange: Isometry3<f64>,
    /// 0J_t/0(q_A), geometric Jacobian of the flange frame, rows (v of O_t, w), in `<0>`.
    pub jacobian: Matrix6<f64>,
    /// 0T_p', palm goal from the MLC (4.30), at this LLC cycle's time. The MLC runs
    /// slower: bring its newest sample (stamped t_s) forward with
    /// `frames::integrate_pose(&goal, &goal_twist, t - t_s)` so the goal does not stand
    /// still between MLC cycles.
    pub goal: Isometry3<f64>,
    /// X_p', twist of the palm goal in `<0>`, (v, w), m/s and rad/s.
    pub goal_twist: Vector6<f64>,
}

/// Outputs of one arm LLC cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLlcOutput {
    /// q_A_dot reference, rad/s, after the velocity limit scaling.
    pub qdot: Vector6<f64>,
    /// 0T_p = 0T_t tT_p, palm pose (4.55).
    pub palm: Isometry3<f64>,
    /// 0J_p = S_tp 0J_t, palm Jacobian (4.56).
    pub palm_jacobian: Matrix6<f64>,
    /// J_p q_dot, the palm twist the command produces, (v, w) in `<0>`.
    pub palm_twist: Vector6<f64>,
    /// e_p'p = col(d, rho) of the palm with respect to p', m and rad.
    pub error: Vector6<f64>,
    /// branch of the rotation error (2.58).
    pub rotation_branch: RotationBranch,
    /// V = |e|^2 / 2.
    pub lyapunov: f64,
    /// factor (<= 1) the joint velocity vector was scaled by to respect the limits.
    pub limit_scale: f64,
    /// smallest singular value of J_p.
    pub min_singular_value: f64,
    /// number of damped singular values (below s_max).
    pub damped: usize,
}

/// The arm LLC (4.33), (4.53)-(4.57).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLlc {
    config: ArmLlcConfig,
    tool: Isometry3<f64>,
    qdot_max: Vector6<f64>,
    weight: Option<Weight<ARM_JOINTS>>,
}

impl ArmLlc {
    /// An arm LLC with joint speed limits `qdot_max` (rad/s, each > 0, from the robot
    /// description).
    pub fn new(config: ArmLlcConfig, qdot_max: Vector6<f64>) -> Result<Self, ControlError> {
        if !(config.gamma.is_finite() && config.gamma >= 0.0) {
            return Err(ControlError::InvalidConfig {
                field: "gamma",
                reason: "must be finite and >= 0",
            });
        }
        if !(config.rotation_eps.is_finite() && config.rotation_eps > 0.0) {
            return Err(ControlError::InvalidConfig {
                field: "rotation_eps",
                reason: "must be finite and > 0",
            });
        }
        config.damping.validate()?;
        if qdot_max.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(ControlError::InvalidConfig {
                field: "qdot_max",
                reason: "joint speed limits must be finite and > 0",
            });
        }
        Ok(Self {
            tool: config.tool.isometry()?,
            config,
            qdot_max,
            weight: None,
        })
    }

    /// Use a joint-space weight W (4.42)-(4.44) (default none, W = I as in (4.53)).
    pub fn with_weight(mut self, weight: Weight<ARM_JOINTS>) -> Self {
        self.weight = Some(weight);
        self
    }

    /// The configuration.
    pub fn config(&self) -> &ArmLlcConfig {
        &self.config
    }

    /// tT_p, the palm on the flange.
    pub fn tool(&self) -> &Isometry3<f64> {
        &self.tool
    }

    /// The palm pose and Jacobian from the flange ones (4.55)-(4.56).
    pub fn palm_kinematics(
        &self,
        flange: &Isometry3<f64>,
        j_t: &Matrix6<f64>,
    ) -> (Isometry3<f64>, Matrix6<f64>) {
        let palm = flange * self.tool;
        // r = O_t - O_p, in <0>
        let r = flange.translation.vector - palm.translation.vector;
        (palm, transfer_jacobian(j_t, &r))
    }

    /// One cycle: q_dot = J_p* (-gamma e + X_p') (4.53)-(4.57), then scaled into the
    /// joint speed limits keeping its direction. Errors on non-finite input.
    pub fn step(&self, input: &ArmLlcInput) -> Result<ArmLlcOutput, ControlError> {
        check_pose(&input.flange, "flange pose")?;
        check_pose(&input.goal, "palm goal")?;
        if !input.goal_twist.iter().all(|x| x.is_finite()) {
            return Err(ControlError::NonFinite {
                what: "palm goal twist",
            });
        }
        let (palm, j_p) = self.palm_kinematics(&input.flange, &input.jacobian);
        let rot = rotation_error(
            &palm.rotation.to_rotation_matrix(),
            &input.goal.rotation.to_rotation_matrix(),
            self.config.rotation_eps,
        );
        let d = position_error(&palm.translation.vector, &input.goal.translation.vector);
        let e = stack(&d, &rot.rho);
        let x_dot = -self.config.gamma * e + input.goal_twist; // (4.54)
        let pinv = RegularizedPinv::new(&j_p, &self.config.damping, self.weight.as_ref())?;
        let qdot = pinv.apply(&x_dot); // (4.57)
        let (qdot, limit_scale) = scale_into_limits(&qdot, &self.qdot_max);
        Ok(ArmLlcOutput {
            qdot,
            palm,
            palm_jacobian: j_p,
            palm_twist: j_p * qdot,
            error: e,
            rotation_branch: rot.branch,
            lyapunov: 0.5 * e.norm_squared(),
            limit_scale,
            min_singular_value: pinv.min_singular_value,
            damped: pinv.damped,
        })
    }
}

/// Largest accepted deviation of a pose quaternion's norm from 1.
pub const UNIT_QUATERNION_TOL: f64 = 1e-6;

/// A pose is usable: finite, with a unit rotation quaternion (within
/// [`UNIT_QUATERNION_TOL`]).
pub fn check_pose(p: &Isometry3<f64>, what: &'static str) -> Result<(), ControlError> {
    if !(p.translation.vector.iter().all(|x| x.is_finite())
        && p.rotation.coords.iter().all(|x| x.is_finite()))
    {
        return Err(ControlError::NonFinite { what });
    }
    let norm = p.rotation.coords.norm();
    if (norm - 1.0).abs() > UNIT_QUATERNION_TOL {
        return Err(ControlError::NotUnitQuaternion { what, norm });
    }
    Ok(())
}

/// Scale `qdot` by one factor so that |qdot_i| <= max_i for every i (direction kept).
/// Returns the scaled vector and the factor (1 when within the limits).
pub fn scale_into_limits<const N: usize>(
    qdot: &SMatrix<f64, N, 1>,
    max: &SMatrix<f64, N, 1>,
) -> (SMatrix<f64, N, 1>, f64) {
    let mut ratio: f64 = 0.0;
    for i in 0..N {
        ratio = ratio.max(qdot[i].abs() / max[i]);
    }
    if ratio > 1.0 {
        (qdot / ratio, 1.0 / ratio)
    } else {
        (*qdot, 1.0)
    }
}

/// Finger LLC configuration (TOML).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FingerLlcConfig {
    /// gamma_H,llc of (4.58), 1/s (default 10.0).
    pub gamma: f64,
    /// damping of the pseudoinverse (4.49), Fig. 4.8 (default [`Damping::default`]:
    /// s_max = 0.01 m, k_max = 1e-4 m^2, for a finger Jacobian of a few cm).
    pub damping: Damping,
    /// gain k of the joint-limit secondary task, rad^2/s (default 0.5):
    /// q0_dot = -k grad H, H = 1/2 sum ((q_i - mid_i) / half_i)^2.
    pub limit_gain: f64,
}

impl Default for FingerLlcConfig {
    fn default() -> Self {
        Self {
            gamma: 10.0,
            damping: Damping::default(),
            limit_gain: 0.5,
        }
    }
}

/// Inputs of one finger LLC cycle, all in the palm frame `<p>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerLlcInput {
    /// measured joint angles, rad, finger-local.
    pub q: SMatrix<f64, FINGER_JOINTS, 1>,
    /// J_L,Pi(q), linear Jacobian of the contact point, palm frame (4.59), m/rad.
    pub jacobian: SMatrix<f64, 3, FINGER_JOINTS>,
    /// x_i,H, measured contact point position, palm frame, m.
    pub tip: Vector3<f64>,
    /// x_hat_i,H, position ref from the MLC (4.11), palm frame, m.
    pub tip_ref: Vector3<f64>,
    /// x_hat_i,H_dot, velocity ref from the MLC (4.10), palm frame, m/s.
    pub tip_vel_ref: Vector3<f64>,
}

/// Outputs of one finger LLC cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerLlcOutput {
    /// q_i,H_dot reference, rad/s (primary + secondary).
    pub qdot: SMatrix<f64, FINGER_JOINTS, 1>,
    /// the primary (tracking) part J* (x_hat_dot + gamma (x_hat - x)) (4.58).
    pub primary: SMatrix<f64, FINGER_JOINTS, 1>,
    /// the null-space (joint-limit) part P q0_dot.
    pub secondary: SMatrix<f64, FINGER_JOINTS, 1>,
    /// x_hat - x, m.
    pub error: Vector3<f64>,
    /// V = |x_hat - x|^2 / 2.
    pub lyapunov: f64,
    /// H(q) of the joint-limit task (0 at mid-range, N/2 at all limits).
    pub limit_cost: f64,
    /// smallest singular value of J_L.
    pub min_singular_value: f64,
    /// number of damped singular values.
    pub damped: usize,
}

/// The finger LLC (4.58)-(4.59) with a joint-limit secondary task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerLlc {
    config: FingerLlcConfig,
    mid: SMatrix<f64, FINGER_JOINTS, 1>,
    half: SMatrix<f64, FINGER_JOINTS, 1>,
}

impl FingerLlc {
    /// A finger LLC for joint limits `q_min` < `q_max` (rad, from the robot description).
    pub fn new(
        config: FingerLlcConfig,
        q_min: SMatrix<f64, FINGER_JOINTS, 1>,
        q_max: SMatrix<f64, FINGER_JOINTS, 1>,
    ) -> Result<Self, ControlError> {
        if !(config.gamma.is_finite() && config.gamma >= 0.0) {
            return Err(ControlError::InvalidConfig {
                field: "gamma",
                reason: "must be finite and >= 0",
            });
        }
        if !(config.limit_gain.is_finite() && config.limit_gain >= 0.0) {
            return Err(ControlError::InvalidConfig {
                field: "limit_gain",
                reason: "must be finite and >= 0",
            });
        }
        config.damping.validate()?;
        for i in 0..FINGER_JOINTS {
            if !(q_min[i].is_finite() && q_max[i].is_finite() && q_min[i] < q_max[i]) {
                return Err(ControlError::InvalidConfig {
                    field: "joint limits",
                    reason: "need finite q_min < q_max",
                });
            }
        }
        Ok(Self {
            config,
            mid: (q_min + q_max) * 0.5,
            half: (q_max - q_min) * 0.5,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FingerLlcConfig {
        &self.config
    }

    /// H(q) = 1/2 sum ((q_i - mid_i) / half_i)^2 and its gradient.
    pub fn limit_cost(
        &self,
        q: &SMatrix<f64, FINGER_JOINTS, 1>,
    ) -> (f64, SMatrix<f64, FINGER_JOINTS, 1>) {
        let n = (q - self.mid).component_div(&self.half);
        (0.5 * n.norm_squared(), n.component_div(&self.half))
    }

    /// One cycle: q_dot = J_L* (x_hat_dot + gamma (x_hat - x)) + P (-k grad H) (4.58).
    /// Errors on non-finite input.
    ///
    /// # Examples
    ///
    /// The index finger of the shipped robot, its contact point 1 mm short of the reference:
    ///
    /// ```
    /// use handarm_control::llc::{FingerLlc, FingerLlcConfig, FingerLlcInput};
    /// use handarm_model::HandArm;
    /// use nalgebra::{SVector, Vector3};
    ///
    /// let robot = HandArm::load_shipped().unwrap();
    /// let finger = &robot.fingers[1];
    /// let lower = SVector::<f64, 4>::from_fn(|j, _| finger.limits()[j].lower);
    /// let upper = SVector::<f64, 4>::from_fn(|j, _| finger.limits()[j].upper);
    /// let llc = FingerLlc::new(FingerLlcConfig::default(), lower, upper).unwrap();
    ///
    /// let q = SVector::<f64, 4>::new(0.0, 0.2, 0.3, 0.2);
    /// let (tip, jacobian) = finger.fk_jacobian(&q);
    /// let tip = tip.translation.vector;
    /// let out = llc
    ///     .step(&FingerLlcInput {
    ///         q,
    ///         jacobian: jacobian.fixed_rows::<3>(0).into_owned(),
    ///         tip,
    ///         tip_ref: tip + Vector3::new(0.0, 0.0, 0.001),
    ///         tip_vel_ref: Vector3::zeros(),
    ///     })
    ///     .unwrap();
    /// // the primary part moves the contact point along the error at rate gamma (4.58)
    /// let v = jacobian.fixed_rows::<3>(0) * out.primary;
    /// assert!((v - Vector3::new(0.0, 0.0, 0.01)).norm() < 1e-9);
    /// assert!((out.error.z - 0.001).abs() < 1e-15);
    /// ```
    pub fn step(&self, input: &FingerLlcInput) -> Result<FingerLlcOutput, ControlError> {
        let finite = input.q.iter().all(|x| x.is_finite())
            && input.tip.iter().all(|x| x.is_finite())
            && input.tip_ref.iter().all(|x| x.is_finite())
            && input.tip_vel_ref.iter().all(|x| x.is_finite());
        if !finite {
            return Err(ControlError::NonFinite {
                what: "finger LLC input",
            });
        }
        let pinv = RegularizedPinv::new(&input.jacobian, &self.config.damping, None)?;
        let err = input.tip_ref - input.tip;
        let primary = pinv.apply(&(input.tip_vel_ref + self.config.gamma * err));
        let (h, grad) = self.limit_cost(&input.q);
        let secondary = pinv.null_projector * (-self.config.limit_gain * grad);
        Ok(FingerLlcOutput {
            qdot: primary + secondary,
            primary,
            secondary,
            error: err,
            lyapunov: 0.5 * err.norm_squared(),
            limit_cost: h,
            min_singular_value: pinv.min_singular_value,
            damped: pinv.damped,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaling_keeps_direction() {
        let q = Vector6::new(2.0, -1.0, 0.5, 0.0, 4.0, -0.1);
        let max = Vector6::repeat(1.0);
        let (s, f) = scale_into_limits(&q, &max);
        assert!((f - 0.25).abs() < 1e-15);
        assert!(s.amax() <= 1.0 + 1e-15);
        assert!((s.normalize() - q.normalize()).norm() < 1e-15);
        let (s2, f2) = scale_into_limits(&(q * 0.1), &Vector6::repeat(10.0));
        assert_eq!(f2, 1.0);
        assert_eq!(s2, q * 0.1);
    }

    #[test]
    fn secondary_task_does_not_move_the_tip() {
        let llc = FingerLlc::new(
            FingerLlcConfig::default(),
            SMatrix::<f64, 4, 1>::repeat(-1.0),
            SMatrix::<f64, 4, 1>::repeat(1.0),
        )
        .unwrap();
        let j = SMatrix::<f64, 3, 4>::new(
            0.05, 0.02, 0.01, 0.0, 0.0, 0.04, 0.03, 0.01, 0.01, 0.0, 0.02, 0.03,
        );
        let out = llc
            .step(&FingerLlcInput {
                q: SMatrix::<f64, 4, 1>::new(0.9, -0.8, 0.5, 0.2),
                jacobian: j,
                tip: Vector3::zeros(),
                tip_ref: Vector3::zeros(),
                tip_vel_ref: Vector3::zeros(),
            })
            .unwrap();
        assert!(out.secondary.norm() > 1e-3);
        assert!((j * out.secondary).norm() < 1e-12);
    }
}
