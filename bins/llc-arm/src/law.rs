//! The pure part of one llc-arm cycle: validated inputs in, the command and the palm state
//! out. No ports, no clock: the unit tests drive it in a kinematic loop.
//!
//! Per cycle: palm pose 0T_p = 0T_t(q) tT_p from the arm chain and the tool offset (4.55),
//! palm Jacobian S_tp 0J_t (4.56); with a goal, q_dot = J_p* (-gamma e_p'p + X_p') with the
//! regularized pseudoinverse (4.53)-(4.57), (4.43)-(4.52), scaled into the URDF velocity
//! limits with its direction kept; then any component that would carry a joint past its
//! position limit within one period is cut. Before the first goal, and in SAFE, the command
//! is zero (the arm holds).

use handarm_control::llc::{ARM_JOINTS, ArmLlc, ArmLlcInput, ArmLlcOutput};
use handarm_model::{Chain, HandArm, JointLimit, guard_position_limits};
use handarm_msgs::codes::SafeReason;
use handarm_msgs::{ArmJointState, PalmGoal};
use handarm_runtime::Health;
use nalgebra::{Isometry3, SVector, Vector6};

use crate::{Config, LlcArmError};

/// Input index of `arm/joint_state` (bit 0 of `stale_mask`, `safe_input` 0).
pub const JOINT_STATE: u32 = handarm_runtime::llc::JOINT_STATE;
/// Input index of `arm/palm_goal` (bit 1 of `stale_mask`, `safe_input` 1).
pub const PALM_GOAL: u32 = handarm_runtime::llc::GOAL;

/// The inputs of one cycle, as the guarded ports delivered them (`None`: missing, stale or
/// invalid this cycle).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmInputs {
    /// `arm/joint_state`.
    pub joints: Option<ArmJointState>,
    /// `arm/palm_goal`.
    pub goal: Option<PalmGoal>,
}

/// What one cycle publishes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmOutputs {
    /// `arm/joint_vel_ref`: q_dot_ref, rad/s, within the velocity limits; zero in SAFE and
    /// before the first goal.
    pub vel_ref: Vector6<f64>,
    /// `arm/palm_state`: palm pose 0T_p and its twist J_p(q) q_dot (measured q_dot), (v, w)
    /// in frame 0; `None` without a valid joint state.
    pub palm: Option<(Isometry3<f64>, Vector6<f64>)>,
    /// The law's full output when it ran this cycle.
    pub law: Option<ArmLlcOutput>,
    /// Whether the command was clamped (velocity scaling or position cut).
    pub clamped: bool,
}

impl ArmOutputs {
    fn hold(palm: Option<(Isometry3<f64>, Vector6<f64>)>) -> Self {
        Self {
            vel_ref: Vector6::zeros(),
            palm,
            law: None,
            clamped: false,
        }
    }
}

/// The arm LLC on the robot description's arm chain and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmCore {
    law: ArmLlc,
    /// base (frame 0) -> flange `<t>`
    arm: Chain<ARM_JOINTS>,
    /// allowed excess of a measured angle over its limit, rad
    range_margin: f64,
}

impl ArmCore {
    /// The arm LLC of `model` (arm chain, tool offset tT_p, velocity and position limits)
    /// with the gains of `config`.
    pub fn new(model: &HandArm, config: &Config) -> Result<Self, LlcArmError> {
        let qdot_max = SVector::<f64, ARM_JOINTS>::from_fn(|i, _| model.arm.limits()[i].velocity);
        let law = ArmLlc::new(config.law(&model.tool), qdot_max)?;
        Ok(Self {
            law,
            arm: model.arm.clone(),
            range_margin: config.safety.joint_range_margin_mrad as f64 * 1e-3,
        })
    }

    /// The arm law.
    pub fn law(&self) -> &ArmLlc {
        &self.law
    }

    /// The joint limits of the arm chain.
    pub fn limits(&self) -> &[JointLimit; ARM_JOINTS] {
        self.arm.limits()
    }

    /// Palm pose 0T_p (4.55) and palm Jacobian 0J_p (4.56) at `q`.
    pub fn palm_kinematics(&self, q: &Vector6<f64>) -> (Isometry3<f64>, nalgebra::Matrix6<f64>) {
        let (flange, j_t) = self.arm.fk_jacobian(q);
        self.law.palm_kinematics(&flange, &j_t)
    }

    /// Whether every measured angle is within its limit widened by the range margin.
    pub fn in_range(&self, q: &Vector6<f64>) -> bool {
        let m = self.range_margin;
        self.arm
            .limits()
            .iter()
            .zip(q.iter())
            .all(|(l, &qi)| qi >= l.lower - m && qi <= l.upper + m)
    }

    /// One cycle with period `dt_s`. Latches SAFE in `health` on an out-of-range joint state
    /// or a failing law; in SAFE the command is zero.
    pub fn step(&self, inputs: &ArmInputs, dt_s: f64, health: &mut Health) -> ArmOutputs {
        let Some(js) = inputs.joints else {
            return ArmOutputs::hold(None);
        };
        let q = js.q_vec();
        if !self.in_range(&q) {
            health.trip(SafeReason::OutOfRange, JOINT_STATE);
            return ArmOutputs::hold(None);
        }
        let (flange, j_t) = self.arm.fk_jacobian(&q);
        let (palm, j_p) = self.law.palm_kinematics(&flange, &j_t);
        let palm_state = Some((palm, j_p * js.q_dot_vec()));
        let goal = match inputs.goal {
            Some(g) if !health.is_safe() => g,
            _ => return ArmOutputs::hold(palm_state),
        };
        let out = match self.law.step(&ArmLlcInput {
            flange,
            jacobian: j_t,
            goal: Isometry3::from(&goal.pose),
            goal_twist: Vector6::from(&goal.twist),
        }) {
            Ok(out) => out,
            Err(e) => {
                tracing::error!(error = %e, "arm law failed");
                health.trip(SafeReason::Internal, handarm_runtime::NO_INPUT);
                return ArmOutputs::hold(palm_state);
            }
        };
        let mut qdot = out.qdot;
        let cuts = guard_position_limits(&mut qdot, &q, self.arm.limits(), dt_s);
        ArmOutputs {
            vel_ref: qdot,
            palm: palm_state,
            law: Some(out),
            clamped: out.limit_scale < 1.0 || cuts > 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handarm_msgs::{Header, Pose, Twist};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    const DT: f64 = 2e-3;

    fn model() -> HandArm {
        HandArm::load_shipped().unwrap()
    }

    fn q_nominal() -> Vector6<f64> {
        Vector6::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2)
    }

    fn joints(q: &Vector6<f64>) -> ArmJointState {
        ArmJointState::new(Header::default(), q, &Vector6::zeros())
    }

    fn goal(pose: &Isometry3<f64>) -> PalmGoal {
        PalmGoal {
            header: Header::default(),
            pose: Pose::from(pose),
            twist: Twist::default(),
        }
    }

    /// A goal 3 cm and 0.2 rad away from the nominal palm pose.
    fn nearby_goal(core: &ArmCore) -> Isometry3<f64> {
        let (palm, _) = core.palm_kinematics(&q_nominal());
        Isometry3::from_parts(
            Translation3::from(palm.translation.vector + Vector3::new(0.02, -0.015, 0.015)),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.2) * palm.rotation,
        )
    }

    /// The kinematic loop on the shipped robot: joints follow the command exactly.
    #[test]
    fn tracking_a_static_goal_converges() {
        let m = model();
        let core = ArmCore::new(&m, &Config::default()).unwrap();
        let g = nearby_goal(&core);
        let mut q = q_nominal();
        let mut h = Health::new();
        let mut v_first = None;
        let mut v_last = f64::INFINITY;
        for _ in 0..1500 {
            let out = core.step(
                &ArmInputs {
                    joints: Some(joints(&q)),
                    goal: Some(goal(&g)),
                },
                DT,
                &mut h,
            );
            let law = out.law.expect("the law runs with a goal");
            assert!(law.lyapunov <= v_last * (1.0 + 1e-9) + 1e-18, "V rose");
            v_last = law.lyapunov;
            v_first.get_or_insert(law.lyapunov);
            q += out.vel_ref * DT;
        }
        assert!(!h.is_safe());
        let (palm, _) = core.palm_kinematics(&q);
        let pos_err = (palm.translation.vector - g.translation.vector).norm();
        let rot_err = palm.rotation.angle_to(&g.rotation);
        assert!(pos_err < 1e-6, "position error {pos_err} m");
        assert!(rot_err < 1e-6, "rotation error {rot_err} rad");
        assert!(
            v_first.unwrap() > 1e-4,
            "the goal was not away from the start"
        );
    }

    /// The palm is the flange times the model's tool offset (4.55).
    #[test]
    fn palm_state_is_flange_times_tool() {
        let m = model();
        let core = ArmCore::new(&m, &Config::default()).unwrap();
        let q = q_nominal();
        let qd = Vector6::new(0.1, -0.2, 0.3, 0.0, 0.1, -0.1);
        let out = core.step(
            &ArmInputs {
                joints: Some(ArmJointState::new(Header::default(), &q, &qd)),
                goal: None,
            },
            DT,
            &mut Health::new(),
        );
        let (pose, twist) = out.palm.unwrap();
        let expected = m.arm.fk(&q) * m.tool;
        assert!((pose.translation.vector - expected.translation.vector).norm() < 1e-12);
        assert!(pose.rotation.angle_to(&expected.rotation) < 1e-12);
        // the twist is the palm chain's Jacobian times the measured velocity
        let j = m.palm_chain().jacobian(&q);
        assert!((twist - j * qd).norm() < 1e-10, "{twist} vs {}", j * qd);
        // no goal yet: hold
        assert_eq!(out.vel_ref, Vector6::zeros());
        assert!(out.law.is_none());
    }

    /// A far goal saturates: the vector is scaled onto the limits, its direction kept.
    #[test]
    fn limits_scale_the_vector() {
        let m = model();
        let core = ArmCore::new(&m, &Config::default()).unwrap();
        // the same robot with limits 1000 times wider gives the unscaled command
        let mut wide = m.clone();
        let mut lim = *m.arm.limits();
        for l in &mut lim {
            l.velocity *= 1000.0;
        }
        wide.arm = Chain::new(
            *m.arm.origins(),
            m.arm.axes().map(|a| a.into_inner()),
            *m.arm.tip(),
            lim,
        );
        let free = ArmCore::new(&wide, &Config::default()).unwrap();
        let (palm, _) = core.palm_kinematics(&q_nominal());
        let far = Isometry3::from_parts(
            Translation3::from(palm.translation.vector + Vector3::new(0.3, 0.2, -0.1)),
            palm.rotation,
        );
        let inputs = ArmInputs {
            joints: Some(joints(&q_nominal())),
            goal: Some(goal(&far)),
        };
        let out = core.step(&inputs, DT, &mut Health::new());
        let raw = free.step(&inputs, DT, &mut Health::new()).vel_ref;
        assert!(out.clamped);
        let ratio = (0..6)
            .map(|i| out.vel_ref[i].abs() / m.arm.limits()[i].velocity)
            .fold(0.0, f64::max);
        assert!((ratio - 1.0).abs() < 1e-12, "the largest ratio is {ratio}");
        assert!(
            raw.amax() > 2.0 * out.vel_ref.amax(),
            "the goal must be far enough"
        );
        assert!(
            (out.vel_ref.normalize() - raw.normalize()).norm() < 1e-9,
            "direction changed"
        );
    }

    #[test]
    fn position_limits_cut_only_the_outward_component() {
        let m = model();
        let lim = *m.arm.limits();
        let mut q = q_nominal();
        q[1] = lim[1].upper - 1e-3; // 1 mrad below the upper limit
        q[2] = lim[2].lower - 0.01; // past the lower limit
        let mut qd = Vector6::new(0.5, 1.0, -0.5, 0.2, 0.0, 0.0);
        let cuts = guard_position_limits(&mut qd, &q, &lim, DT);
        assert_eq!(cuts, 2);
        assert!(
            (qd[1] - 1e-3 / DT).abs() < 1e-9,
            "joint 2 stops at the limit: {}",
            qd[1]
        );
        assert_eq!(qd[2], 0.0, "joint 3 may not go further out");
        assert_eq!((qd[0], qd[3]), (0.5, 0.2));
        // moving back in from past the limit is allowed as commanded
        let mut back = Vector6::new(0.0, 0.0, 0.7, 0.0, 0.0, 0.0);
        assert_eq!(guard_position_limits(&mut back, &q, &lim, DT), 0);
        assert_eq!(back[2], 0.7);
    }

    #[test]
    fn out_of_range_joint_state_latches_safe_with_zero_output() {
        let m = model();
        let core = ArmCore::new(&m, &Config::default()).unwrap();
        let g = nearby_goal(&core);
        let mut q = q_nominal();
        q[0] = m.arm.limits()[0].upper + 0.2;
        let mut h = Health::new();
        let out = core.step(
            &ArmInputs {
                joints: Some(joints(&q)),
                goal: Some(goal(&g)),
            },
            DT,
            &mut h,
        );
        assert_eq!(h.safe_reason(), Some((SafeReason::OutOfRange, JOINT_STATE)));
        assert_eq!(out.vel_ref, Vector6::zeros());
        assert!(out.palm.is_none());
        // latched: a good sample afterwards still gives zero, but the palm state again
        let out = core.step(
            &ArmInputs {
                joints: Some(joints(&q_nominal())),
                goal: Some(goal(&g)),
            },
            DT,
            &mut h,
        );
        assert!(h.is_safe());
        assert_eq!(out.vel_ref, Vector6::zeros());
        assert!(out.palm.is_some());
    }
}

#[cfg(test)]
mod props {
    use super::*;
    use handarm_msgs::{Header, Pose, Twist};
    use handarm_testkit::props::{config, fraction, shipped, within};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(config(0x0001_1ca4))]

        /// Whatever the posture, goal and goal twist: every command is within the velocity
        /// limits, and one period of it keeps each joint within its position limits.
        #[test]
        fn commands_respect_every_limit(
            fq in prop::collection::vec(fraction(), 6),
            fg in prop::collection::vec(0.0..=1.0f64, 6),
            twist in prop::collection::vec(-2.0..2.0f64, 6),
        ) {
            let m = shipped();
            let core = ArmCore::new(m, &Config::default()).unwrap();
            let lim = *m.arm.limits();
            let q = within(&lim, &fq);
            let goal = PalmGoal {
                header: Header::default(),
                pose: Pose::from(&m.palm_chain().fk(&within(&lim, &fg))),
                twist: Twist::from(Vector6::from_column_slice(&twist)),
            };
            let mut h = Health::new();
            let out = core.step(
                &ArmInputs { joints: Some(ArmJointState::new(Header::default(), &q, &Vector6::zeros())), goal: Some(goal) },
                2e-3,
                &mut h,
            );
            prop_assert!(!h.is_safe());
            for i in 0..6 {
                prop_assert!(out.vel_ref[i].abs() <= lim[i].velocity * (1.0 + 1e-12));
                let next = q[i] + out.vel_ref[i] * 2e-3;
                prop_assert!(next <= lim[i].upper + 1e-12 && next >= lim[i].lower - 1e-12);
            }
        }

        /// The position guard only shrinks components and never flips their sign.
        #[test]
        fn position_guard_only_shrinks(
            fq in prop::collection::vec(-0.1..=1.1f64, 6),
            qd in prop::collection::vec(-5.0..5.0f64, 6),
        ) {
            let lim = *shipped().arm.limits();
            let q = within(&lim, &fq);
            let raw = Vector6::from_column_slice(&qd);
            let mut v = raw;
            guard_position_limits(&mut v, &q, &lim, 2e-3);
            for i in 0..6 {
                prop_assert!(v[i].abs() <= raw[i].abs());
                prop_assert!(v[i] * raw[i] >= 0.0);
            }
        }
    }
}
