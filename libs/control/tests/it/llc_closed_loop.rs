//! The LLCs in a kinematic closed loop (the joints follow q_dot exactly, integrated at the
//! LLC rate): the arm LLC (4.53)-(4.57) on the PUMA 260 with a tool offset, the finger LLC
//! (4.58)-(4.59) on a DIST-Hand-like 4-joint finger. Each Lyapunov function V = |e|^2 / 2
//! decreases monotonically; joint speed limits scale q_dot without turning it; the
//! finger's null-space task moves the joints toward mid-range without moving the tip.

use crate::common::fixtures::finger;
use crate::common::{config, vec3};
use handarm_control::llc::{
    ArmLlc, ArmLlcConfig, ArmLlcInput, FingerLlc, FingerLlcConfig, FingerLlcInput, ToolOffset,
};
use handarm_model::{Chain, puma260};
use nalgebra::{SVector, Vector3, Vector6};
use proptest::prelude::*;

/// LLC period, s (500 Hz).
const DT: f64 = 2e-3;

fn arm_llc() -> ArmLlc {
    let arm = puma260();
    let qdot_max = SVector::<f64, 6>::from_fn(|i, _| arm.limits()[i].velocity);
    let config = ArmLlcConfig {
        tool: ToolOffset {
            translation: [0.0, 0.02, 0.09],
            rotation: [0.0, 0.0, (0.2f64).sin(), (0.2f64).cos()],
        },
        ..ArmLlcConfig::default()
    };
    ArmLlc::new(config, qdot_max).unwrap()
}

fn q_nominal() -> SVector<f64, 6> {
    SVector::<f64, 6>::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2)
}

/// Runs the arm loop toward a fixed goal; returns (V per step, max |q_dot_i| / limit_i,
/// final q).
fn arm_loop(
    q0: SVector<f64, 6>,
    goal_q: SVector<f64, 6>,
    steps: usize,
) -> (Vec<f64>, f64, SVector<f64, 6>) {
    let arm = puma260();
    let llc = arm_llc();
    let goal = arm.fk(&goal_q) * llc.tool();
    let mut q = q0;
    let mut v = Vec::with_capacity(steps);
    let mut worst_ratio: f64 = 0.0;
    for _ in 0..steps {
        let (flange, jacobian) = arm.fk_jacobian(&q);
        let out = llc
            .step(&ArmLlcInput {
                flange,
                jacobian,
                goal,
                goal_twist: Vector6::zeros(),
            })
            .unwrap();
        v.push(out.lyapunov);
        for i in 0..6 {
            worst_ratio = worst_ratio.max(out.qdot[i].abs() / arm.limits()[i].velocity);
        }
        q += out.qdot * DT;
    }
    (v, worst_ratio, q)
}

fn assert_monotone(v: &[f64]) -> Result<(), TestCaseError> {
    for (k, w) in v.windows(2).enumerate() {
        prop_assert!(
            w[1] <= w[0] * (1.0 + 1e-12) + 1e-20,
            "V rose at step {}: {} -> {}",
            k,
            w[0],
            w[1]
        );
    }
    Ok(())
}

fn finger_llc(chain: &Chain<4>) -> FingerLlc {
    let lo = SVector::<f64, 4>::from_fn(|i, _| chain.limits()[i].lower);
    let hi = SVector::<f64, 4>::from_fn(|i, _| chain.limits()[i].upper);
    FingerLlc::new(FingerLlcConfig::default(), lo, hi).unwrap()
}

fn tip_and_jacobian(
    chain: &Chain<4>,
    q: &SVector<f64, 4>,
) -> (Vector3<f64>, nalgebra::SMatrix<f64, 3, 4>) {
    let (pose, j) = chain.fk_jacobian(q);
    (pose.translation.vector, j.fixed_rows::<3>(0).into_owned())
}

proptest! {
    #![proptest_config(config(48, 0x5eed_0006))]

    /// Arm: V decreases at every cycle, converges, and |q_dot_i| never exceeds its limit
    /// (large errors saturate; the whole vector is scaled).
    #[test]
    fn arm_lyapunov_decreases(d0 in prop::collection::vec(-0.3..0.3f64, 6),
                              dg in prop::collection::vec(-0.5..0.5f64, 6)) {
        let q0 = q_nominal() + SVector::<f64, 6>::from_column_slice(&d0);
        let goal_q = q0 + SVector::<f64, 6>::from_column_slice(&dg);
        let (v, ratio, _) = arm_loop(q0, goal_q, 2500);
        assert_monotone(&v)?;
        prop_assert!(v[v.len() - 1] < 1e-4 * v[0].max(1e-12), "V {} -> {}", v[0], v[v.len() - 1]);
        prop_assert!(ratio <= 1.0 + 1e-12, "joint speed limit exceeded: {}", ratio);
    }

    /// Finger: V = |x_hat - x|^2 / 2 decreases at every cycle toward a reachable tip ref.
    #[test]
    fn finger_lyapunov_decreases(q0 in prop::collection::vec(0.0..1.0f64, 4),
                                 dq in prop::collection::vec(-0.3..0.3f64, 4)) {
        let chain = finger();
        let llc = finger_llc(&chain);
        let q_of = |u: &[f64]| SVector::<f64, 4>::from_fn(|i, _| {
            let l = chain.limits()[i];
            l.lower + (0.15 + 0.7 * u[i]) * (l.upper - l.lower)
        });
        let mut q = q_of(&q0);
        let tip_ref = chain.fk(&(q + SVector::<f64, 4>::from_column_slice(&dq))).translation.vector;
        let mut v = Vec::new();
        for _ in 0..1000 {
            let (tip, jacobian) = tip_and_jacobian(&chain, &q);
            let out = llc.step(&FingerLlcInput { q, jacobian, tip, tip_ref, tip_vel_ref: Vector3::zeros() }).unwrap();
            prop_assert!((jacobian * out.secondary).norm() < 1e-12, "secondary task moves the tip");
            v.push(out.lyapunov);
            q += out.qdot * DT;
        }
        assert_monotone(&v)?;
        prop_assert!(v[v.len() - 1] < 1e-2 * v[0].max(1e-14), "V {} -> {}", v[0], v[v.len() - 1]);
    }

    /// Finger with its tip ref where the tip is: the null-space task lowers the joint-limit
    /// cost H monotonically while the tip stays put.
    #[test]
    fn finger_null_space_keeps_the_tip(q0 in prop::collection::vec(0.0..1.0f64, 4), side in vec3(1.0)) {
        let chain = finger();
        let llc = finger_llc(&chain);
        // start near the limits (a bad posture for the redundant finger): joints 1-2 near
        // either limit, joints 3-4 curled near their upper limit (away from the stretched
        // singular posture q3 = q4 = 0)
        let mut q = SVector::<f64, 4>::from_fn(|i, _| {
            let l = chain.limits()[i];
            let u = if i >= 2 || side[i] > 0.0 { 0.9 + 0.08 * q0[i] } else { 0.02 + 0.08 * q0[i] };
            l.lower + u * (l.upper - l.lower)
        });
        let tip_ref = chain.fk(&q).translation.vector;
        let mut h = Vec::new();
        for _ in 0..1000 {
            let (tip, jacobian) = tip_and_jacobian(&chain, &q);
            let out = llc.step(&FingerLlcInput { q, jacobian, tip, tip_ref, tip_vel_ref: Vector3::zeros() }).unwrap();
            h.push(out.limit_cost);
            q += out.qdot * DT;
        }
        let drift = (chain.fk(&q).translation.vector - tip_ref).norm();
        prop_assert!(drift < 1e-5, "tip drifted {} m", drift);
        // dH = -k grad H^T P grad H dt <= 0 to first order; the primary task's correction of
        // the O(dt^2) tip drift may add O(dt^2) terms.
        for w in h.windows(2) {
            prop_assert!(w[1] <= w[0] + 1e-8, "H rose: {} -> {}", w[0], w[1]);
        }
        prop_assert!(h[h.len() - 1] < h[0] - 1e-3, "H did not drop: {} -> {}", h[0], h[h.len() - 1]);
    }
}

/// The arm passes its wrist singularity (q5 from +0.3 to -0.3 through 0) while tracking:
/// q_dot stays bounded and V still decreases monotonically.
#[test]
fn arm_through_the_wrist_singularity() {
    let mut q0 = q_nominal();
    q0[4] = 0.3;
    let mut goal_q = q0;
    goal_q[4] = -0.3;
    goal_q[3] += 0.2;
    let (v, ratio, q_end) = arm_loop(q0, goal_q, 3000);
    assert!(
        q_end[4] < -0.2,
        "the wrist must have crossed q5 = 0: q5 = {}",
        q_end[4]
    );
    for w in v.windows(2) {
        assert!(
            w[1] <= w[0] * (1.0 + 1e-12) + 1e-20,
            "V rose: {} -> {}",
            w[0],
            w[1]
        );
    }
    assert!(ratio <= 1.0 + 1e-12);
    assert!(
        v[v.len() - 1] < 1e-3 * v[0],
        "V {} -> {}",
        v[0],
        v[v.len() - 1]
    );
}

/// Feed-forward: a palm goal moving at a constant twist is tracked with an error that
/// stays at the sampling level (no ramp error), with the LLC gain alone. (The run stays
/// clear of damped postures, where the feed-forward cannot be realized exactly.)
#[test]
fn arm_tracks_a_moving_goal() {
    let arm = puma260();
    let llc = arm_llc();
    let mut q = q_nominal();
    let mut goal = arm.fk(&q) * llc.tool();
    let twist = Vector6::new(-0.01, 0.01, 0.01, 0.0, 0.05, 0.05);
    let mut worst: f64 = 0.0;
    for _ in 0..400 {
        let (flange, jacobian) = arm.fk_jacobian(&q);
        let out = llc
            .step(&ArmLlcInput {
                flange,
                jacobian,
                goal,
                goal_twist: twist,
            })
            .unwrap();
        assert_eq!(
            out.damped, 0,
            "the test trajectory must avoid damped postures"
        );
        worst = worst.max(out.error.norm());
        q += out.qdot * DT;
        goal = handarm_control::frames::integrate_pose(&goal, &twist, DT);
    }
    // the Euler step leaves O(dt^2) errors; far below the ramp error |twist| / gamma
    let ramp = twist.norm() / llc.config().gamma;
    assert!(worst < 1e-3 * ramp, "tracking error {worst} vs ramp {ramp}");
}

/// The shipped DIST-Hand (robots/): every finger's LLC drives its contact point to a
/// reachable ref with V decreasing at every cycle, and the arm LLC with the shipped tool
/// offset (4.55) does the same for the palm.
#[test]
fn shipped_hand_arm() {
    let ha = handarm_model::HandArm::load_shipped().expect("shipped robot description");
    for (f, chain) in ha.fingers.iter().enumerate() {
        let llc = finger_llc(chain);
        let mid = SVector::<f64, 4>::from_fn(|i, _| {
            let l = chain.limits()[i];
            l.lower + 0.4 * (l.upper - l.lower)
        });
        let mut q = mid;
        let target = mid + SVector::<f64, 4>::new(0.1, 0.15, -0.1, 0.1);
        let tip_ref = chain.fk(&target).translation.vector;
        let mut v = Vec::new();
        for _ in 0..1500 {
            let (tip, jacobian) = tip_and_jacobian(chain, &q);
            let out = llc
                .step(&FingerLlcInput {
                    q,
                    jacobian,
                    tip,
                    tip_ref,
                    tip_vel_ref: Vector3::zeros(),
                })
                .unwrap();
            v.push(out.lyapunov);
            q += out.qdot * DT;
        }
        assert_monotone(&v).unwrap_or_else(|e| panic!("finger {f}: {e}"));
        assert!(
            v[v.len() - 1] < 1e-2 * v[0],
            "finger {f}: V {} -> {}",
            v[0],
            v[v.len() - 1]
        );
    }

    let config = ArmLlcConfig {
        tool: ToolOffset::from(&ha.tool),
        ..ArmLlcConfig::default()
    };
    let qdot_max = SVector::<f64, 6>::from_fn(|i, _| ha.arm.limits()[i].velocity);
    let llc = ArmLlc::new(config, qdot_max).unwrap();
    let mut q = q_nominal();
    let goal_q = q + SVector::<f64, 6>::new(0.1, -0.1, 0.1, 0.2, -0.2, 0.3);
    assert!((llc.tool().translation.vector - ha.tool.translation.vector).norm() < 1e-15);
    assert!(llc.tool().rotation.angle_to(&ha.tool.rotation) < 1e-12);
    let goal = ha.arm.fk(&goal_q) * llc.tool();
    let mut v = Vec::new();
    for _ in 0..2500 {
        let (flange, jacobian) = ha.arm.fk_jacobian(&q);
        let out = llc
            .step(&ArmLlcInput {
                flange,
                jacobian,
                goal,
                goal_twist: Vector6::zeros(),
            })
            .unwrap();
        v.push(out.lyapunov);
        q += out.qdot * DT;
    }
    assert_monotone(&v).unwrap();
    assert!(
        v[v.len() - 1] < 1e-4 * v[0],
        "arm: V {} -> {}",
        v[0],
        v[v.len() - 1]
    );
}
