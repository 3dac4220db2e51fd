//! The shipped description: loading, agreement with puma260(), the zero posture of 3.3.1,
//! the tendon conditions of (4.64), (4.80)-(4.83), and every file in robots/.

use handarm_dims::tree_index;
use nalgebra::{SVector, Vector3};
use proptest::prelude::*;

use super::runner;
use crate::{HandArm, puma260};

fn robots_dir() -> std::path::PathBuf {
    crate::shipped_urdf().parent().unwrap().to_owned()
}

#[test]
fn shipped_description_loads() {
    let m = HandArm::load_shipped().unwrap();
    assert_eq!(m.dynamics.dof(), 22);
    assert_eq!(
        m.finger_names,
        ["thumb", "index", "middle", "ring"].map(String::from)
    );
    assert!((m.fingertip_radius - 0.008).abs() < 1e-12);
    // tree order: arm, then finger i at 6 + 4i
    let b = m.dynamics.bodies();
    assert_eq!(b[0].joint, "arm_joint1");
    assert_eq!(b[5].joint, "arm_joint6");
    for (i, name) in m.finger_names.iter().enumerate() {
        for k in 0..4 {
            assert_eq!(b[tree_index(i, k)].joint, format!("{name}_joint{}", k + 1));
        }
        assert_eq!(b[tree_index(i, 0)].parent, Some(5));
    }
}

#[test]
fn urdf_arm_matches_puma260() {
    let m = HandArm::load_shipped().unwrap();
    let dh = puma260();
    for (a, b) in m.arm.limits().iter().zip(dh.limits()) {
        assert!((a.lower - b.lower).abs() < 1e-9 && (a.upper - b.upper).abs() < 1e-9);
        assert!((a.velocity - b.velocity).abs() < 1e-12 && (a.effort - b.effort).abs() < 1e-12);
    }
    runner(128)
        .run(&prop::array::uniform6(-3.0f64..3.0), |q| {
            let q = SVector::<f64, 6>::from(q);
            let (t1, t2) = (m.arm.fk(&q), dh.fk(&q));
            prop_assert!((t1.translation.vector - t2.translation.vector).norm() < 1e-9);
            prop_assert!(t1.rotation.angle_to(&t2.rotation) < 1e-9);
            prop_assert!((m.arm.jacobian(&q) - dh.jacobian(&q)).abs().max() < 1e-9);
            Ok(())
        })
        .unwrap();
}

#[test]
fn zero_posture_of_section_3_3_1() {
    let m = HandArm::load_shipped().unwrap();
    let q0 = SVector::<f64, 4>::zeros();
    let s = std::f64::consts::FRAC_1_SQRT_2;
    for (i, f) in m.fingers.iter().enumerate() {
        let poses = f.link_poses(&q0);
        // joint 1 axis is the palm normal, joints 2-4 parallel to each other and orthogonal
        let z1 = poses[0].rotation * f.axes()[0].into_inner();
        assert!((z1 - Vector3::z()).norm() < 1e-9, "finger {i}: {z1}");
        let a: Vec<Vector3<f64>> = (1..4)
            .map(|k| poses[k].rotation * f.axes()[k].into_inner())
            .collect();
        for ak in &a {
            assert!((ak - a[0]).norm() < 1e-9 && ak.dot(&z1).abs() < 1e-9);
        }
        // link 1 points along +y_p (thumb: -45 deg from its 135 deg support)
        let x1 = poses[0].rotation * Vector3::x();
        assert!(
            (x1 - Vector3::y()).norm() < 1e-9,
            "finger {i}: link 1 along {x1}"
        );
        // direction of the last phalanx: flexion 90 deg (thumb: 0 + 45 + 45), else 135 deg
        let x4 = poses[3].rotation * Vector3::x();
        let expected = if i == 0 {
            Vector3::z()
        } else {
            Vector3::new(0.0, -s, s)
        };
        assert!(
            (x4 - expected).norm() < 1e-9,
            "finger {i}: last phalanx along {x4}"
        );
        // and the joints sit in the middle of their limits
        for l in f.limits() {
            assert!(l.contains(0.0) && l.lower < -0.3 && l.upper > 0.3);
        }
    }
    // thumb opposed: its base on the other side of the palm centre from the fingers
    let tb = m.fingers[0].fk(&q0).translation.vector;
    let fb = m.fingers[2].origins()[0].translation.vector;
    assert!(m.fingers[0].origins()[0].translation.vector.y < 0.0 && fb.y > 0.0);
    assert!(tb.z > 0.0);
}

#[test]
fn palm_chain_is_arm_plus_tool() {
    let m = HandArm::load_shipped().unwrap();
    let q = SVector::<f64, 6>::from([0.3, 0.9, -1.2, 0.4, 0.7, -0.2]);
    let p = m.palm_chain().fk(&q);
    let expected = m.arm.fk(&q) * m.tool;
    assert!((p.translation.vector - expected.translation.vector).norm() < 1e-12);
    // the palm sits 80 mm out along the flange z axis, its normal along the flange x axis
    let f = m.arm.fk(&q);
    let d = f.inverse() * p;
    assert!((d.translation.vector - Vector3::new(0.0, 0.0, 0.08)).norm() < 1e-9);
    assert!((d.rotation * Vector3::z() - Vector3::x()).norm() < 1e-9);
}

#[test]
fn tendon_pretension_direction_is_positive_kernel() {
    let m = HandArm::load_shipped().unwrap();
    for t in &m.tendons {
        let d = t.pretension_direction;
        assert!(d.min() > 0.0 && (d.norm() - 1.0).abs() < 1e-12);
        let a_sub = t.a.fixed_view::<4, 3>(0, 1);
        assert!((a_sub.transpose() * d).norm() < 1e-12);
        // reachable by the motors (4.80)-(4.83) and producing no joint torque
        let alpha = t.motor_pretension_direction;
        assert!((t.b * alpha - t.pretension_elongation).norm() < 1e-12);
        assert!(alpha[4].abs() < 1e-15);
        assert!((t.a.transpose() * t.pretension_elongation).norm() < 1e-12);
        // full rank A
        assert_eq!(t.a.rank(1e-9), 4);
        // the shipped pretension produces no joint torque: A^T f0 = 0
        let f0 = SVector::<f64, 6>::from(t.pretension);
        assert!((t.a.transpose() * f0).norm() < 1e-12);
    }
}

#[test]
fn t5_t6_share_motor_5_oppositely() {
    let m = HandArm::load_shipped().unwrap();
    let t = &m.tendons[1];
    runner(64)
        .run(
            &(
                prop::array::uniform4(-1.0f64..1.0),
                prop::array::uniform5(-3.0f64..3.0),
            ),
            |(q, al)| {
                let dx = t.elongation(&SVector::from(q), &SVector::from(al));
                // no motor motion raises both tensions
                prop_assert!((dx[4] + dx[5]).abs() < 1e-15);
                Ok(())
            },
        )
        .unwrap();
}

#[test]
fn motor_velocity_law_keeps_elongation() {
    // (4.77)-(4.78): alpha_dot = B^+ A q_dot gives A q_dot = B alpha_dot
    let m = HandArm::load_shipped().unwrap();
    let t = &m.tendons[0];
    let qd = SVector::<f64, 4>::from([0.3, -0.5, 0.8, 0.1]);
    let ad = t.motor_velocity(&qd);
    assert!((t.a * qd - t.b * ad).norm() < 1e-12);
    // a tensioned flexor T1 flexes: joint torques from -A^T f
    let mut f = SVector::<f64, 6>::zeros();
    f[0] = 1.0;
    let tau = t.joint_torque(&f);
    assert!(tau[1] > 0.0 && tau[2] > 0.0 && tau[3] > 0.0 && tau[0] == 0.0);
}

#[test]
fn every_file_in_robots_parses() {
    let mut urdfs = 0;
    let mut tomls = 0;
    for entry in std::fs::read_dir(robots_dir()).unwrap() {
        let path = entry.unwrap().path();
        match path.extension().and_then(|e| e.to_str()) {
            Some("urdf") => {
                urdf_rs::read_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                let partner = path.with_extension("toml");
                HandArm::load(&path, &partner).unwrap_or_else(|e| panic!("{e}"));
                urdfs += 1;
            }
            Some("toml") => {
                let text = std::fs::read_to_string(&path).unwrap();
                text.parse::<toml::Table>()
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                HandArm::load(&path.with_extension("urdf"), &path)
                    .unwrap_or_else(|e| panic!("{e}"));
                tomls += 1;
            }
            _ => {}
        }
    }
    assert!(urdfs >= 1 && tomls >= 1);
}
