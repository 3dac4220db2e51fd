//! The pure part of one llc-finger cycle: validated inputs in, the command and the
//! fingertip state out. No ports, no clock: the unit tests drive it in a kinematic loop.
//!
//! Per cycle: the contact point x_i,H of finger i in the palm frame and its linear Jacobian
//! J_L (4.59) from the finger chain (palm -> contact point); with a ref,
//! q_dot = J_L* (x_hat_dot + gamma (x_hat - x)) + P (-k grad H) (4.58), the second term the
//! joint-limit task in the null space of J_L; scaled into the URDF velocity limits with its
//! direction kept ([`scale_into_limits`]); then any component that would carry a joint past
//! its position limit within one period is cut. Before the first ref, and in SAFE, the
//! command is zero (the finger holds).
//!
//! The grasp force: the fingertip force `J_L^+T tau` from the tendons' joint torques that
//! vllc-finger reports ([`handarm_control::force::tip_force`], (2.26), (4.63)), tared while
//! no force is commanded, goes out on `tip_state`; with a normal force ref on `tip_ref`,
//! the force loop ([`handarm_control::force::ForceLoop`]) moves the position ref along the
//! inward contact normal by its offset `s`, so the finger presses until the tendons say the
//! force is there.

use handarm_control::force::{ForceLoop, ForceLoopOutput, tip_force};
use handarm_control::llc::{
    FINGER_JOINTS, FingerLlc, FingerLlcInput, FingerLlcOutput, scale_into_limits,
};
use handarm_model::{Chain, HandArm, JointLimit, guard_position_limits};
use handarm_msgs::codes::SafeReason;
use handarm_msgs::{FingerJointState, FingertipRef};
use handarm_runtime::Health;
use nalgebra::{SMatrix, SVector, Vector3};

use crate::{Config, LlcFingerError};

/// Input index of `finger/<i>/joint_state` (bit 0 of `stale_mask`, `safe_input` 0).
pub const JOINT_STATE: u32 = handarm_runtime::llc::JOINT_STATE;
/// Input index of `finger/<i>/tip_ref` (bit 1 of `stale_mask`, `safe_input` 1).
pub const TIP_REF: u32 = handarm_runtime::llc::GOAL;

/// Joint vector of one finger.
pub type FingerVector = SVector<f64, FINGER_JOINTS>;

/// The inputs of one cycle, as the guarded ports delivered them (`None`: missing, stale or
/// invalid this cycle).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FingerInputs {
    /// `finger/<i>/joint_state`.
    pub joints: Option<FingerJointState>,
    /// `finger/<i>/tip_ref`.
    pub tip_ref: Option<FingertipRef>,
}

/// What one cycle publishes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerOutputs {
    /// `finger/<i>/joint_vel_ref`: q_dot_ref, rad/s, within the velocity limits; zero in
    /// SAFE and before the first ref.
    pub vel_ref: FingerVector,
    /// `finger/<i>/tip_state`: contact-point position, m, palm frame; `None` without a
    /// valid joint state.
    pub tip: Option<Vector3<f64>>,
    /// the fingertip force on the object (tared, N, palm frame) and the force loop's
    /// offset along the normal (m)
    pub force: Option<ForceLoopOutput>,
    /// The law's full output when it ran this cycle (before limit scaling).
    pub law: Option<FingerLlcOutput>,
    /// Whether the command was clamped (velocity scaling or position cut).
    pub clamped: bool,
}

impl FingerOutputs {
    fn hold(tip: Option<Vector3<f64>>, force: Option<ForceLoopOutput>) -> Self {
        Self {
            vel_ref: FingerVector::zeros(),
            tip,
            force,
            law: None,
            clamped: false,
        }
    }
}

/// The LLC of finger i on the robot description's finger chain and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerCore {
    finger: usize,
    law: FingerLlc,
    /// palm frame -> contact point of finger i
    chain: Chain<FINGER_JOINTS>,
    qdot_max: FingerVector,
    /// allowed excess of a measured angle over its limit, rad
    range_margin: f64,
    /// the grasp-force loop (state between cycles)
    force: ForceLoop,
}

impl FingerCore {
    /// The LLC of finger `finger` of `model` (chain, position and velocity limits) with the
    /// gains of `config`.
    pub fn new(model: &HandArm, finger: usize, config: &Config) -> Result<Self, LlcFingerError> {
        let chain = model
            .fingers
            .get(finger)
            .ok_or(LlcFingerError::Finger {
                finger,
                fingers: model.fingers.len(),
            })?
            .clone();
        let lim = chain.limits();
        let q_min = FingerVector::from_fn(|i, _| lim[i].lower);
        let q_max = FingerVector::from_fn(|i, _| lim[i].upper);
        let qdot_max = FingerVector::from_fn(|i, _| lim[i].velocity);
        if qdot_max.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(LlcFingerError::Control(
                handarm_control::ControlError::InvalidConfig {
                    field: "finger velocity limits",
                    reason: "must be finite and > 0",
                },
            ));
        }
        Ok(Self {
            finger,
            law: FingerLlc::new(config.law(), q_min, q_max)?,
            chain,
            qdot_max,
            range_margin: config.safety.joint_range_margin_mrad as f64 * 1e-3,
            force: ForceLoop::new(config.force)?,
        })
    }

    /// The finger index i.
    pub fn finger(&self) -> usize {
        self.finger
    }

    /// The finger law.
    pub fn law(&self) -> &FingerLlc {
        &self.law
    }

    /// The joint limits of the finger chain.
    pub fn limits(&self) -> &[JointLimit; FINGER_JOINTS] {
        self.chain.limits()
    }

    /// Contact point x_i,H (palm frame, m) and its linear Jacobian J_L (4.59) at `q`.
    pub fn tip_kinematics(
        &self,
        q: &FingerVector,
    ) -> (Vector3<f64>, SMatrix<f64, 3, FINGER_JOINTS>) {
        let (pose, j) = self.chain.fk_jacobian(q);
        (pose.translation.vector, j.fixed_rows::<3>(0).into_owned())
    }

    /// Whether every measured angle is within its limit widened by the range margin.
    pub fn in_range(&self, q: &FingerVector) -> bool {
        let m = self.range_margin;
        self.chain
            .limits()
            .iter()
            .zip(q.iter())
            .all(|(l, &qi)| qi >= l.lower - m && qi <= l.upper + m)
    }

    /// One cycle with period `dt_s`. Latches SAFE in `health` on an out-of-range joint
    /// state, a sample of another finger, or a failing law; in SAFE the command is zero and
    /// the force loop's offset is dropped.
    pub fn step(&mut self, inputs: &FingerInputs, dt_s: f64, health: &mut Health) -> FingerOutputs {
        let Some(js) = inputs.joints else {
            return FingerOutputs::hold(None, None);
        };
        let q = js.q_vec();
        if js.finger as usize != self.finger || !self.in_range(&q) {
            health.trip(SafeReason::OutOfRange, JOINT_STATE);
            return FingerOutputs::hold(None, None);
        }
        let (tip, jacobian) = self.tip_kinematics(&q);
        let raw = tip_force(&jacobian, &js.tendon_torque_vec());
        let r = match inputs.tip_ref {
            Some(r) if r.finger as usize != self.finger => {
                health.trip(SafeReason::OutOfRange, TIP_REF);
                let force = self.force.step(&raw, &Vector3::zeros(), 0.0, 0.0, dt_s);
                return FingerOutputs::hold(Some(tip), Some(force));
            }
            Some(r) if !health.is_safe() => r,
            _ => {
                let force = self.force.step(&raw, &Vector3::zeros(), 0.0, 0.0, dt_s);
                return FingerOutputs::hold(Some(tip), Some(force));
            }
        };
        let normal = r.normal_vec();
        let along = normal.dot(&(tip - r.position_vec()));
        let force = self.force.step(&raw, &normal, r.normal_force, along, dt_s);
        let tip_ref = r.position_vec() + normal * force.squeeze;
        let out = match self.law.step(&FingerLlcInput {
            q,
            jacobian,
            tip,
            tip_ref,
            tip_vel_ref: r.velocity_vec(),
        }) {
            Ok(out) => out,
            Err(e) => {
                tracing::error!(error = %e, finger = self.finger, "finger law failed");
                health.trip(SafeReason::Internal, handarm_runtime::NO_INPUT);
                return FingerOutputs::hold(Some(tip), Some(force));
            }
        };
        let (mut qdot, scale) = scale_into_limits(&out.qdot, &self.qdot_max);
        let cuts = guard_position_limits(&mut qdot, &q, self.chain.limits(), dt_s);
        FingerOutputs {
            vel_ref: qdot,
            tip: Some(tip),
            force: Some(force),
            law: Some(out),
            clamped: scale < 1.0 || cuts > 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handarm_msgs::Header;

    const DT: f64 = 2e-3;
    /// The index finger.
    const I: usize = 1;

    fn model() -> HandArm {
        HandArm::load_shipped().unwrap()
    }

    fn q0() -> FingerVector {
        FingerVector::new(0.05, 0.2, 0.3, 0.2)
    }

    fn joints(finger: usize, q: &FingerVector) -> FingerJointState {
        FingerJointState::new(Header::default(), finger as u32, q, &FingerVector::zeros())
    }

    fn tip_ref(finger: usize, x: &Vector3<f64>) -> FingertipRef {
        FingertipRef::new(Header::default(), finger as u32, x, &Vector3::zeros())
    }

    /// The kinematic loop on the shipped index finger, toward a reachable contact point.
    #[test]
    fn tracking_a_static_ref_converges() {
        let m = model();
        let mut core = FingerCore::new(&m, I, &Config::default()).unwrap();
        let (x0, _) = core.tip_kinematics(&q0());
        let (target, _) = core.tip_kinematics(&(q0() + FingerVector::new(0.1, 0.2, 0.15, 0.1)));
        assert!(
            (target - x0).norm() > 5e-3,
            "the ref is away from the start"
        );
        let mut q = q0();
        let mut h = Health::new();
        let mut v_last = f64::INFINITY;
        for _ in 0..1500 {
            let out = core.step(
                &FingerInputs {
                    joints: Some(joints(I, &q)),
                    tip_ref: Some(tip_ref(I, &target)),
                },
                DT,
                &mut h,
            );
            let law = out.law.expect("the law runs with a ref");
            assert!(law.lyapunov <= v_last * (1.0 + 1e-9) + 1e-18, "V rose");
            v_last = law.lyapunov;
            q += out.vel_ref * DT;
        }
        assert!(!h.is_safe());
        let (x, _) = core.tip_kinematics(&q);
        assert!(
            (x - target).norm() < 1e-6,
            "tip error {} m",
            (x - target).norm()
        );
        // the tip state is the chain's contact point in the palm frame
        let out = core.step(
            &FingerInputs {
                joints: Some(joints(I, &q)),
                tip_ref: None,
            },
            DT,
            &mut h,
        );
        let expected = m.fingers[I].fk(&q).translation.vector;
        assert!((out.tip.unwrap() - expected).norm() < 1e-15);
        assert_eq!(out.vel_ref, FingerVector::zeros(), "no ref: hold");
    }

    /// At the ref, the command is the null-space task alone: it moves the joints toward
    /// mid-range and does not move the tip.
    #[test]
    fn null_space_task_moves_joints_not_the_tip() {
        let m = model();
        let mut core = FingerCore::new(&m, I, &Config::default()).unwrap();
        let q = FingerVector::new(0.3, 0.7, -0.6, 0.6); // near the limits
        let (x, j) = core.tip_kinematics(&q);
        let out = core.step(
            &FingerInputs {
                joints: Some(joints(I, &q)),
                tip_ref: Some(tip_ref(I, &x)),
            },
            DT,
            &mut Health::new(),
        );
        assert!(
            out.vel_ref.norm() > 1e-2,
            "the limit task acts: {}",
            out.vel_ref
        );
        assert!(
            (j * out.vel_ref).norm() < 1e-9,
            "the tip moves: {}",
            j * out.vel_ref
        );
        let (h0, grad) = core.law().limit_cost(&q);
        assert!(grad.dot(&out.vel_ref) < 0.0, "H = {h0} must decrease");
    }

    /// A far ref saturates: the vector is scaled onto the limits, its direction kept.
    #[test]
    fn limits_scale_the_vector() {
        let m = model();
        let mut core = FingerCore::new(&m, I, &Config::default()).unwrap();
        let mut wide = m.clone();
        let c = &m.fingers[I];
        let mut lim = *c.limits();
        for l in &mut lim {
            l.velocity *= 1000.0;
        }
        wide.fingers[I] = Chain::new(
            *c.origins(),
            c.axes().map(|a| a.into_inner()),
            *c.tip(),
            lim,
        );
        let mut free = FingerCore::new(&wide, I, &Config::default()).unwrap();
        let (x, _) = core.tip_kinematics(&q0());
        let inputs = FingerInputs {
            joints: Some(joints(I, &q0())),
            tip_ref: Some(tip_ref(I, &(x + Vector3::new(0.0, 0.03, -0.05)))),
        };
        let out = core.step(&inputs, DT, &mut Health::new());
        let raw = free.step(&inputs, DT, &mut Health::new()).vel_ref;
        assert!(out.clamped);
        let ratio = (0..4)
            .map(|i| out.vel_ref[i].abs() / c.limits()[i].velocity)
            .fold(0.0, f64::max);
        assert!((ratio - 1.0).abs() < 1e-12, "the largest ratio is {ratio}");
        assert!(
            raw.amax() > 2.0 * out.vel_ref.amax(),
            "the ref must be far enough"
        );
        assert!(
            (out.vel_ref.normalize() - raw.normalize()).norm() < 1e-9,
            "direction changed"
        );
    }

    #[test]
    fn samples_of_another_finger_or_out_of_range_latch_safe() {
        let m = model();
        let mut core = FingerCore::new(&m, I, &Config::default()).unwrap();
        let (x, _) = core.tip_kinematics(&q0());
        let target = x + Vector3::new(0.0, 0.0, 0.01);
        let mut h = Health::new();
        let out = core.step(
            &FingerInputs {
                joints: Some(joints(I, &q0())),
                tip_ref: Some(tip_ref(2, &target)),
            },
            DT,
            &mut h,
        );
        assert_eq!(h.safe_reason(), Some((SafeReason::OutOfRange, TIP_REF)));
        assert_eq!(out.vel_ref, FingerVector::zeros());
        let mut h = Health::new();
        core.step(
            &FingerInputs {
                joints: Some(joints(0, &q0())),
                tip_ref: Some(tip_ref(I, &target)),
            },
            DT,
            &mut h,
        );
        assert_eq!(h.safe_reason(), Some((SafeReason::OutOfRange, JOINT_STATE)));
        let mut h = Health::new();
        let mut q = q0();
        q[2] = core.limits()[2].lower - 0.3;
        let out = core.step(
            &FingerInputs {
                joints: Some(joints(I, &q)),
                tip_ref: Some(tip_ref(I, &target)),
            },
            DT,
            &mut h,
        );
        assert_eq!(h.safe_reason(), Some((SafeReason::OutOfRange, JOINT_STATE)));
        assert_eq!(out.vel_ref, FingerVector::zeros());
        assert!(out.tip.is_none());
        // an index past the hand is refused at set-up
        assert!(matches!(
            FingerCore::new(&m, 4, &Config::default()),
            Err(LlcFingerError::Finger {
                finger: 4,
                fingers: 4
            })
        ));
    }

    #[test]
    fn position_limits_cut_only_the_outward_component() {
        let m = model();
        let lim = *m.fingers[I].limits();
        let mut q = q0();
        q[1] = lim[1].upper - 2e-3;
        let mut qd = FingerVector::new(0.5, 3.0, -0.5, 0.2);
        assert_eq!(guard_position_limits(&mut qd, &q, &lim, DT), 1);
        assert!((qd[1] - 1.0).abs() < 1e-9, "stops at the limit: {}", qd[1]);
        assert_eq!((qd[0], qd[2], qd[3]), (0.5, -0.5, 0.2));
    }
}

#[cfg(test)]
mod props {
    use super::*;
    use handarm_msgs::Header;
    use handarm_testkit::props::{config, fraction, shipped, within};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(config(0x0001_1cf1))]

        /// Whatever the finger, posture and ref (up to 5 cm away, up to 0.5 m/s): every
        /// command is within the velocity limits, and one period of it keeps each joint
        /// within its position limits.
        #[test]
        fn commands_respect_every_limit(
            finger in 0usize..4,
            fq in prop::collection::vec(fraction(), 4),
            dx in prop::collection::vec(-0.05..0.05f64, 3),
            v in prop::collection::vec(-0.5..0.5f64, 3),
        ) {
            let m = shipped();
            let mut core = FingerCore::new(m, finger, &Config::default()).unwrap();
            let lim = *m.fingers[finger].limits();
            let q = within(&lim, &fq);
            let (x, _) = core.tip_kinematics(&q);
            let r = FingertipRef::new(
                Header::default(),
                finger as u32,
                &(x + Vector3::from_column_slice(&dx)),
                &Vector3::from_column_slice(&v),
            );
            let js = FingerJointState::new(Header::default(), finger as u32, &q, &FingerVector::zeros());
            let mut h = Health::new();
            let out = core.step(&FingerInputs { joints: Some(js), tip_ref: Some(r) }, 2e-3, &mut h);
            prop_assert!(!h.is_safe());
            for i in 0..4 {
                prop_assert!(out.vel_ref[i].abs() <= lim[i].velocity * (1.0 + 1e-12));
                let next = q[i] + out.vel_ref[i] * 2e-3;
                prop_assert!(next <= lim[i].upper + 1e-12 && next >= lim[i].lower - 1e-12);
            }
        }
    }
}
