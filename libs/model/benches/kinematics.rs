//! Per-call costs of the per-cycle model calls: FK + Jacobian of the arm and of one finger,
//! J-dot of the arm, and RNEA / CRBA of the whole 22-DOF tree.

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_model::HandArm;
use nalgebra::{DMatrix, DVector, SVector, Vector3};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let m = HandArm::load_shipped().expect("shipped description");
    let qa = SVector::<f64, 6>::from([0.3, 0.9, -1.2, 0.4, 0.7, -0.2]);
    let qda = SVector::<f64, 6>::from([0.1, -0.2, 0.3, -0.4, 0.5, -0.6]);
    let qf = SVector::<f64, 4>::from([0.1, 0.2, -0.3, 0.4]);
    let palm = m.palm_chain();
    c.bench_function("arm fk+jacobian (palm)", |b| {
        b.iter(|| palm.fk_jacobian(black_box(&qa)))
    });
    c.bench_function("arm fk then jacobian (two calls)", |b| {
        b.iter(|| (palm.fk(black_box(&qa)), palm.jacobian(black_box(&qa))))
    });
    c.bench_function("arm jacobian_dot", |b| {
        b.iter(|| palm.jacobian_dot(black_box(&qa), black_box(&qda)))
    });
    c.bench_function("finger fk+jacobian", |b| {
        b.iter(|| m.fingers[1].fk_jacobian(black_box(&qf)))
    });
    let t = &m.dynamics;
    let mut ws = t.workspace();
    let q = DVector::from_fn(22, |i, _| 0.05 * i as f64 - 0.5);
    let qd = DVector::from_fn(22, |i, _| 0.1 - 0.01 * i as f64);
    let qdd = DVector::from_fn(22, |i, _| 0.3 * (i as f64).sin());
    let g = Vector3::new(0.0, 0.0, -9.81);
    let mut tau = DVector::zeros(22);
    c.bench_function("tree rnea (22 dof)", |b| {
        b.iter(|| {
            t.rnea(
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
                &g,
                &mut ws,
                &mut tau,
            )
        })
    });
    let mut mm = DMatrix::zeros(22, 22);
    c.bench_function("tree crba (22 dof)", |b| {
        b.iter(|| t.mass_matrix(black_box(&q), &mut ws, &mut mm))
    });
}

criterion_group!(kinematics, benches);
criterion_main!(kinematics);
