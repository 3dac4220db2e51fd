//! The middle-level controller (MLC) of the integrated hand-arm system, (4.1)-(4.32).
//!
//! One [`Mlc::step`] per cycle takes the palm pose 0T_p (from the arm LLC), the grasping
//! fingertips in the palm frame (from the finger LLCs) and the object goal 0T_a with its
//! velocity q_a_dot, and produces:
//! - for the arm: the goal frame p' (4.27)-(4.29) and its twist S_pb (-gamma_A e) (4.24)-(4.25),
//!   (4.30);
//! - for the hand: fingertip position refs pT_b sigma_i (4.11) and velocity refs
//!   -pR^(h)T J_b gamma_H e (4.3) plus the mutual-distance keeping term (4.4)-(4.9),
//!   summed as in (4.10), (4.31).
//!
//! Object pose pT_b from the fingertips is [`crate::pose`] (4.12)-(4.23). Both
//! contributions superpose on the object velocity, q_b_dot = -(gamma_A + gamma_H) e (4.32).
//!
//! Feed-forward: the thesis drops q_a_dot from (4.1) and (4.24), which gives the ramp
//! error of its Figs. 5.2-5.5 (e -> -q_a_dot / (gamma_A + gamma_H) for a goal moving at
//! constant velocity). Here it is added back, switchable ([`FeedForward`]), as
//! q_b_H = -gamma_H e + s_H q_a_dot and q_b_A = -gamma_A e + s_A q_a_dot with
//! s_A + s_H = 1, so that (4.32) becomes q_b = -(gamma_A + gamma_H) e + q_a_dot and the
//! error obeys e_dot = -(gamma_A + gamma_H) e whatever the goal's velocity. The split
//! ([`FeedForwardSplit`]) is by default the gains' own, s_H = gamma_H / (gamma_A + gamma_H)
//! at each cycle: then q_b_H = gamma_H (q_a_dot / gamma - e) and q_b_A = gamma_A
//! (q_a_dot / gamma - e) are the same vector scaled by each gain, and the hand does
//! gamma_H / (gamma_A + gamma_H) of the object's motion at every instant, as without
//! feed-forward once the ramp error has settled (the co-motion of the thesis' Fig. 5.10).
//! A fixed split gives the arm a constant share instead; with all of it to the arm the
//! hand only corrects e, which feed-forward keeps near zero, so the hand hardly moves.
//!
//! Gains may change during a task through the [`GainScheduler`] (smooth, C1 transitions).

use nalgebra::{Isometry3, Point3, Vector3, Vector6};
use serde::Deserialize;

use crate::ControlError;
use crate::errors::{
    DEFAULT_SIN_EPS, RotationBranch, position_error, rotation_error, split, stack,
};
use crate::frames::{BodyJacobian, integrate_pose, transfer_twist};
use crate::llc::check_pose;
use crate::pose::{GraspGeometry, PoseMethod};

/// MLC gains, all 1/s.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlcGains {
    /// gamma_H of (4.1), hand share of the object error gain, 1/s (default 1.0).
    pub gamma_h: f64,
    /// gamma_A of (4.24), arm share of the object error gain, 1/s (default 1.0).
    pub gamma_a: f64,
    /// gamma_d of (4.8)-(4.9), mutual-distance keeping gain, 1/s (default 5.0).
    pub gamma_d: f64,
}

impl Default for MlcGains {
    fn default() -> Self {
        Self {
            gamma_h: 1.0,
            gamma_a: 1.0,
            gamma_d: 5.0,
        }
    }
}

impl MlcGains {
    /// All gains finite and >= 0.
    pub fn validate(&self) -> Result<(), ControlError> {
        for (g, field) in [
            (self.gamma_h, "gains.gamma_h"),
            (self.gamma_a, "gains.gamma_a"),
            (self.gamma_d, "gains.gamma_d"),
        ] {
            if !(g.is_finite() && g >= 0.0) {
                return Err(ControlError::InvalidConfig {
                    field,
                    reason: "gains must be finite and >= 0",
                });
            }
        }
        Ok(())
    }

    fn lerp(&self, other: &Self, s: f64) -> Self {
        Self {
            gamma_h: self.gamma_h + (other.gamma_h - self.gamma_h) * s,
            gamma_a: self.gamma_a + (other.gamma_a - self.gamma_a) * s,
            gamma_d: self.gamma_d + (other.gamma_d - self.gamma_d) * s,
        }
    }
}

/// Smooth gain transitions over time, for tasks that move authority between hand and arm
/// (Section 4.1.4, last paragraph). Time is passed in (seconds of the caller's clock).
///
/// A transition from the gains in force at `t0` to a target over `duration` follows the
/// C1 smoothstep 3 s^2 - 2 s^3, s = (t - t0) / duration, so the gains and the commanded
/// velocities have no jumps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainScheduler {
    from: MlcGains,
    to: MlcGains,
    t0: f64,
    duration: f64,
}

impl GainScheduler {
    /// Constant gains until the first [`Self::set_target`].
    pub fn new(gains: MlcGains) -> Self {
        Self {
            from: gains,
            to: gains,
            t0: f64::NEG_INFINITY,
            duration: 0.0,
        }
    }

    /// Start a transition at `now` (s) from the current gains to `target` over
    /// `duration` (s; 0 switches at once).
    pub fn set_target(
        &mut self,
        now: f64,
        target: MlcGains,
        duration: f64,
    ) -> Result<(), ControlError> {
        target.validate()?;
        if !(now.is_finite() && duration.is_finite()) {
            return Err(ControlError::NonFinite {
                what: "gain schedule time",
            });
        }
        if duration < 0.0 {
            return Err(ControlError::InvalidConfig {
                field: "duration",
                reason: "must be >= 0",
            });
        }
        self.from = self.gains_at(now);
        self.to = target;
        self.t0 = now;
        self.duration = duration;
        Ok(())
    }

    /// The gains at time `t` (s).
    pub fn gains_at(&self, t: f64) -> MlcGains {
        if self.duration <= 0.0 || t >= self.t0 + self.duration {
            return if t >= self.t0 { self.to } else { self.from };
        }
        if t <= self.t0 {
            return self.from;
        }
        let s = (t - self.t0) / self.duration;
        self.from.lerp(&self.to, s * s * (3.0 - 2.0 * s))
    }

    /// Whether the transition is over at `t`.
    pub fn settled(&self, t: f64) -> bool {
        t >= self.t0 + self.duration
    }
}

/// How the feed-forward q_a_dot is divided between the arm (4.24) and the hand (4.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeedForwardSplit {
    /// `"gains"`: the arm gets gamma_A / (gamma_A + gamma_H), the hand gamma_H /
    /// (gamma_A + gamma_H), from the gains of each cycle (scheduled gains included); all
    /// to the arm while both gains are zero.
    Gains,
    /// `"fixed"`: the arm gets `arm_share`, the hand 1 - `arm_share`, whatever the gains.
    Fixed,
}

/// The feed-forward term q_a_dot that the thesis left out of (4.1), (4.24).
///
/// TOML: `feedforward = { enabled = true }` (split by the gains, the default), the same
/// with `split = "gains"`, or `{ enabled = true, split = "fixed", arm_share = 1.0 }`. An
/// `arm_share` without `split` means `split = "fixed"`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeedForward {
    /// add q_a_dot (default true; false reproduces the thesis and its ramp error).
    pub enabled: bool,
    /// how q_a_dot is divided: `"gains"` or `"fixed"`; absent: `"fixed"` when `arm_share`
    /// is given, else `"gains"`.
    pub split: Option<FeedForwardSplit>,
    /// with `split = "fixed"`: the arm's share of q_a_dot in [0, 1] (the hand gets the
    /// rest); not allowed with `split = "gains"`.
    pub arm_share: Option<f64>,
}

impl Default for FeedForward {
    fn default() -> Self {
        Self {
            enabled: true,
            split: None,
            arm_share: None,
        }
    }
}

impl FeedForward {
    /// The split in force: `split`, else `"fixed"` when `arm_share` is given, else `"gains"`.
    pub fn split(&self) -> FeedForwardSplit {
        match (self.split, self.arm_share) {
            (Some(s), _) => s,
            (None, Some(_)) => FeedForwardSplit::Fixed,
            (None, None) => FeedForwardSplit::Gains,
        }
    }

    /// The shares (s_A, s_H) of q_a_dot given to the arm and to the hand with the gains `g`:
    /// (0, 0) when disabled, else s_A + s_H = 1.
    pub fn shares(&self, g: &MlcGains) -> (f64, f64) {
        if !self.enabled {
            return (0.0, 0.0);
        }
        let arm = match self.split() {
            FeedForwardSplit::Fixed => self.arm_share.unwrap_or(1.0),
            FeedForwardSplit::Gains if g.gamma_a + g.gamma_h > 0.0 => {
                g.gamma_a / (g.gamma_a + g.gamma_h)
            }
            FeedForwardSplit::Gains => 1.0,
        };
        (arm, 1.0 - arm)
    }

    /// `arm_share` in [0, 1], given exactly when the split is `"fixed"`.
    pub fn validate(&self) -> Result<(), ControlError> {
        match (self.split(), self.arm_share) {
            (FeedForwardSplit::Fixed, None) => Err(ControlError::InvalidConfig {
                field: "feedforward.arm_share",
                reason: "required with split = \"fixed\": the arm's share of q_a_dot, a number in [0, 1]",
            }),
            (FeedForwardSplit::Gains, Some(_)) => Err(ControlError::InvalidConfig {
                field: "feedforward.arm_share",
                reason: "only with split = \"fixed\"; split = \"gains\" gives the arm gamma_A / (gamma_A + gamma_H)",
            }),
            (FeedForwardSplit::Fixed, Some(s)) if !(0.0..=1.0).contains(&s) => {
                Err(ControlError::InvalidConfig {
                    field: "feedforward.arm_share",
                    reason: "must be in [0, 1] (the arm's share of q_a_dot; the hand gets the rest)",
                })
            }
            _ => Ok(()),
        }
    }
}

/// MLC configuration (TOML).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlcConfig {
    /// initial gains (a task may schedule others).
    pub gains: MlcGains,
    /// threshold eps on |sin theta| of (2.58) (default 1e-6).
    pub rotation_eps: f64,
    /// object pose estimate (default auto: three points for h = 3, least squares for h > 3).
    pub pose_method: PoseMethod,
    /// feed-forward of the goal velocity.
    pub feedforward: FeedForward,
}

impl Default for MlcConfig {
    fn default() -> Self {
        Self {
            gains: MlcGains::default(),
            rotation_eps: DEFAULT_SIN_EPS,
            pose_method: PoseMethod::Auto,
            feedforward: FeedForward::default(),
        }
    }
}

impl MlcConfig {
    /// Check every range.
    pub fn validate(&self) -> Result<(), ControlError> {
        self.gains.validate()?;
        if !(self.rotation_eps.is_finite() && self.rotation_eps > 0.0 && self.rotation_eps < 0.1) {
            return Err(ControlError::InvalidConfig {
                field: "rotation_eps",
                reason: "must be in (0, 0.1)",
            });
        }
        self.feedforward.validate()
    }
}

/// Inputs of one MLC cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlcInput<const H: usize> {
    /// 0T_p, palm pose in the base frame `<0>` (m, unit quaternion).
    pub palm: Isometry3<f64>,
    /// grasping fingertip (contact point) positions, palm frame `<p>`, m; same order as
    /// the sigma_i of the grasp.
    pub tips: [Vector3<f64>; H],
    /// 0T_a, object goal pose in `<0>`.
    pub goal: Isometry3<f64>,
    /// q_a_dot = (v_a, w_a), goal twist in `<0>`, m/s and rad/s.
    pub goal_twist: Vector6<f64>,
    /// gains of this cycle (from a [`GainScheduler`]).
    pub gains: MlcGains,
    /// time to the next cycle, s (integration step of (4.29)).
    pub dt: f64,
}

/// Outputs of one MLC cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlcOutput<const H: usize> {
    /// 0T_p', the arm's goal frame at this cycle (4.27), (4.30).
    pub palm_goal: Isometry3<f64>,
    /// X_p' = S_pb q_b_A_dot, twist of p' in `<0>` (4.25), (4.30), m/s and rad/s.
    pub palm_goal_twist: Vector6<f64>,
    /// x_hat_i = pT_b sigma_i, fingertip position refs, palm frame, m (4.11), (4.31).
    pub tip_ref: [Vector3<f64>; H],
    /// X_hat_H_dot, fingertip velocity refs, palm frame, m/s (4.10), (4.31).
    pub tip_vel_ref: [Vector3<f64>; H],
    /// the mutual-distance keeping part of `tip_vel_ref` (4.9), palm frame, m/s.
    pub tip_vel_distance: [Vector3<f64>; H],
    /// e = col(d, rho), object pose error in `<0>` (2.24), m and rad.
    pub error: Vector6<f64>,
    /// branch of the rotation error (2.58).
    pub rotation_branch: RotationBranch,
    /// 0T_b, estimated object pose in `<0>`.
    pub object: Isometry3<f64>,
    /// pT_b, estimated object pose in the palm frame (4.23).
    pub object_in_palm: Isometry3<f64>,
}

/// The MLC state: the grasp and the integrated goal frame p'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mlc<const H: usize> {
    grasp: GraspGeometry<H>,
    config: MlcConfig,
    palm_goal: Option<Isometry3<f64>>,
}

impl<const H: usize> Mlc<H> {
    /// An MLC for the grasp `grasp`; p' is set from the palm at the first step (4.28).
    pub fn new(grasp: GraspGeometry<H>, config: MlcConfig) -> Result<Self, ControlError> {
        config.validate()?;
        Ok(Self {
            grasp,
            config,
            palm_goal: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MlcConfig {
        &self.config
    }

    /// The grasp.
    pub fn grasp(&self) -> &GraspGeometry<H> {
        &self.grasp
    }

    /// The goal frame p' to be used at the next step (None before the first).
    pub fn palm_goal(&self) -> Option<Isometry3<f64>> {
        self.palm_goal
    }

    /// Re-initialise p' (4.28), e.g. to the measured palm after leaving SAFE; None makes
    /// the next step take the palm pose.
    pub fn reset_palm_goal(&mut self, palm: Option<Isometry3<f64>>) {
        self.palm_goal = palm;
    }

    /// One MLC cycle (4.1)-(4.32). Errors on non-finite input, non-positive `dt`, bad
    /// gains or a degenerate fingertip set; the state is then unchanged.
    pub fn step(&mut self, input: &MlcInput<H>) -> Result<MlcOutput<H>, ControlError> {
        check_pose(&input.palm, "palm pose")?;
        check_pose(&input.goal, "object goal")?;
        if !input.goal_twist.iter().all(|x| x.is_finite()) {
            return Err(ControlError::NonFinite { what: "goal twist" });
        }
        if !(input.dt.is_finite() && input.dt > 0.0) {
            return Err(ControlError::InvalidConfig {
                field: "dt",
                reason: "must be finite and > 0",
            });
        }
        input.gains.validate()?;
        let g = input.gains;

        // Object pose (4.12)-(4.23), then 0T_b = 0T_p pT_b.
        let p_t_b = self.grasp.estimate(&input.tips, self.config.pose_method)?;
        let o_t_b = input.palm * p_t_b;

        // e = col(d, rho) (2.20)-(2.24).
        let rot = rotation_error(
            &o_t_b.rotation.to_rotation_matrix(),
            &input.goal.rotation.to_rotation_matrix(),
            self.config.rotation_eps,
        );
        let d = position_error(&o_t_b.translation.vector, &input.goal.translation.vector);
        let e = stack(&d, &rot.rho);

        // Feed-forward shares s_A + s_H = 1 of q_a_dot, so that the sum (4.32) carries all
        // of it (the split by the gains: s_H = gamma_H / (gamma_A + gamma_H) this cycle).
        let (ff_a, ff_h) = self.config.feedforward.shares(&g);
        // (4.1) and (4.24), with the optional feed-forward.
        let qb_h = -g.gamma_h * e + ff_h * input.goal_twist;
        let qb_a = -g.gamma_a * e + ff_a * input.goal_twist;

        // Hand: (4.2)-(4.3) in the palm frame, J_b with s_i = pR_b sigma_i (2.7).
        let r_p = input.palm.rotation;
        let (v_h, w_h) = split(&qb_h);
        let qb_h_palm = stack(&(r_p.inverse() * v_h), &(r_p.inverse() * w_h));
        let jb =
            BodyJacobian::from_rotation(&p_t_b.rotation.to_rotation_matrix(), &self.grasp.sigma);
        let motion = jb.apply(&qb_h_palm);
        // Mutual distances (4.4)-(4.9).
        let mut distance = [Vector3::zeros(); H];
        for (i, di) in distance.iter_mut().enumerate() {
            for j in 0..H {
                if j == i {
                    continue;
                }
                let v = input.tips[j] - input.tips[i];
                let n = v.norm();
                if n > 0.0 {
                    // e_d = v - d w (4.5); x_i_dot = gamma_d e_d (4.9)
                    *di += v - (v / n) * self.grasp.distance(i, j);
                }
            }
            *di *= g.gamma_d;
        }
        let tip_vel_ref: [Vector3<f64>; H] = std::array::from_fn(|i| motion[i] + distance[i]); // (4.10)
        let tip_ref: [Vector3<f64>; H] =
            std::array::from_fn(|i| (p_t_b * Point3::from(self.grasp.sigma[i])).coords); // (4.11)

        // Arm: X_p = S_pb q_b_A (4.25)-(4.26), r_pb = O_b - O_p in <0>.
        let r_pb = o_t_b.translation.vector - input.palm.translation.vector;
        let palm_goal_twist = transfer_twist(&r_pb, &qb_a);
        // Goal frame p' (4.27)-(4.29): p'(0) = p(0), then integrated.
        let palm_goal = self.palm_goal.unwrap_or(input.palm);
        self.palm_goal = Some(integrate_pose(&palm_goal, &palm_goal_twist, input.dt));

        Ok(MlcOutput {
            palm_goal,
            palm_goal_twist,
            tip_ref,
            tip_vel_ref,
            tip_vel_distance: distance,
            error: e,
            rotation_branch: rot.branch,
            object: o_t_b,
            object_in_palm: p_t_b,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scheduler_is_smooth_and_reaches_target() {
        let a = MlcGains::default();
        let b = MlcGains {
            gamma_h: 0.0,
            gamma_a: 3.0,
            gamma_d: 5.0,
        };
        let mut s = GainScheduler::new(a);
        s.set_target(1.0, b, 2.0).unwrap();
        assert_eq!(s.gains_at(0.5), a);
        assert_eq!(s.gains_at(3.0), b);
        let mid = s.gains_at(2.0);
        assert!((mid.gamma_a - 2.0).abs() < 1e-12);
        // no jump bigger than the max slope allows: |dg/dt| <= 1.5 * 2 / 2 = 1.5 per s
        let mut prev = s.gains_at(1.0).gamma_a;
        for k in 1..=2000 {
            let g = s.gains_at(1.0 + k as f64 * 1e-3).gamma_a;
            assert!((g - prev).abs() <= 1.5e-3 + 1e-12);
            prev = g;
        }
        // a retarget mid-way starts from the current value
        s.set_target(2.0, a, 1.0).unwrap();
        assert!((s.gains_at(2.0).gamma_a - 2.0).abs() < 1e-12);
    }
}
