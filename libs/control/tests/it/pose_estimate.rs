//! Object pose from fingertips: the three-point method (4.12)-(4.23) and the least-squares
//! fit recover a random pose from exact points, and degrade gracefully with 0.1 mm noise.

use crate::common::{config, rotation, vec3};
use handarm_control::pose::{GraspGeometry, PoseMethod};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

/// Fingertip noise bound, m (0.1 mm per coordinate).
const NOISE: f64 = 1e-4;

/// Four contact points around an object of ~3 cm radius (thumb opposed), each perturbed.
fn grasp4() -> impl Strategy<Value = [Vector3<f64>; 4]> {
    [vec3(0.01), vec3(0.01), vec3(0.01), vec3(0.01)].prop_map(|d| {
        [
            Vector3::new(0.03, 0.015, 0.0) + d[0],
            Vector3::new(0.03, -0.015, 0.0) + d[1],
            Vector3::new(0.0, 0.0, 0.03) + d[2],
            Vector3::new(-0.03, 0.0, 0.0) + d[3],
        ]
    })
}

fn pose() -> impl Strategy<Value = Isometry3<f64>> {
    (rotation(), vec3(0.2)).prop_map(|(r, t)| {
        Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    })
}

fn tips<const H: usize>(g: &GraspGeometry<H>, p: &Isometry3<f64>) -> [Vector3<f64>; H] {
    std::array::from_fn(|i| (p * Point3::from(g.sigma[i])).coords)
}

/// (position error m, rotation error rad) of `est` against `truth`.
fn pose_err(est: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let d = (est.translation.vector - truth.translation.vector).norm();
    let r = (est.rotation * truth.rotation.inverse())
        .scaled_axis()
        .norm();
    (d, r)
}

proptest! {
    #![proptest_config(config(256, 0x5eed_0002))]

    /// Exact points: both methods, h = 3 and h = 4, recover the pose to rounding.
    #[test]
    fn exact_points_give_exact_pose(s in grasp4(), p in pose()) {
        let g4 = GraspGeometry::new(s).unwrap();
        let g3 = GraspGeometry::new([s[0], s[1], s[2]]).unwrap();
        for m in [PoseMethod::ThreePoint, PoseMethod::LeastSquares, PoseMethod::Auto] {
            let (d, r) = pose_err(&g4.estimate(&tips(&g4, &p), m).unwrap(), &p);
            prop_assert!(d < 1e-12 && r < 1e-7, "h=4 {:?}: {} m, {} rad", m, d, r);
            let (d, r) = pose_err(&g3.estimate(&tips(&g3, &p), m).unwrap(), &p);
            prop_assert!(d < 1e-12 && r < 1e-7, "h=3 {:?}: {} m, {} rad", m, d, r);
        }
        // the estimate is a proper rigid motion: contact points map back onto the tips
        let est = g4.estimate(&tips(&g4, &p), PoseMethod::Auto).unwrap();
        let back = g4.contact_points(&est);
        for (b, t) in back.iter().zip(tips(&g4, &p).iter()) {
            prop_assert!((b - t).norm() < 1e-12);
        }
    }

    /// 0.1 mm noise on every fingertip: bounded error, proportional to the noise over
    /// the grasp size (~3 cm): below 1 mm and 0.03 rad (measured worst cases: 0.24 mm,
    /// 8 mrad for three points; 0.11 mm, 6 mrad for least squares).
    #[test]
    fn noisy_points_degrade_gracefully(s in grasp4(), p in pose(),
                                       n in [vec3(NOISE), vec3(NOISE), vec3(NOISE), vec3(NOISE)]) {
        let g = GraspGeometry::new(s).unwrap();
        let mut t = tips(&g, &p);
        for (ti, ni) in t.iter_mut().zip(n.iter()) {
            *ti += ni;
        }
        for m in [PoseMethod::ThreePoint, PoseMethod::LeastSquares] {
            let (d, r) = pose_err(&g.estimate(&t, m).unwrap(), &p);
            prop_assert!(d < 1e-3 && r < 0.03, "{:?}: {} m, {} rad", m, d, r);
        }
        // least squares (the default for h > 3) has a tight bound: error ~ noise / size
        let (d, r) = pose_err(&g.estimate(&t, PoseMethod::Auto).unwrap(), &p);
        prop_assert!(d < 5e-4 && r < 0.02, "auto: {} m, {} rad", d, r);
    }
}

/// Averaged over many noise draws, the least-squares fit over 4 fingertips is more
/// accurate than the three-point method: the reason it is the default for h > 3.
#[test]
fn least_squares_beats_three_points_on_average() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::new(config(1, 0x5eed_0003));
    let s = [
        Vector3::new(0.03, 0.015, 0.0),
        Vector3::new(0.03, -0.015, 0.0),
        Vector3::new(0.0, 0.0, 0.03),
        Vector3::new(-0.03, 0.0, 0.0),
    ];
    let g = GraspGeometry::new(s).unwrap();
    let strat = (pose(), [vec3(NOISE), vec3(NOISE), vec3(NOISE), vec3(NOISE)]);
    let (mut e3, mut els) = ((0.0, 0.0), (0.0, 0.0));
    for _ in 0..2000 {
        let (p, n) = strat.new_tree(&mut runner).unwrap().current();
        let mut t = tips(&g, &p);
        for (ti, ni) in t.iter_mut().zip(n.iter()) {
            *ti += ni;
        }
        let a = pose_err(&g.estimate(&t, PoseMethod::ThreePoint).unwrap(), &p);
        let b = pose_err(&g.estimate(&t, PoseMethod::LeastSquares).unwrap(), &p);
        e3 = (e3.0 + a.0, e3.1 + a.1);
        els = (els.0 + b.0, els.1 + b.1);
    }
    assert!(els.0 < e3.0, "position: LS {} vs 3-point {}", els.0, e3.0);
    assert!(els.1 < e3.1, "rotation: LS {} vs 3-point {}", els.1, e3.1);
}

/// Collinear measured fingertips are reported, not turned into a wrong pose.
#[test]
fn collinear_tips_are_an_error() {
    let s = [
        Vector3::new(0.03, 0.015, 0.0),
        Vector3::new(0.03, -0.015, 0.0),
        Vector3::new(0.0, 0.0, 0.03),
    ];
    let g = GraspGeometry::new(s).unwrap();
    let line = [Vector3::zeros(), Vector3::x() * 0.01, Vector3::x() * 0.02];
    assert!(g.estimate(&line, PoseMethod::ThreePoint).is_err());
    assert!(g.estimate(&line, PoseMethod::LeastSquares).is_err());
    let nan = [Vector3::zeros(), Vector3::x() * f64::NAN, Vector3::y()];
    assert!(g.estimate(&nan, PoseMethod::Auto).is_err());
}
