//! The palm poses the shipped task asks of the arm, with the grasp at its nominal place in
//! the hand, solved by numerical IK on the shipped arm (damped least squares on the palm
//! chain, joints kept inside their limits): pre-grasp, lifted, rotated in the air.
//!
//! The pose over the support block is checked too: at (0.394, 0.35) it was out of reach
//! with the palm down (joint 2 at its lower limit, the IK missed by several cm; in the
//! process run the arm stopped there during carry), so the shipped scene and task put the
//! support at (0.33, 0.24).

use crate::common::*;
use handarm_model::HandArm;
use nalgebra::{Isometry3, Matrix6, SVector, Translation3, UnitQuaternion, Vector3, Vector6};

fn arm_ik(ha: &HandArm, target: &Isometry3<f64>) -> (f64, f64) {
    let c = ha.palm_chain();
    let lim = c.limits();
    let mut q = SVector::<f64, 6>::from_iterator(scene_floats(&["arm", "q0"]));
    for _ in 0..2000 {
        let (p, j) = c.fk_jacobian(&q);
        let dp = target.translation.vector - p.translation.vector;
        let dr = (target.rotation * p.rotation.inverse()).scaled_axis();
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        let a = j * j.transpose() + Matrix6::identity() * 1e-4;
        q += j.transpose() * a.try_inverse().unwrap() * e * 0.3;
        for k in 0..6 {
            q[k] = q[k].clamp(lim[k].lower, lim[k].upper);
        }
    }
    let p = c.fk(&q);
    (
        (target.translation.vector - p.translation.vector).norm(),
        target.rotation.angle_to(&p.rotation),
    )
}

fn palm_for(object: &Isometry3<f64>) -> Isometry3<f64> {
    object * thesis_task().hand.palm_in_object.isometry()
}

#[test]
fn grasp_lift_and_rotation_poses_are_reachable() {
    let ha = HandArm::load_shipped().unwrap();
    let t = thesis_task();
    let o = t.object_pose();
    let lifted = Isometry3::from_parts(
        Translation3::from(o.translation.vector + Vector3::new(0.0, 0.0, 0.05)),
        o.rotation,
    );
    let mut poses = vec![
        ("pre-grasp", t.pregrasp_palm()),
        ("lifted", palm_for(&lifted)),
    ];
    for a in [-0.4363, 0.4363] {
        let r = Isometry3::from_parts(
            lifted.translation,
            UnitQuaternion::from_scaled_axis(Vector3::z() * a) * lifted.rotation,
        );
        poses.push(("rotated", palm_for(&r)));
    }
    for (what, p) in poses {
        let (pe, re) = arm_ik(&ha, &p);
        assert!(
            pe < 1e-5 && re < 1e-5,
            "{what}: IK misses by {pe} m, {re} rad"
        );
    }
}

#[test]
fn the_pose_over_the_support_is_reachable() {
    let ha = HandArm::load_shipped().unwrap();
    let t = thesis_task();
    for above in [0.02, 0.0] {
        let (pe, re) = arm_ik(&ha, &palm_for(&t.support_target(above)));
        assert!(
            pe < 1e-5 && re < 1e-5,
            "above {above}: IK misses by {pe} m, {re} rad"
        );
    }
}
