//! RNEA/CRBA consistency, energy balance, gravity as the gradient of the potential, and the
//! tree's body poses against the chains.

use handarm_dims::{finger_joints, tree_index};
use nalgebra::{DMatrix, DVector, SVector, Vector3};
use proptest::prelude::*;

use super::runner;
use crate::HandArm;

fn state() -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Vec<f64>)> {
    (
        prop::collection::vec(-1.5f64..1.5, 22),
        prop::collection::vec(-2.0f64..2.0, 22),
        prop::collection::vec(-5.0f64..5.0, 22),
    )
}

#[test]
fn rnea_equals_crba_plus_bias() {
    let m = HandArm::load_shipped().unwrap();
    let t = &m.dynamics;
    let g = Vector3::new(0.0, 0.0, -9.81);
    runner(128)
        .run(&state(), |(q, qd, qdd)| {
            let mut ws = t.workspace();
            let (q, qd, qdd) = (DVector::from(q), DVector::from(qd), DVector::from(qdd));
            let mut tau = DVector::zeros(22);
            let mut h = DVector::zeros(22);
            let mut mm = DMatrix::zeros(22, 22);
            t.rnea(&q, &qd, &qdd, &g, &mut ws, &mut tau);
            t.rnea(&q, &qd, &DVector::zeros(22), &g, &mut ws, &mut h);
            t.mass_matrix(&q, &mut ws, &mut mm);
            let err = (&mm * &qdd + &h - &tau).abs().max();
            prop_assert!(err < 1e-9 * (1.0 + tau.abs().max()), "error {err}");
            prop_assert!((&mm - mm.transpose()).abs().max() < 1e-12);
            prop_assert!(mm.clone().cholesky().is_some(), "M not positive definite");
            // CRBA against the body-by-body kinetic energy
            let ke = t.kinetic_energy(&q, &qd, &mut ws);
            let ke_m = 0.5 * qd.dot(&(&mm * &qd));
            prop_assert!((ke - ke_m).abs() < 1e-10 * (1.0 + ke), "{ke} vs {ke_m}");
            Ok(())
        })
        .unwrap();
}

#[test]
fn kinetic_energy_rate_equals_power_without_gravity() {
    let m = HandArm::load_shipped().unwrap();
    let t = &m.dynamics;
    let zero_g = Vector3::zeros();
    runner(64)
        .run(&state(), |(q, qd, qdd)| {
            let mut ws = t.workspace();
            let (q, qd, qdd) = (DVector::from(q), DVector::from(qd), DVector::from(qdd));
            let mut tau = DVector::zeros(22);
            t.rnea(&q, &qd, &qdd, &zero_g, &mut ws, &mut tau);
            // d/dt of T along q(t) = q + qd t + qdd t^2 / 2, central difference at t = 0
            let h = 1e-5;
            let mut ke = |s: f64| {
                let qs = &q + &qd * s + &qdd * (0.5 * s * s);
                let qds = &qd + &qdd * s;
                t.kinetic_energy(&qs, &qds, &mut ws)
            };
            let rate = (ke(h) - ke(-h)) / (2.0 * h);
            let power = qd.dot(&tau);
            prop_assert!(
                (rate - power).abs() < 1e-6 * (1.0 + power.abs()),
                "{rate} vs {power}"
            );
            Ok(())
        })
        .unwrap();
}

#[test]
fn gravity_torque_is_potential_gradient() {
    let m = HandArm::load_shipped().unwrap();
    let t = &m.dynamics;
    let g = Vector3::new(0.0, 0.0, -9.81);
    runner(32)
        .run(&prop::collection::vec(-1.5f64..1.5, 22), |q| {
            let mut ws = t.workspace();
            let q = DVector::from(q);
            let mut tau = DVector::zeros(22);
            t.gravity_torques(&q, &g, &mut ws, &mut tau);
            let h = 1e-6;
            for i in 0..22 {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[i] += h;
                qm[i] -= h;
                let d = (t.potential_energy(&qp, &g, &mut ws)
                    - t.potential_energy(&qm, &g, &mut ws))
                    / (2.0 * h);
                prop_assert!(
                    (d - tau[i]).abs() < 1e-6 * (1.0 + tau[i].abs()),
                    "joint {i}: {d} vs {}",
                    tau[i]
                );
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn tree_poses_match_chains() {
    let m = HandArm::load_shipped().unwrap();
    let t = &m.dynamics;
    runner(32)
        .run(&prop::collection::vec(-1.5f64..1.5, 22), |qv| {
            let mut ws = t.workspace();
            let q = DVector::from(qv.clone());
            let poses = t.body_poses(&q, &mut ws).to_vec();
            let qa = SVector::<f64, 6>::from_column_slice(&qv[0..6]);
            let arm = m.arm.link_poses(&qa);
            for k in 0..6 {
                prop_assert!(
                    (arm[k].translation.vector - poses[k].translation.vector).norm() < 1e-12
                );
                prop_assert!(arm[k].rotation.angle_to(&poses[k].rotation) < 1e-9);
            }
            let palm = m.palm_chain().fk(&qa);
            for (i, f) in m.fingers.iter().enumerate() {
                let qf = SVector::<f64, 4>::from_column_slice(&qv[finger_joints(i)]);
                let lp = f.link_poses(&qf);
                for k in 0..4 {
                    let w = palm * lp[k];
                    let b = &poses[tree_index(i, k)];
                    prop_assert!((w.translation.vector - b.translation.vector).norm() < 1e-12);
                    prop_assert!(w.rotation.angle_to(&b.rotation) < 1e-9);
                }
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn total_mass_and_static_load() {
    // the whole tree carried by joint 1's base: the gravity torque about a vertical axis 1 is
    // zero at every posture, and the masses add up to the URDF's
    let m = HandArm::load_shipped().unwrap();
    let t = &m.dynamics;
    let total: f64 = t.bodies().iter().map(|b| b.inertia.mass).sum();
    let expected = 0.47f64.powi(3) * (1.0 + 17.4 + 4.8 + 0.82 + 0.34 + 0.09) + 0.40 + 4.0 * 0.035;
    assert!((total - expected).abs() < 1e-9, "{total} vs {expected}");
    let mut ws = t.workspace();
    let mut tau = DVector::zeros(22);
    let q = DVector::from_fn(22, |i, _| 0.1 * i as f64 - 0.7);
    t.gravity_torques(&q, &Vector3::new(0.0, 0.0, -9.81), &mut ws, &mut tau);
    assert!(tau[0].abs() < 1e-12, "{}", tau[0]);
    assert!(tau.iter().skip(1).any(|x| x.abs() > 1e-3));
}

#[test]
fn coriolis_terms_match_the_lagrangian() {
    // C(q, qd) qd = Mdot qd - d/dq (1/2 qd^T M qd), by finite differences of CRBA; this catches
    // the gyroscopic terms that do no work and so escape the energy test
    let m = HandArm::load_shipped().unwrap();
    let t = &m.dynamics;
    runner(32)
        .run(&state(), |(q, qd, _)| {
            let mut ws = t.workspace();
            let (q, qd) = (DVector::from(q), DVector::from(qd));
            let mut mass = |q: &DVector<f64>| {
                let mut mm = DMatrix::zeros(22, 22);
                t.mass_matrix(q, &mut ws, &mut mm);
                mm
            };
            let h = 1e-6;
            let mdot = (mass(&(&q + &qd * h)) - mass(&(&q - &qd * h))) / (2.0 * h);
            let mut grad = DVector::zeros(22);
            for i in 0..22 {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[i] += h;
                qm[i] -= h;
                grad[i] = 0.5 * qd.dot(&((mass(&qp) - mass(&qm)) * &qd)) / (2.0 * h);
            }
            let expected = mdot * &qd - grad;
            let mut c = DVector::zeros(22);
            let mut ws2 = t.workspace();
            t.rnea(
                &q,
                &qd,
                &DVector::zeros(22),
                &Vector3::zeros(),
                &mut ws2,
                &mut c,
            );
            let err = (&c - &expected).abs().max();
            prop_assert!(err < 1e-7 * (1.0 + c.abs().max()), "error {err}");
            Ok(())
        })
        .unwrap();
}
