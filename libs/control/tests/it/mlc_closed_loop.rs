//! The MLC (4.1)-(4.32) in a kinematic closed loop: the palm follows p' exactly (ideal arm
//! LLC), the fingertips follow their velocity refs exactly in the palm frame (ideal finger
//! LLCs), the object is where the fingertips are. The object error e then decays no slower
//! than exp(-(gamma_A + gamma_H) t) (4.32), up to the sampling error of the loop; without
//! the feed-forward term a moving goal leaves the ramp error of the thesis' Figs. 5.2-5.5.
//! Also: the goal-frame integration (4.29) keeps R orthonormal over 10^6 steps.

use crate::common::{axis, config, vec3};
use handarm_control::frames::integrate_pose;
use handarm_control::mlc::{FeedForward, GainScheduler, Mlc, MlcConfig, MlcGains, MlcInput};
use handarm_control::pose::GraspGeometry;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use proptest::prelude::*;

const DT: f64 = 1e-3;

fn sigma() -> [Vector3<f64>; 4] {
    [
        Vector3::new(0.03, 0.015, 0.0),
        Vector3::new(0.03, -0.015, 0.0),
        Vector3::new(0.0, 0.0, 0.03),
        Vector3::new(-0.03, 0.0, 0.0),
    ]
}

/// Initial palm pose, object-in-palm pose, and fingertips (palm frame) holding it.
fn initial() -> (Isometry3<f64>, Isometry3<f64>, [Vector3<f64>; 4]) {
    let palm = Isometry3::from_parts(
        Translation3::new(0.4, 0.1, 0.3),
        UnitQuaternion::from_euler_angles(0.3, -0.5, 1.0),
    );
    let obj = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.09),
        UnitQuaternion::from_euler_angles(0.1, 0.2, -0.3),
    );
    let s = sigma();
    let tips = std::array::from_fn(|i| (obj * Point3::from(s[i])).coords);
    (palm, obj, tips)
}

/// Runs the loop for `steps` cycles; calls `check(k, t, |e|)` each cycle before moving.
#[allow(clippy::too_many_arguments)]
fn run(
    mlc: &mut Mlc<4>,
    goal0: Isometry3<f64>,
    goal_twist: Vector6<f64>,
    gains: impl Fn(f64) -> MlcGains,
    steps: usize,
    mut check: impl FnMut(usize, f64, f64, MlcGains),
) -> (Isometry3<f64>, [Vector3<f64>; 4], Vector6<f64>) {
    let (mut palm, _, mut tips) = initial();
    let mut goal = goal0;
    let mut last = Vector6::zeros();
    for k in 0..steps {
        let t = k as f64 * DT;
        let g = gains(t);
        let out = mlc
            .step(&MlcInput {
                palm,
                tips,
                goal,
                goal_twist,
                gains: g,
                dt: DT,
            })
            .unwrap();
        check(k, t, out.error.norm(), g);
        last = out.error;
        // ideal LLCs: the palm moves with p', the tips with their refs (palm frame)
        palm = integrate_pose(&palm, &out.palm_goal_twist, DT);
        for (ti, vi) in tips.iter_mut().zip(out.tip_vel_ref.iter()) {
            *ti += vi * DT;
        }
        goal = integrate_pose(&goal, &goal_twist, DT);
    }
    (palm, tips, last)
}

fn goal_from(offset: Vector3<f64>, axis: Vector3<f64>, angle: f64) -> Isometry3<f64> {
    let (palm, obj, _) = initial();
    let o = palm * obj;
    Isometry3::from_parts(
        Translation3::from(o.translation.vector + offset),
        UnitQuaternion::from_scaled_axis(axis * angle) * o.rotation,
    )
}

/// Relative slack allowed over exp(-gamma t): the sampling error of a 1 kHz loop.
const REL_TOL: f64 = 1e-2;
/// Absolute slack (m, rad): rounding and the O(dt^2) rigidity error of Euler fingertips.
const ABS_TOL: f64 = 1e-6;

proptest! {
    #![proptest_config(config(48, 0x5eed_0005))]

    /// Fixed goal, any gains, rotation errors up to 3.1 rad: |e(t)| <= |e(0)| exp(-(gamma_A + gamma_H) t).
    #[test]
    fn error_decays_at_the_summed_rate(offset in vec3(0.05), ax in axis(), angle in 0.0..3.1f64,
                                       gamma_a in 0.0..2.0f64, gamma_h in 0.0..2.0f64) {
        prop_assume!(gamma_a + gamma_h > 0.3);
        let gains = MlcGains { gamma_h, gamma_a, gamma_d: 5.0 };
        let grasp = GraspGeometry::new(sigma()).unwrap();
        let mut mlc = Mlc::new(grasp, MlcConfig::default()).unwrap();
        let goal = goal_from(offset, ax.into_inner(), angle);
        let gamma = gamma_a + gamma_h;
        let mut e0 = None;
        let mut worst: f64 = 0.0;
        run(&mut mlc, goal, Vector6::zeros(), |_| gains, 2000, |_, t, e, _| {
            let e0 = *e0.get_or_insert(e);
            let bound = e0 * (-gamma * t).exp();
            worst = worst.max((e - bound) / (bound * REL_TOL + ABS_TOL));
        });
        prop_assert!(worst <= 1.0, "error above the exp bound: {}", worst);
        // p' stays a proper rotation after integration
        let q = mlc.palm_goal().unwrap().rotation;
        prop_assert!((q.into_inner().norm() - 1.0).abs() < 1e-12);
    }

    /// A goal moving at constant twist: with feed-forward the bound still holds; without it
    /// (the thesis' law) e settles at the ramp error q_a_dot / (gamma_A + gamma_H).
    #[test]
    fn feedforward_removes_the_ramp_error(offset in vec3(0.03), ax in axis(), angle in 0.0..0.5f64,
                                          v in vec3(0.02), w in vec3(0.1),
                                          gamma_a in 0.5..2.0f64, gamma_h in 0.5..2.0f64) {
        let gains = MlcGains { gamma_h, gamma_a, gamma_d: 5.0 };
        let twist = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        prop_assume!(twist.norm() > 1e-3);
        let gamma = gamma_a + gamma_h;
        let goal = goal_from(offset, ax.into_inner(), angle);
        let grasp = GraspGeometry::new(sigma()).unwrap();

        let mut with_ff = Mlc::new(grasp, MlcConfig::default()).unwrap();
        let mut e0 = None;
        let mut worst: f64 = 0.0;
        run(&mut with_ff, goal, twist, |_| gains, 3000, |_, t, e, _| {
            let e0 = *e0.get_or_insert(e);
            let bound = e0 * (-gamma * t).exp();
            worst = worst.max((e - bound) / (bound * REL_TOL + ABS_TOL + 1e-3 * twist.norm() * DT));
        });
        prop_assert!(worst <= 1.0, "with feed-forward: error above the exp bound: {}", worst);

        let thesis = MlcConfig {
            feedforward: FeedForward { enabled: false, ..FeedForward::default() },
            ..MlcConfig::default()
        };
        let mut without = Mlc::new(grasp, thesis).unwrap();
        let (_, _, e_end) = run(&mut without, goal, twist, |_| gains, 8000, |_, _, _, _| {});
        let ramp = twist / gamma;
        // d -> -v_a / gamma exactly; rho -> -w_a / gamma to first order in |w_a| / gamma
        prop_assert!((e_end + ramp).norm() < 0.05 * ramp.norm() + 1e-6,
                     "e_end {:?} vs ramp {:?}", e_end, -ramp);
    }

    /// Gains moved smoothly from arm to hand during the task (GainScheduler): the bound
    /// becomes exp(-integral of (gamma_A + gamma_H) dt).
    #[test]
    fn scheduled_gains_keep_the_bound(offset in vec3(0.05), ax in axis(), angle in 0.0..1.0f64,
                                      t_switch in 0.0..1.0f64, duration in 0.0..1.0f64) {
        let arm = MlcGains { gamma_h: 0.2, gamma_a: 2.0, gamma_d: 5.0 };
        let hand = MlcGains { gamma_h: 2.0, gamma_a: 0.1, gamma_d: 5.0 };
        let mut sched = GainScheduler::new(arm);
        sched.set_target(t_switch, hand, duration).unwrap();
        let goal = goal_from(offset, ax.into_inner(), angle);
        let mut mlc = Mlc::new(GraspGeometry::new(sigma()).unwrap(), MlcConfig::default()).unwrap();
        let mut e0 = None;
        let mut integral: f64 = 0.0;
        let mut worst: f64 = 0.0;
        run(&mut mlc, goal, Vector6::zeros(), |t| sched.gains_at(t), 2500, |_, _, e, g| {
            let e0 = *e0.get_or_insert(e);
            let bound = e0 * (-integral).exp();
            worst = worst.max((e - bound) / (bound * REL_TOL + ABS_TOL));
            integral += (g.gamma_a + g.gamma_h) * DT;
        });
        prop_assert!(worst <= 1.0, "error above the scheduled bound: {}", worst);
    }
}

/// gamma_A = 0: the arm holds p' where it started (pure hand motion); gamma_H = 0: the
/// fingertips stay still in the palm (pure arm motion, rigid gripper).
#[test]
fn each_subsystem_alone() {
    let grasp = GraspGeometry::new(sigma()).unwrap();
    let goal = goal_from(Vector3::new(0.01, -0.02, 0.005), Vector3::z(), 0.3);
    let (palm0, _, tips0) = initial();

    let mut hand_only = Mlc::new(grasp, MlcConfig::default()).unwrap();
    let g = MlcGains {
        gamma_h: 1.0,
        gamma_a: 0.0,
        gamma_d: 5.0,
    };
    let (palm, _, e) = run(
        &mut hand_only,
        goal,
        Vector6::zeros(),
        |_| g,
        3000,
        |_, _, _, _| {},
    );
    assert!((palm.translation.vector - palm0.translation.vector).norm() < 1e-15);
    assert!(palm.rotation.angle_to(&palm0.rotation) < 1e-12);
    assert!(
        e.norm() < 0.06 * 0.3,
        "hand alone still converges: {}",
        e.norm()
    );

    let mut arm_only = Mlc::new(grasp, MlcConfig::default()).unwrap();
    let g = MlcGains {
        gamma_h: 0.0,
        gamma_a: 1.0,
        gamma_d: 5.0,
    };
    let (_, tips, e) = run(
        &mut arm_only,
        goal,
        Vector6::zeros(),
        |_| g,
        3000,
        |_, _, _, _| {},
    );
    for (a, b) in tips.iter().zip(tips0.iter()) {
        assert!((a - b).norm() < 1e-12);
    }
    assert!(
        e.norm() < 0.06 * 0.3,
        "arm alone still converges: {}",
        e.norm()
    );
}

/// A disturbed grasp (one fingertip pushed 2 mm off) is pulled back to the reference
/// mutual distances (4.4)-(4.9) with the object error held at zero.
#[test]
fn distance_keeping_restores_the_grasp() {
    let grasp = GraspGeometry::new(sigma()).unwrap();
    let mut mlc = Mlc::new(grasp, MlcConfig::default()).unwrap();
    let (palm, obj, mut tips) = initial();
    tips[2] += Vector3::new(0.002, -0.001, 0.0005);
    let goal = palm * obj;
    let g = MlcGains {
        gamma_h: 0.0,
        gamma_a: 0.0,
        gamma_d: 5.0,
    };
    let dist_err = |tips: &[Vector3<f64>; 4]| {
        let mut m: f64 = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                if i != j {
                    m = m.max(((tips[j] - tips[i]).norm() - grasp.distance(i, j)).abs());
                }
            }
        }
        m
    };
    let start = dist_err(&tips);
    for _ in 0..2000 {
        let out = mlc
            .step(&MlcInput {
                palm,
                tips,
                goal,
                goal_twist: Vector6::zeros(),
                gains: g,
                dt: DT,
            })
            .unwrap();
        for (ti, vi) in tips.iter_mut().zip(out.tip_vel_distance.iter()) {
            *ti += vi * DT;
        }
    }
    let end = dist_err(&tips);
    assert!(start > 1e-3 && end < 1e-3 * start, "{start} -> {end}");
}

/// (4.29) integrated 10^6 times keeps R orthonormal and matches the closed form
/// exp([w t]) R0 for a constant twist.
#[test]
fn goal_integration_has_no_drift() {
    let w = Vector3::new(0.3, -0.2, 0.5);
    let v = Vector3::new(0.01, 0.02, -0.03);
    let twist = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
    let p0 = Isometry3::from_parts(
        Translation3::new(0.1, 0.2, 0.3),
        UnitQuaternion::from_euler_angles(0.4, 0.1, -0.7),
    );
    let n = 1_000_000;
    let mut p = p0;
    for _ in 0..n {
        p = integrate_pose(&p, &twist, DT);
    }
    let t = n as f64 * DT;
    let r = p.rotation.to_rotation_matrix();
    let ortho = (r.matrix().transpose() * r.matrix() - nalgebra::Matrix3::identity()).amax();
    assert!(ortho < 1e-13, "R^T R - I = {ortho:e}");
    assert!((p.rotation.into_inner().norm() - 1.0).abs() < 1e-14);
    let exact = UnitQuaternion::from_scaled_axis(w * t) * p0.rotation;
    assert!(
        p.rotation.angle_to(&exact) < 1e-7,
        "drift {:e} rad",
        p.rotation.angle_to(&exact)
    );
    let x_exact = p0.translation.vector + v * t;
    assert!((p.translation.vector - x_exact).norm() < 1e-9);
}

/// Three grasping fingertips (the three-point estimate (4.12)-(4.23) in the loop): the
/// same exponential bound.
#[test]
fn three_fingertips_decay_at_the_summed_rate() {
    let s4 = sigma();
    let s3 = [s4[0], s4[1], s4[2]];
    let mut mlc = Mlc::new(GraspGeometry::new(s3).unwrap(), MlcConfig::default()).unwrap();
    let (mut palm, obj, _) = initial();
    let mut tips: [Vector3<f64>; 3] = std::array::from_fn(|i| (obj * Point3::from(s3[i])).coords);
    let goal = goal_from(
        Vector3::new(0.02, -0.03, 0.01),
        Vector3::new(0.6, 0.0, 0.8),
        0.9,
    );
    let gains = MlcGains {
        gamma_h: 0.7,
        gamma_a: 1.1,
        gamma_d: 5.0,
    };
    let gamma = gains.gamma_a + gains.gamma_h;
    let mut e0 = None;
    for k in 0..2000 {
        let out = mlc
            .step(&MlcInput {
                palm,
                tips,
                goal,
                goal_twist: Vector6::zeros(),
                gains,
                dt: DT,
            })
            .unwrap();
        let e = out.error.norm();
        let e0 = *e0.get_or_insert(e);
        let bound = e0 * (-gamma * k as f64 * DT).exp();
        assert!(
            e <= bound * (1.0 + REL_TOL) + ABS_TOL,
            "step {k}: {e} > {bound}"
        );
        palm = integrate_pose(&palm, &out.palm_goal_twist, DT);
        for (ti, vi) in tips.iter_mut().zip(out.tip_vel_ref.iter()) {
            *ti += vi * DT;
        }
    }
}
