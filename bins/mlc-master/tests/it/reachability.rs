//! Every fingertip target of the shipped task (open posture, squeezed contact points at the
//! pre-grasp pose) is reachable by the shipped fingers with margin from the joint limits:
//! the finger IK is solved numerically (damped least squares on the chain's Jacobian) and
//! the solution checked by forward kinematics.

use crate::common::*;
use handarm_model::HandArm;
use nalgebra::{Matrix3, Point3, SVector, Vector3};

/// Required distance of every joint from its limits at the solution, rad.
const MARGIN: f64 = 0.15;

/// Damped least squares from mid-range, steps kept inside [lower + margin, upper - margin].
fn ik(ha: &HandArm, i: usize, target: &Vector3<f64>) -> (SVector<f64, 4>, f64) {
    let c = &ha.fingers[i];
    let lim = c.limits();
    let mut q = SVector::<f64, 4>::from_fn(|j, _| 0.5 * (lim[j].lower + lim[j].upper));
    for _ in 0..500 {
        let (p, jac) = c.fk_jacobian(&q);
        let e = target - p.translation.vector;
        let jl = jac.fixed_rows::<3>(0).into_owned();
        let a = jl * jl.transpose() + Matrix3::identity() * 1e-6;
        let dq = jl.transpose() * a.try_inverse().unwrap() * e;
        q += dq * 0.5;
        for j in 0..4 {
            q[j] = q[j].clamp(lim[j].lower + MARGIN, lim[j].upper - MARGIN);
        }
    }
    (q, (target - c.fk(&q).translation.vector).norm())
}

#[test]
fn every_fingertip_target_is_reachable_with_margin() {
    let ha = HandArm::load_shipped().unwrap();
    let t = thesis_task();
    let object_in_palm = t.hand.palm_in_object.isometry().inverse();
    let contacts = t.sigma_nominal();
    let mut targets: Vec<(usize, Vector3<f64>, &str)> =
        (0..4).map(|i| (i, t.open_tips()[i], "open")).collect();
    for (i, c) in contacts.iter().enumerate() {
        targets.push((i, (object_in_palm * Point3::from(*c)).coords, "contact"));
        // and 3 mm around it (in-hand motion during manipulation)
        for d in [Vector3::x(), Vector3::y(), Vector3::z()] {
            for s in [-0.003, 0.003] {
                targets.push((
                    i,
                    (object_in_palm * Point3::from(*c)).coords + d * s,
                    "near contact",
                ));
            }
        }
    }
    for (i, target, what) in targets {
        let (q, err) = ik(&ha, i, &target);
        assert!(
            err < 1e-5,
            "finger {i} {what} {target:?}: IK error {err} at q {q:?} (inside the margin {MARGIN} rad)"
        );
    }
}

#[test]
fn ik_detects_an_unreachable_target() {
    // the check above can fail: a point 20 cm from the palm is out of reach
    let ha = HandArm::load_shipped().unwrap();
    let (_, err) = ik(&ha, 1, &Vector3::new(0.0, 0.0, 0.2));
    assert!(err > 0.05);
}
