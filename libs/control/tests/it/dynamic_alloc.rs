//! The per-cycle calls of the dynamic law do not allocate once their workspaces exist
//! (house rule), counted by a global allocator.

use handarm_control::dynamic::{
    BodyDynamics, ContactForces, ContactKinematics, Dynamics, GraspForces, TwoLevelLaw,
};
use handarm_testkit::allocations;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

#[test]
fn dynamic_cycles_do_not_allocate() {
    let (h, n) = (3, 12);
    let k = 3 * h;
    let dirs: Vec<Vector3<f64>> = (0..h)
        .map(|i| {
            let az = std::f64::consts::TAU * i as f64 / h as f64;
            Vector3::new(az.cos(), az.sin(), 0.0)
        })
        .collect();
    let sigma: Vec<_> = dirs.iter().map(|u| u * 0.04).collect();
    let normals: Vec<_> = dirs.iter().map(|u| -u).collect();
    let mut grasp = GraspForces::new(&sigma, &normals, 0.6, 1.5).unwrap();
    let mut j_b = DMatrix::zeros(k, 6);
    for (i, s) in sigma.iter().enumerate() {
        j_b.fixed_view_mut::<3, 3>(3 * i, 0)
            .copy_from(&Matrix3::identity());
        j_b.fixed_view_mut::<3, 3>(3 * i, 3)
            .copy_from(&(-s.cross_matrix()));
    }
    let j_b_dot = DMatrix::from_fn(k, 6, |i, j| 0.01 * ((i + 2 * j) as f64).sin());
    let j_r = DMatrix::from_fn(k, n, |i, j| {
        if i == j {
            0.08
        } else {
            0.005 * ((i * j) as f64).cos()
        }
    });
    let j_r_dot = DMatrix::from_fn(k, n, |i, j| 0.01 * ((i + j) as f64).cos());
    let a_r = DMatrix::from_fn(n, n, |i, j| if i == j { 0.01 } else { 0.0 });
    let b_r = DMatrix::from_fn(n, n, |i, j| 0.001 * (i as f64 - j as f64));
    let c_r = DVector::from_fn(n, |i, _| 0.01 * i as f64);
    let robot = Dynamics {
        inertia: &a_r,
        coriolis: &b_r,
        gravity: &c_r,
    };
    let body = BodyDynamics {
        inertia: Matrix6::from_diagonal(&Vector6::new(0.2, 0.2, 0.2, 1e-4, 2e-4, 1.5e-4)),
        coriolis: Matrix6::zeros(),
        gravity: Vector6::new(0.0, 0.0, 1.962, 0.0, 0.0, 0.0),
    };
    let kin = ContactKinematics {
        j_b: &j_b,
        j_b_dot: &j_b_dot,
        j_r: &j_r,
        j_r_dot: &j_r_dot,
    };
    let lambda = DMatrix::identity(n, n) * 0.05;
    let qr_dot = DVector::from_fn(n, |i, _| 0.1 * i as f64);
    let mut law = TwoLevelLaw::new(n, h);
    let mut cf = ContactForces::new(n, h);
    let r = Matrix3::identity();
    let before = allocations();
    let mut sum = 0.0;
    for step in 0..200 {
        let s = step as f64 * 1e-3;
        let qb_dot = Vector6::new(0.01, s, 0.0, 0.1, 0.0, s);
        let qb_ddot = Vector6::new(s, 0.0, 0.02, 0.0, 0.1, 0.0);
        law.references(&kin, &qb_dot, &qb_ddot).unwrap();
        let m0 = law
            .torque(
                &lambda, &robot, &qr_dot, &body, &kin, &qb_dot, &qb_ddot, None,
            )
            .unwrap();
        let f0 = cf.solve(&robot, &body, &kin, &qb_dot, &qr_dot, m0).unwrap();
        let phi = grasp.open_loop(&r, f0);
        sum += phi.sum();
        let phi = grasp.closed_loop(&r, f0, 10.0, 1e-3);
        sum += phi.sum();
        sum += grasp.min_friction_margin(&r, f0);
    }
    let after = allocations();
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "the dynamic law allocated per cycle");
}
