//! Unit tests of the chain kinematics.

use nalgebra::{SVector, Vector3, Vector6};
use proptest::prelude::*;

use super::runner;
use crate::{Chain, puma260};

#[test]
fn puma_zero_check_value() {
    let t = puma260().fk(&SVector::<f64, 6>::zeros());
    let p = t.translation.vector;
    assert!(
        (p - Vector3::new(0.2032, 0.1270, 0.5969)).norm() < 1e-9,
        "{p}"
    );
    assert!(
        (t.rotation.to_rotation_matrix().matrix() - nalgebra::Matrix3::identity()).norm() < 1e-12
    );
}

#[test]
fn puma_general_check_value() {
    let q = SVector::<f64, 6>::from([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    let p = puma260().fk(&q).translation.vector;
    assert!(
        (p - Vector3::new(0.03866, 0.11960, 0.58436)).norm() < 1e-5,
        "{p}"
    );
}

/// Finite-difference Jacobian from fk: linear part from positions, angular from the
/// rotation increment R(q+h) R(q-h)^T.
pub(crate) fn fd_jacobian<const N: usize>(
    c: &Chain<N>,
    q: &SVector<f64, N>,
) -> nalgebra::SMatrix<f64, 6, N> {
    let h = 1e-6;
    let mut j = nalgebra::SMatrix::<f64, 6, N>::zeros();
    for i in 0..N {
        let mut qp = *q;
        let mut qm = *q;
        qp[i] += h;
        qm[i] -= h;
        let tp = c.fk(&qp);
        let tm = c.fk(&qm);
        let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
    }
    j
}

#[test]
fn puma_jacobian_matches_finite_differences() {
    let arm = puma260();
    runner(256)
        .run(&prop::array::uniform6(-3.0f64..3.0), |q| {
            let q = SVector::<f64, 6>::from(q);
            let err = (arm.jacobian(&q) - fd_jacobian(&arm, &q)).abs().max();
            prop_assert!(err < 1e-6, "max error {err}");
            Ok(())
        })
        .unwrap();
}

#[test]
fn puma_jacobian_dot_matches_finite_differences() {
    let arm = puma260();
    runner(256)
        .run(
            &(
                prop::array::uniform6(-3.0f64..3.0),
                prop::array::uniform6(-2.0f64..2.0),
            ),
            |(q, qd)| {
                let q = SVector::<f64, 6>::from(q);
                let qd = SVector::<f64, 6>::from(qd);
                let h = 1e-6;
                let fd = (arm.jacobian(&(q + qd * h)) - arm.jacobian(&(q - qd * h))) / (2.0 * h);
                let err = (arm.jacobian_dot(&q, &qd) - fd).abs().max();
                prop_assert!(err < 1e-6, "max error {err}");
                Ok(())
            },
        )
        .unwrap();
}

#[test]
fn point_jacobian_and_transfer_agree_with_fk() {
    let arm = puma260();
    let r_end = Vector3::new(0.01, -0.02, 0.08);
    runner(128)
        .run(&prop::array::uniform6(-3.0f64..3.0), |q| {
            let q = SVector::<f64, 6>::from(q);
            // the same point as the tip of a longer chain
            let ext = arm.with_tip(&nalgebra::Isometry3::translation(r_end.x, r_end.y, r_end.z));
            let jp = arm.jacobian_at_point(&q, &r_end);
            let je = ext.jacobian(&q);
            prop_assert!((jp - je.fixed_rows::<3>(0)).abs().max() < 1e-12);
            // (4.26): twist of the extended tip from the flange twist
            let r = arm.fk(&q).rotation * r_end; // O_flange - O_tip = -r
            let s = crate::transfer(&(-r));
            prop_assert!((s * arm.jacobian(&q) - je).abs().max() < 1e-12);
            Ok(())
        })
        .unwrap();
}

#[test]
fn jacobian_maps_joint_rates_to_twist() {
    // one explicit rate: rotating joint 1 alone moves the flange about the base z axis
    let arm = puma260();
    let q = SVector::<f64, 6>::zeros();
    let mut qd = SVector::<f64, 6>::zeros();
    qd[0] = 1.0;
    let tw: Vector6<f64> = arm.jacobian(&q) * qd;
    let p = arm.fk(&q).translation.vector;
    let expected_v = Vector3::z().cross(&p);
    assert!((tw.fixed_rows::<3>(0) - expected_v).norm() < 1e-12);
    assert!((tw.fixed_rows::<3>(3) - Vector3::z()).norm() < 1e-12);
}

#[test]
fn finger_and_palm_jacobians_match_finite_differences() {
    let m = crate::HandArm::load_shipped().unwrap();
    let palm = m.palm_chain();
    runner(128)
        .run(
            &(
                prop::array::uniform4(-1.0f64..1.0),
                prop::array::uniform4(-2.0f64..2.0),
                prop::array::uniform6(-3.0f64..3.0),
            ),
            |(q, qd, qa)| {
                let (q, qd) = (SVector::<f64, 4>::from(q), SVector::<f64, 4>::from(qd));
                for f in &m.fingers {
                    prop_assert!((f.jacobian(&q) - fd_jacobian(f, &q)).abs().max() < 1e-6);
                    let h = 1e-6;
                    let fd = (f.jacobian(&(q + qd * h)) - f.jacobian(&(q - qd * h))) / (2.0 * h);
                    prop_assert!((f.jacobian_dot(&q, &qd) - fd).abs().max() < 1e-6);
                }
                let qa = SVector::<f64, 6>::from(qa);
                prop_assert!((palm.jacobian(&qa) - fd_jacobian(&palm, &qa)).abs().max() < 1e-6);
                Ok(())
            },
        )
        .unwrap();
}

#[test]
fn jacobian_dot_is_zero_at_rest_and_changes_with_speed() {
    let arm = puma260();
    let q = SVector::<f64, 6>::from([0.2, 0.5, -0.4, 0.3, 0.9, 0.1]);
    assert_eq!(arm.jacobian_dot(&q, &SVector::zeros()).abs().max(), 0.0);
    let qd = SVector::<f64, 6>::from([0.5, -0.2, 0.3, 1.0, -0.7, 0.4]);
    // quadratic in speed: J-dot is linear in qd
    let j1 = arm.jacobian_dot(&q, &qd);
    let j2 = arm.jacobian_dot(&q, &(qd * 2.0));
    assert!(j1.abs().max() > 1e-3);
    assert!((j2 - j1 * 2.0).abs().max() < 1e-12);
}

#[test]
fn offset_frame_jacobian_and_rebased_chain() {
    let arm = puma260();
    let r_end = Vector3::new(0.0, 0.03, 0.1);
    let ext = arm.with_tip(&nalgebra::Isometry3::translation(r_end.x, r_end.y, r_end.z));
    let base = nalgebra::Isometry3::new(Vector3::new(0.5, -0.2, 0.1), Vector3::new(0.0, 0.0, 0.7));
    let moved = arm.with_base(&base);
    runner(64)
        .run(&prop::array::uniform6(-3.0f64..3.0), |q| {
            let q = SVector::<f64, 6>::from(q);
            prop_assert!(
                (arm.jacobian_at_offset(&q, &r_end) - ext.jacobian(&q))
                    .abs()
                    .max()
                    < 1e-12
            );
            // a new base moves the pose and rotates the Jacobian columns
            let t = moved.fk(&q);
            let expected = base * arm.fk(&q);
            prop_assert!((t.translation.vector - expected.translation.vector).norm() < 1e-12);
            let j = moved.jacobian(&q);
            let j0 = arm.jacobian(&q);
            let r = base.rotation.to_rotation_matrix();
            prop_assert!(
                (j.fixed_rows::<3>(0) - r.matrix() * j0.fixed_rows::<3>(0))
                    .abs()
                    .max()
                    < 1e-12
            );
            prop_assert!(
                (j.fixed_rows::<3>(3) - r.matrix() * j0.fixed_rows::<3>(3))
                    .abs()
                    .max()
                    < 1e-12
            );
            Ok(())
        })
        .unwrap();
}
