//! How the feed-forward q_a_dot is divided between arm (4.24) and hand (4.1), in the
//! kinematic loop of `mlc_closed_loop` (ideal LLCs; the object is where the three
//! fingertips put it, (4.12)-(4.23)). The object's motion from a start pose is split
//! exactly into the part the palm carries (pT_b held at its start value) and the in-hand
//! part (pT_b's change, seen from frame 0):
//! - rotation: R_b R_b0^T = (R_p dR_pb R_p^T) (R_p R_p0^T), dR_pb = R_pb R_pb0^T;
//! - translation: x_b - x_b0 = (x_p + R_p r_pb0 - x_b0) + R_p (r_pb - r_pb0).
//!
//! With the split by the gains the hand's part is gamma_H / (gamma_A + gamma_H) of a ramp
//! at every instant; with all of q_a_dot to the arm it stays near zero; either way the
//! object error stays far below the thesis' ramp error |q_a_dot| / (gamma_A + gamma_H).

use crate::common::{axis, config};
use handarm_control::ControlError;
use handarm_control::frames::integrate_pose;
use handarm_control::mlc::{
    FeedForward, FeedForwardSplit, GainScheduler, Mlc, MlcConfig, MlcGains, MlcInput,
};
use handarm_control::pose::GraspGeometry;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use proptest::prelude::*;

const DT: f64 = 1e-3;

/// Contact points of a thesis-like grasp (thumb on -x, index and middle on +x), m.
fn sigma() -> [Vector3<f64>; 3] {
    [
        Vector3::new(-0.03, 0.0, 0.0),
        Vector3::new(0.03, -0.0125, 0.0),
        Vector3::new(0.03, 0.0125, 0.0),
    ]
}

fn gains(gamma_h: f64, gamma_a: f64) -> MlcGains {
    MlcGains {
        gamma_h,
        gamma_a,
        gamma_d: 5.0,
    }
}

fn with_split(split: FeedForwardSplit, arm_share: Option<f64>) -> MlcConfig {
    MlcConfig {
        feedforward: FeedForward {
            enabled: true,
            split: Some(split),
            arm_share,
        },
        ..MlcConfig::default()
    }
}

/// The palm pointing down and the box below it, off-centre, as in the thesis task.
fn initial() -> (Isometry3<f64>, [Vector3<f64>; 3]) {
    let palm = Isometry3::from_parts(
        Translation3::new(0.43, 0.115, 0.015),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, std::f64::consts::FRAC_PI_2),
    );
    let obj = Isometry3::from_parts(
        Translation3::new(-0.0125, 0.036, 0.065),
        UnitQuaternion::from_euler_angles(0.05, -0.1, 0.2),
    );
    let s = sigma();
    (
        palm,
        std::array::from_fn(|i| (obj * Point3::from(s[i])).coords),
    )
}

/// What a ramp did: the object's motion and its in-hand part, and the largest error.
struct Ramp {
    /// scaled axis of R_b R_b0^T, rad, frame 0
    rotation: Vector3<f64>,
    /// scaled axis of R_p dR_pb R_p^T, rad, frame 0
    rotation_in_hand: Vector3<f64>,
    /// x_b - x_b0, m
    translation: Vector3<f64>,
    /// R_p (r_pb - r_pb0), m
    translation_in_hand: Vector3<f64>,
    /// largest |e| over the ramp, m and rad together
    max_error: f64,
    /// the integral of the hand's instantaneous share gamma_H / (gamma_A + gamma_H) dt, s
    hand_share_time: f64,
}

/// Starts with the goal on the object (e = 0) and moves the goal at `twist` (its origin's
/// velocity and its angular velocity, frame 0) for `steps` cycles.
fn ramp(
    config: MlcConfig,
    twist: Vector6<f64>,
    gains_at: impl Fn(f64) -> MlcGains,
    steps: usize,
) -> Ramp {
    let grasp = GraspGeometry::new(sigma()).unwrap();
    let mut mlc = Mlc::new(grasp, config).unwrap();
    let (mut palm, mut tips) = initial();
    let mut goal = palm * grasp.estimate(&tips, config.pose_method).unwrap();
    let mut start = None;
    let mut max_error: f64 = 0.0;
    let mut hand_share_time = 0.0;
    for k in 0..=steps {
        let t = k as f64 * DT;
        let g = gains_at(t);
        let moving = if k < steps { twist } else { Vector6::zeros() };
        let out = mlc
            .step(&MlcInput {
                palm,
                tips,
                goal,
                goal_twist: moving,
                gains: g,
                dt: DT,
            })
            .unwrap();
        let (in_palm0, object0) = *start.get_or_insert((out.object_in_palm, out.object));
        max_error = max_error.max(out.error.norm());
        if k == steps {
            let d_in_palm = out.object_in_palm.rotation * in_palm0.rotation.inverse();
            let in_hand = palm.rotation * d_in_palm * palm.rotation.inverse();
            let r_pb0 = in_palm0.translation.vector;
            let r_pb = out.object_in_palm.translation.vector;
            return Ramp {
                rotation: (out.object.rotation * object0.rotation.inverse()).scaled_axis(),
                rotation_in_hand: in_hand.scaled_axis(),
                translation: out.object.translation.vector - object0.translation.vector,
                translation_in_hand: palm.rotation * (r_pb - r_pb0),
                max_error,
                hand_share_time,
            };
        }
        hand_share_time += g.gamma_h / (g.gamma_a + g.gamma_h) * DT;
        palm = integrate_pose(&palm, &out.palm_goal_twist, DT);
        for (ti, vi) in tips.iter_mut().zip(out.tip_vel_ref.iter()) {
            *ti += vi * DT;
        }
        goal = integrate_pose(&goal, &moving, DT);
    }
    unreachable!("the loop returns at its last cycle")
}

/// The part of `part` along `whole`, as a fraction of `whole`.
fn share(part: &Vector3<f64>, whole: &Vector3<f64>) -> f64 {
    part.dot(whole) / whole.norm_squared()
}

/// The rotation ramp of the thesis task's rotate phase: 0.2 rad/s about an axis through
/// the object's centre (its origin stays put), for 2 s.
fn rotation_twist(axis: Vector3<f64>) -> Vector6<f64> {
    let w = axis.normalize() * 0.2;
    Vector6::new(0.0, 0.0, 0.0, w.x, w.y, w.z)
}

/// The lift ramp: 2 cm/s along a direction, for 2 s.
fn translation_twist(dir: Vector3<f64>) -> Vector6<f64> {
    let v = dir.normalize() * 0.02;
    Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0)
}

/// Hand-share tolerance: the fingertips' Euler steps are not exactly rigid, O(dt).
const SHARE_TOL: f64 = 1e-5;
/// The object error allowed, as a fraction of the thesis' ramp error |q_a_dot| / gamma.
const RAMP_FRACTION: f64 = 1e-3;

proptest! {
    #![proptest_config(config(24, 0x5eed_0f17))]

    /// Split by the gains, the hand's in-hand rotation is gamma_H / gamma of a commanded
    /// rotation, the palm carries the rest, and e stays near zero.
    #[test]
    fn gains_split_gives_the_hand_its_gain_share_of_a_rotation(
        ax in axis(), gamma_h in 0.1..2.0f64, gamma_a in 0.2..4.0f64,
    ) {
        let twist = rotation_twist(ax.into_inner());
        let r = ramp(with_split(FeedForwardSplit::Gains, None), twist, |_| gains(gamma_h, gamma_a), 2000);
        let gamma = gamma_a + gamma_h;
        let commanded = ax.into_inner() * 0.4;
        prop_assert!((r.rotation - commanded).norm() < 1e-3 * 0.4,
                     "object rotation {:?} vs commanded {:?}", r.rotation, commanded);
        let hand = share(&r.rotation_in_hand, &r.rotation);
        prop_assert!((hand - gamma_h / gamma).abs() < SHARE_TOL,
                     "hand share {hand} vs gamma_H / gamma = {}", gamma_h / gamma);
        prop_assert!(r.max_error < RAMP_FRACTION * 0.2 / gamma,
                     "max |e| {} vs ramp error {}", r.max_error, 0.2 / gamma);
    }

    /// The same for a translation: the fingertips move the object gamma_H / gamma of the way.
    #[test]
    fn gains_split_gives_the_hand_its_gain_share_of_a_translation(
        dir in axis(), gamma_h in 0.1..2.0f64, gamma_a in 0.2..4.0f64,
    ) {
        let twist = translation_twist(dir.into_inner());
        let r = ramp(with_split(FeedForwardSplit::Gains, None), twist, |_| gains(gamma_h, gamma_a), 2000);
        let gamma = gamma_a + gamma_h;
        let commanded = dir.into_inner() * 0.04;
        prop_assert!((r.translation - commanded).norm() < 1e-3 * 0.04,
                     "object translation {:?} vs commanded {:?}", r.translation, commanded);
        let hand = share(&r.translation_in_hand, &r.translation);
        prop_assert!((hand - gamma_h / gamma).abs() < SHARE_TOL,
                     "hand share {hand} vs gamma_H / gamma = {}", gamma_h / gamma);
        prop_assert!(r.max_error < RAMP_FRACTION * 0.02 / gamma,
                     "max |e| {} vs ramp error {}", r.max_error, 0.02 / gamma);
    }

    /// All of q_a_dot to the arm: the hand only corrects e, which stays near zero, so it
    /// hardly takes part in the motion; the palm carries the object.
    #[test]
    fn fixed_split_all_to_the_arm_leaves_the_hand_still(
        ax in axis(), dir in axis(), gamma_h in 0.1..2.0f64, gamma_a in 0.2..4.0f64,
    ) {
        let arm = with_split(FeedForwardSplit::Fixed, Some(1.0));
        let gamma = gamma_a + gamma_h;
        let r = ramp(arm, rotation_twist(ax.into_inner()), |_| gains(gamma_h, gamma_a), 2000);
        prop_assert!((r.rotation - ax.into_inner() * 0.4).norm() < 1e-3 * 0.4);
        let hand = share(&r.rotation_in_hand, &r.rotation);
        prop_assert!(hand.abs() < SHARE_TOL, "hand share of the rotation {hand}");
        prop_assert!(r.max_error < RAMP_FRACTION * 0.2 / gamma, "max |e| {}", r.max_error);

        let r = ramp(arm, translation_twist(dir.into_inner()), |_| gains(gamma_h, gamma_a), 2000);
        prop_assert!((r.translation - dir.into_inner() * 0.04).norm() < 1e-3 * 0.04);
        let hand = share(&r.translation_in_hand, &r.translation);
        prop_assert!(hand.abs() < SHARE_TOL, "hand share of the translation {hand}");
        prop_assert!(r.max_error < RAMP_FRACTION * 0.02 / gamma, "max |e| {}", r.max_error);
    }
}

/// The split follows the gains at each cycle: with the rotate phase's schedule (gamma_H
/// 0.5 -> 1.0, gamma_A 3.5 -> 3.0 over 0.5 s, mid-ramp) the in-hand rotation is the
/// commanded rate times the integral of gamma_H / gamma over the ramp.
#[test]
fn gains_split_follows_scheduled_gains() {
    let mut sched = GainScheduler::new(gains(0.5, 3.5));
    sched.set_target(0.7, gains(1.0, 3.0), 0.5).unwrap();
    let twist = rotation_twist(Vector3::z());
    let r = ramp(
        with_split(FeedForwardSplit::Gains, None),
        twist,
        |t| sched.gains_at(t),
        2000,
    );
    let expected = 0.2 * r.hand_share_time;
    let got = r.rotation_in_hand.dot(&Vector3::z());
    // between the two constant shares, 1/8 and 1/4 of 0.4 rad
    assert!(expected > 0.05 && expected < 0.1, "{expected}");
    assert!(
        (got - expected).abs() < SHARE_TOL * 0.4,
        "in-hand rotation {got} rad vs {expected} rad from the scheduled gains"
    );
    assert!(
        r.max_error < RAMP_FRACTION * 0.2 / 4.0,
        "max |e| {}",
        r.max_error
    );
}

/// Without feed-forward (the thesis' law) the hand also ends near its gain share, but the
/// object lags by the ramp error q_a_dot / gamma; the split by the gains gives the same
/// co-motion without the lag.
#[test]
fn gains_split_matches_the_thesis_co_motion_without_its_ramp_error() {
    let (gamma_h, gamma_a) = (1.0, 3.0);
    let twist = rotation_twist(Vector3::z());
    let off = MlcConfig {
        feedforward: FeedForward {
            enabled: false,
            ..FeedForward::default()
        },
        ..MlcConfig::default()
    };
    let thesis = ramp(off, twist, |_| gains(gamma_h, gamma_a), 4000);
    let split = ramp(
        with_split(FeedForwardSplit::Gains, None),
        twist,
        |_| gains(gamma_h, gamma_a),
        4000,
    );
    let ramp_error = 0.2 / (gamma_a + gamma_h);
    assert!(
        (thesis.max_error - ramp_error).abs() < 0.02 * ramp_error,
        "thesis law: max |e| {} vs ramp error {ramp_error}",
        thesis.max_error
    );
    assert!(split.max_error < RAMP_FRACTION * ramp_error);
    let share_thesis = share(&thesis.rotation_in_hand, &thesis.rotation);
    let share_split = share(&split.rotation_in_hand, &split.rotation);
    assert!((share_split - 0.25).abs() < SHARE_TOL, "{share_split}");
    // the thesis' hand share settles at gamma_H / gamma once the lag has built up; over a
    // finite ramp it is a little less (its error grows in over 1 / gamma s)
    assert!(
        share_thesis > 0.2 && share_thesis < 0.25 + SHARE_TOL,
        "{share_thesis}"
    );
}

#[test]
fn shares_sum_to_one_and_default_to_the_gains() {
    let ff = FeedForward::default();
    assert_eq!(ff.split(), FeedForwardSplit::Gains);
    let (a, h) = ff.shares(&gains(1.0, 3.0));
    assert!((a - 0.75).abs() < 1e-15 && (h - 0.25).abs() < 1e-15);
    assert_eq!(
        ff.shares(&gains(0.0, 0.0)),
        (1.0, 0.0),
        "no gain: all to the arm"
    );
    let off = FeedForward {
        enabled: false,
        ..FeedForward::default()
    };
    assert_eq!(off.shares(&gains(1.0, 3.0)), (0.0, 0.0));
    let fixed = FeedForward {
        enabled: true,
        split: Some(FeedForwardSplit::Fixed),
        arm_share: Some(0.6),
    };
    let (a, h) = fixed.shares(&gains(1.0, 3.0));
    assert!((a - 0.6).abs() < 1e-15 && (h - 0.4).abs() < 1e-15);
}

fn parse(text: &str) -> Result<MlcConfig, String> {
    toml::from_str::<MlcConfig>(text).map_err(|e| e.to_string())
}

#[test]
fn feedforward_schema_reads_both_splits() {
    let c = parse("feedforward = { enabled = true }").unwrap();
    assert_eq!(c.feedforward.split(), FeedForwardSplit::Gains);
    c.validate().unwrap();
    let c = parse("feedforward = { enabled = true, split = \"gains\" }").unwrap();
    assert_eq!(c.feedforward.split, Some(FeedForwardSplit::Gains));
    c.validate().unwrap();
    let c = parse("feedforward = { enabled = true, split = \"fixed\", arm_share = 1.0 }").unwrap();
    assert_eq!(c.feedforward.split(), FeedForwardSplit::Fixed);
    assert_eq!(c.feedforward.shares(&gains(1.0, 3.0)), (1.0, 0.0));
    c.validate().unwrap();
    // an arm_share alone is a fixed split
    let c = parse("feedforward = { enabled = true, arm_share = 1.0 }").unwrap();
    assert_eq!(c.feedforward.split(), FeedForwardSplit::Fixed);
    c.validate().unwrap();
}

#[test]
fn feedforward_schema_errors_name_the_field_and_the_allowed_values() {
    let e = parse("feedforward = { split = \"both\" }").unwrap_err();
    assert!(
        e.contains("both") && e.contains("`gains`") && e.contains("`fixed`"),
        "{e}"
    );
    let e = parse("feedforward = { enabled = true, share = 1.0 }").unwrap_err();
    assert!(e.contains("share") && e.contains("arm_share"), "{e}");

    let invalid = |text: &str| match parse(text).unwrap().validate() {
        Err(ControlError::InvalidConfig { field, reason }) => format!("{field}: {reason}"),
        other => panic!("{text}: {other:?}"),
    };
    let e = invalid("feedforward = { split = \"fixed\" }");
    assert!(
        e.starts_with("feedforward.arm_share:") && e.contains("[0, 1]"),
        "{e}"
    );
    let e = invalid("feedforward = { split = \"gains\", arm_share = 0.5 }");
    assert!(
        e.starts_with("feedforward.arm_share:") && e.contains("split = \"fixed\""),
        "{e}"
    );
    for bad in ["1.5", "-0.1", "nan"] {
        let e = invalid(&format!(
            "feedforward = {{ split = \"fixed\", arm_share = {bad} }}"
        ));
        assert!(
            e.starts_with("feedforward.arm_share:") && e.contains("[0, 1]"),
            "{bad}: {e}"
        );
    }
}
