//! Dynamic two-level law (2.29)-(2.30), (2.43)/(2.51), (2.80)-(2.84) and grasp forces
//! (2.90), (2.96)-(2.107), checked against plants written here: a 2-link arm, random
//! constrained systems solved as a KKT system, and a body held by three 3-joint fingers.

use handarm_control::dynamic::{
    BodyDynamics, ContactForces, ContactKinematics, Dynamics, GraspForces, TwoLevelLaw,
    body_acceleration_ref, body_velocity_ref, friction_cone_margin, grasp_jacobian, robot_torque,
};
use handarm_control::errors::{DEFAULT_SIN_EPS, rotation_error, rotation_error_rate};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Rotation3, Vector3, Vector6};
use proptest::prelude::*;
use proptest::test_runner::Config;

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xd1a_2043),
        ..Config::default()
    }
}

// ---------------------------------------------------------------- helpers

fn mat(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |i, j| v[(i * cols + j) % v.len()])
}

fn spd(n: usize, v: &[f64], diag: f64) -> DMatrix<f64> {
    let l = mat(n, n, v);
    &l * l.transpose() + DMatrix::identity(n, n) * diag
}

/// J_b = R^(h) G R^(2)T (2.7) and its derivative (2.88), base frame.
fn body_jacobians(
    r: &Matrix3<f64>,
    w: &Vector3<f64>,
    sigma: &[Vector3<f64>],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let h = sigma.len();
    let mut j = DMatrix::zeros(3 * h, 6);
    let mut jd = DMatrix::zeros(3 * h, 6);
    for (i, s) in sigma.iter().enumerate() {
        let si = r * s;
        j.fixed_view_mut::<3, 3>(3 * i, 0)
            .copy_from(&Matrix3::identity());
        j.fixed_view_mut::<3, 3>(3 * i, 3)
            .copy_from(&(-si.cross_matrix()));
        jd.fixed_view_mut::<3, 3>(3 * i, 3)
            .copy_from(&(-(w.cross(&si)).cross_matrix()));
    }
    (j, jd)
}

/// The body at its mass centre: A_b = diag(m I, R I_b R^T), B_b = diag(0, [w x] I_w)
/// (A_b_dot - 2 B_b is skew), C_b = -m g.
fn body_dynamics(
    mass: f64,
    i_body: &Matrix3<f64>,
    r: &Matrix3<f64>,
    w: &Vector3<f64>,
) -> BodyDynamics {
    let i_w = r * i_body * r.transpose();
    let mut inertia = Matrix6::zeros();
    inertia
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * mass));
    inertia.fixed_view_mut::<3, 3>(3, 3).copy_from(&i_w);
    let mut coriolis = Matrix6::zeros();
    coriolis
        .fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(w.cross_matrix() * i_w));
    BodyDynamics {
        inertia,
        coriolis,
        gravity: Vector6::new(0.0, 0.0, mass * 9.81, 0.0, 0.0, 0.0),
    }
}

/// Independent plant: the DAE (2.15) with J q_ddot + J_dot q_dot = 0 (2.89) solved as one
/// KKT system for (q_ddot_b, q_ddot_r, F).
#[allow(clippy::too_many_arguments)]
fn kkt(
    body: &BodyDynamics,
    robot: &Dynamics<'_>,
    kin: &ContactKinematics<'_>,
    qb_dot: &Vector6<f64>,
    qr_dot: &DVector<f64>,
    m: &DVector<f64>,
) -> (Vector6<f64>, DVector<f64>, DVector<f64>) {
    let n = qr_dot.len();
    let k = kin.j_b.nrows();
    let size = 6 + n + k;
    let mut a = DMatrix::zeros(size, size);
    let mut b = DVector::zeros(size);
    for i in 0..6 {
        for j in 0..6 {
            a[(i, j)] = body.inertia[(i, j)];
        }
    }
    a.view_mut((6, 6), (n, n)).copy_from(robot.inertia);
    a.view_mut((0, 6 + n), (6, k))
        .copy_from(&(-kin.j_b.transpose()));
    a.view_mut((6, 6 + n), (n, k))
        .copy_from(&kin.j_r.transpose());
    a.view_mut((6 + n, 0), (k, 6)).copy_from(kin.j_b);
    a.view_mut((6 + n, 6), (k, n)).copy_from(&(-kin.j_r));
    let rb = -(body.coriolis * qb_dot) - body.gravity;
    for i in 0..6 {
        b[i] = rb[i];
    }
    let rr = m - robot.coriolis * qr_dot - robot.gravity;
    b.rows_mut(6, n).copy_from(&rr);
    let rc = -(kin.j_b_dot * qb_dot - kin.j_r_dot * qr_dot);
    b.rows_mut(6 + n, k).copy_from(&rc);
    let x = a.lu().solve(&b).expect("KKT system solvable");
    let qb_ddot = Vector6::from_iterator(x.rows(0, 6).iter().copied());
    (
        qb_ddot,
        x.rows(6, n).into_owned(),
        x.rows(6 + n, k).into_owned(),
    )
}

/// Contact directions spread around the body: h >= 3 near-equatorial unit vectors.
fn contact_dirs(h: usize, jitter: &[f64]) -> Vec<Vector3<f64>> {
    (0..h)
        .map(|i| {
            let az = std::f64::consts::TAU * i as f64 / h as f64 + 0.3 * jitter[2 * i];
            let el = 0.3 * jitter[2 * i + 1];
            Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
        })
        .collect()
}

// ---------------------------------------------------------------- 2-link arm

struct TwoLink {
    a: f64,
    b: f64,
    d: f64,
    g1: f64,
    g2: f64,
}

impl TwoLink {
    fn new() -> Self {
        let (m1, m2, l1, l2) = (1.0, 0.8, 0.4, 0.3);
        let (lc1, lc2) = (l1 / 2.0, l2 / 2.0);
        let (i1, i2) = (m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0);
        Self {
            a: i1 + i2 + m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2),
            b: m2 * l1 * lc2,
            d: i2 + m2 * lc2 * lc2,
            g1: (m1 * lc1 + m2 * l1) * 9.81,
            g2: m2 * lc2 * 9.81,
        }
    }

    /// (M, B, C) at (q, q_dot): the Christoffel-based B makes M_dot - 2B skew.
    fn dynamics(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
    ) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>) {
        let (c2, s2) = (q[1].cos(), q[1].sin());
        let m = DMatrix::from_row_slice(
            2,
            2,
            &[
                self.a + 2.0 * self.b * c2,
                self.d + self.b * c2,
                self.d + self.b * c2,
                self.d,
            ],
        );
        let hh = self.b * s2;
        let b =
            DMatrix::from_row_slice(2, 2, &[-hh * qd[1], -hh * (qd[0] + qd[1]), hh * qd[0], 0.0]);
        let g = DVector::from_vec(vec![
            self.g1 * q[0].cos() + self.g2 * (q[0] + q[1]).cos(),
            self.g2 * (q[0] + q[1]).cos(),
        ]);
        (m, b, g)
    }
}

fn desired(t: f64) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    let q = DVector::from_vec(vec![0.5 * (1.3 * t).sin(), 1.0 + 0.4 * (2.1 * t).cos()]);
    let qd = DVector::from_vec(vec![0.65 * (1.3 * t).cos(), -0.84 * (2.1 * t).sin()]);
    let qdd = DVector::from_vec(vec![-0.845 * (1.3 * t).sin(), -1.764 * (2.1 * t).cos()]);
    (q, qd, qdd)
}

/// Joint-space two-level law on a 2-link arm, control evaluated inside every RK4 stage:
/// `U = 1/2 dq_dot^T M dq_dot` decreases monotonically (2.44) and the tracking error
/// decays to zero.
#[test]
fn two_link_arm_tracks_with_decaying_error() {
    let arm = TwoLink::new();
    let pi = 4.0;
    let lambda = DMatrix::identity(2, 2) * 2.0;
    let f = |t: f64, q: &DVector<f64>, qd: &DVector<f64>| -> (DVector<f64>, f64) {
        let (m, b, g) = arm.dynamics(q, qd);
        let (q_d, qd_d, qdd_d) = desired(t);
        let v_ref = -(q - &q_d) * pi + &qd_d;
        let a_ref = -(qd - &qd_d) * pi + &qdd_d;
        let mut tau = DVector::zeros(2);
        robot_torque(
            &lambda,
            &Dynamics {
                inertia: &m,
                coriolis: &b,
                gravity: &g,
            },
            qd,
            &v_ref,
            &a_ref,
            &mut tau,
        );
        let dv = qd - &v_ref;
        let u = 0.5 * dv.dot(&(&m * &dv));
        let qdd = m.lu().solve(&(tau - b * qd - g)).unwrap();
        (qdd, u)
    };
    let dt = 1e-3;
    let mut q = DVector::from_vec(vec![-0.4, 1.8]);
    let mut qd = DVector::from_vec(vec![1.0, -2.0]);
    let e0 = (&q - desired(0.0).0).norm();
    let (_, mut u_prev) = f(0.0, &q, &qd);
    for k in 0..6000 {
        let t = k as f64 * dt;
        let (a1, u) = f(t, &q, &qd);
        assert!(
            u <= u_prev * (1.0 + 1e-9) + 1e-15,
            "U rose at t = {t}: {u_prev} -> {u}"
        );
        u_prev = u;
        let (q2, v2) = (&q + &qd * (dt / 2.0), &qd + &a1 * (dt / 2.0));
        let (a2, _) = f(t + dt / 2.0, &q2, &v2);
        let (q3, v3) = (&q + &v2 * (dt / 2.0), &qd + &a2 * (dt / 2.0));
        let (a3, _) = f(t + dt / 2.0, &q3, &v3);
        let (q4, v4) = (&q + &v3 * dt, &qd + &a3 * dt);
        let (a4, _) = f(t + dt, &q4, &v4);
        q += (&qd + &v2 * 2.0 + &v3 * 2.0 + &v4) * (dt / 6.0);
        qd += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (dt / 6.0);
        let e = (&q - desired(t + dt).0).norm();
        if t > 3.0 {
            assert!(e < 1e-3 * e0, "t = {t}: |e| = {e}");
        }
    }
    assert!((&q - desired(6.0).0).norm() < 1e-5 * e0);
}

// ---------------------------------------------------------------- references (2.80)

/// (q_dot_r, q_ddot_r, J_r, J_b, q_dot_b) at one instant.
type Sample = (
    DVector<f64>,
    DVector<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    Vector6<f64>,
);

proptest! {
    #![proptest_config(config(128))]

    /// (2.30) satisfies the contact constraint (2.12) with the minimum-norm joint
    /// velocities, and (2.80) with (2.84) is its exact time derivative.
    #[test]
    fn joint_references_and_their_rate(
        h in 1usize..4,
        extra in 0usize..4,
        v in prop::collection::vec(-1.0..1.0f64, 64),
        t0 in -0.5..0.5f64,
    ) {
        let k = 3 * h;
        let n = k + extra;
        let j0 = DMatrix::from_fn(k, n, |i, j| if i == j { 2.0 } else { 0.0 }) + mat(k, n, &v) * 0.5;
        let j1 = mat(k, n, &v[7..]);
        let j2 = mat(k, n, &v[13..]) * 0.5;
        let jb0 = mat(k, 6, &v[21..]);
        let jb1 = mat(k, 6, &v[29..]);
        let v0 = Vector6::from_iterator(v[40..46].iter().copied());
        let v1 = Vector6::from_iterator(v[46..52].iter().copied());
        let v2 = Vector6::from_iterator(v[52..58].iter().copied());
        let mut law = TwoLevelLaw::new(n, h);
        let mut at = |t: f64| -> Sample {
            let j_r = &j0 + &j1 * t + &j2 * (t * t);
            let j_r_dot = &j1 + &j2 * (2.0 * t);
            let j_b = &jb0 + &jb1 * t;
            let qb = v0 + v1 * t + v2 * (t * t);
            let qbd = v1 + v2 * (2.0 * t);
            let kin = ContactKinematics { j_b: &j_b, j_b_dot: &jb1, j_r: &j_r, j_r_dot: &j_r_dot };
            law.references(&kin, &qb, &qbd).unwrap();
            (law.qr_dot_ref().clone(), law.qr_ddot_ref().clone(), j_r, j_b, qb)
        };
        let (qr, qrd, j_r, j_b, qb) = at(t0);
        // (2.12): J_r q_dot_r = J_b q_dot_b
        prop_assert!((&j_r * &qr - &j_b * qb).amax() < 1e-10);
        // minimum norm: q_dot_r is in the row space of J_r
        let w = (&j_r * j_r.transpose()).lu().solve(&(&j_r * &qr)).unwrap();
        prop_assert!((j_r.transpose() * w - &qr).amax() < 1e-10);
        let step = 1e-5;
        let fd = (at(t0 + step).0 - at(t0 - step).0) / (2.0 * step);
        prop_assert!((&fd - &qrd).amax() < 1e-6 * (1.0 + qrd.amax()), "fd {} law {}", fd, qrd);
    }
}

// ---------------------------------------------------------------- constrained dynamics

struct Random {
    body: BodyDynamics,
    a_r: DMatrix<f64>,
    b_r: DMatrix<f64>,
    c_r: DVector<f64>,
    j_b: DMatrix<f64>,
    j_b_dot: DMatrix<f64>,
    j_r: DMatrix<f64>,
    j_r_dot: DMatrix<f64>,
    qb_dot: Vector6<f64>,
    qr_dot: DVector<f64>,
    m: DVector<f64>,
}

fn random_system(h: usize, extra: usize, v: &[f64], sigma: &[Vector3<f64>]) -> Random {
    let k = 3 * h;
    let n = k + extra;
    let r = *Rotation3::new(Vector3::new(v[0], v[1], v[2]) * 2.0).matrix();
    let w = Vector3::new(v[3], v[4], v[5]);
    let (j_b, j_b_dot) = body_jacobians(&r, &w, sigma);
    let i_b = Matrix3::from_diagonal(&Vector3::new(2.0e-4, 3.0e-4, 2.5e-4));
    let body = body_dynamics(0.3 + 0.2 * v[6].abs(), &i_b, &r, &w);
    let j_r =
        DMatrix::from_fn(k, n, |i, j| if i == j { 0.08 } else { 0.0 }) + mat(k, n, &v[7..]) * 0.02;
    let j_r_dot = mat(k, n, &v[11..]) * 0.05;
    let mut qb_dot = Vector6::from_iterator(v[17..23].iter().copied());
    qb_dot.fixed_rows_mut::<3>(3).copy_from(&w);
    let qr_dot = j_r.transpose()
        * (&j_r * j_r.transpose())
            .lu()
            .solve(&(&j_b * qb_dot))
            .unwrap();
    Random {
        body,
        a_r: spd(n, &v[23..], 0.01) * 0.01,
        b_r: mat(n, n, &v[29..]) * 0.01,
        c_r: DVector::from_fn(n, |i, _| v[(31 + i) % v.len()]),
        j_b,
        j_b_dot,
        j_r,
        j_r_dot,
        qb_dot,
        qr_dot,
        m: DVector::from_fn(n, |i, _| v[(37 + 2 * i) % v.len()]),
    }
}

impl Random {
    fn robot(&self) -> Dynamics<'_> {
        Dynamics {
            inertia: &self.a_r,
            coriolis: &self.b_r,
            gravity: &self.c_r,
        }
    }
    fn kin(&self) -> ContactKinematics<'_> {
        ContactKinematics {
            j_b: &self.j_b,
            j_b_dot: &self.j_b_dot,
            j_r: &self.j_r,
            j_r_dot: &self.j_r_dot,
        }
    }
}

proptest! {
    #![proptest_config(config(128))]

    /// (2.90) equals the KKT solution of the DAE; adding J_r^T Phi with Phi in ker(J_b^T)
    /// (2.51) leaves every acceleration unchanged and adds exactly Phi to the contact
    /// forces (2.52), (2.94).
    #[test]
    fn internal_term_changes_forces_not_motion(
        h in 3usize..5,
        extra in 0usize..3,
        v in prop::collection::vec(-1.0..1.0f64, 64),
        jitter in prop::collection::vec(-1.0..1.0f64, 10),
        radius in 0.02..0.06f64,
    ) {
        let sigma: Vec<_> = contact_dirs(h, &jitter).iter().map(|u| u * radius).collect();
        let s = random_system(h, extra, &v, &sigma);
        let mut cf = ContactForces::new(s.j_r.ncols(), h);
        let f = cf.solve(&s.robot(), &s.body, &s.kin(), &s.qb_dot, &s.qr_dot, &s.m).unwrap().clone();
        let (ab, ar, f_kkt) = kkt(&s.body, &s.robot(), &s.kin(), &s.qb_dot, &s.qr_dot, &s.m);
        prop_assert!((&f - &f_kkt).amax() < 1e-8 * (1.0 + f_kkt.amax()), "{} vs {}", f, f_kkt);
        // an arbitrary internal force: project a random vector on ker(J_b^T)
        let raw = DVector::from_fn(3 * h, |i, _| v[(5 * i + 3) % v.len()] * 10.0);
        let pb = &s.j_b * (s.j_b.transpose() * &s.j_b).try_inverse().unwrap() * s.j_b.transpose();
        let phi = &raw - &pb * &raw;
        prop_assert!((s.j_b.transpose() * &phi).amax() < 1e-9);
        let m2 = &s.m + s.j_r.transpose() * &phi;
        let (ab2, ar2, f2) = kkt(&s.body, &s.robot(), &s.kin(), &s.qb_dot, &s.qr_dot, &m2);
        prop_assert!((ab2 - ab).amax() < 1e-8 * (1.0 + ab.amax()));
        prop_assert!((ar2 - &ar).amax() < 1e-8 * (1.0 + ar.amax()));
        prop_assert!((f2 - (&f_kkt + &phi)).amax() < 1e-8 * (1.0 + f_kkt.amax() + phi.amax()));
    }

    /// (2.106): Phi lies in ker(J_b^T), leaves the motion forces alone, and puts every
    /// contact force inside its friction cone with margin (gamma - 1) g(F_m) (2.105).
    #[test]
    fn open_loop_internal_forces_are_internal_and_in_the_cones(
        h in 3usize..6,
        jitter in prop::collection::vec(-1.0..1.0f64, 12),
        radius in 0.02..0.06f64,
        mu in 0.3..1.0f64,
        gamma in 1.05..3.0f64,
        axis in prop::array::uniform3(-2.0..2.0f64),
        f0 in prop::collection::vec(-5.0..5.0f64, 15),
    ) {
        let dirs = contact_dirs(h, &jitter);
        let sigma: Vec<_> = dirs.iter().map(|u| u * radius).collect();
        let normals: Vec<_> = dirs.iter().map(|u| -u).collect();
        let grasp = GraspForces::new(&sigma, &normals, mu, gamma);
        prop_assume!(grasp.is_ok());
        let mut grasp = grasp.unwrap();
        let r = *Rotation3::new(Vector3::from(axis)).matrix();
        let (j_b, _) = body_jacobians(&r, &Vector3::zeros(), &sigma);
        let f0 = DVector::from_fn(3 * h, |i, _| f0[i]);
        let phi = grasp.open_loop(&r, &f0).clone();
        prop_assert!((j_b.transpose() * &phi).amax() < 1e-9 * (1.0 + phi.amax()), "J_b^T Phi = {}", j_b.transpose() * &phi);
        let f = &f0 + &phi;
        let (fm0, _) = grasp.decompose(&r, &f0);
        let fm0 = fm0.clone();
        let (fm, fo) = grasp.decompose(&r, &f);
        let (fm, fo) = (fm.clone(), fo.clone());
        prop_assert!((fm - &fm0).amax() < 1e-9 * (1.0 + fm0.amax()));
        // F_o is gamma g R Psi_bar (2.105)
        let g = (0..h).map(|i| fm0.fixed_rows::<3>(3 * i).norm()).fold(0.0, f64::max);
        let mut rotated = DVector::zeros(3 * h);
        for i in 0..h {
            let b = r * grasp.reference().fixed_rows::<3>(3 * i);
            rotated.fixed_rows_mut::<3>(3 * i).copy_from(&b);
        }
        prop_assert!((fo - rotated * (gamma * g)).amax() < 1e-9 * (1.0 + g));
        let margin = grasp.min_friction_margin(&r, &f);
        prop_assert!(margin >= (gamma - 1.0) * g - 1e-9 * (1.0 + g), "margin {} g {}", margin, g);
        prop_assert!(margin > 0.0);
    }

    /// (2.107) with measured forces: F_o converges to gamma g(F_m) R Psi_bar while Phi
    /// stays in ker(J_b^T), also while the body turns.
    #[test]
    fn closed_loop_internal_forces_converge(
        jitter in prop::collection::vec(-1.0..1.0f64, 8),
        mu in 0.4..1.0f64,
        axis in prop::array::uniform3(-2.0..2.0f64),
        spin in prop::array::uniform3(-1.0..1.0f64),
        f0 in prop::collection::vec(-5.0..5.0f64, 12),
    ) {
        let h = 4;
        let dirs = contact_dirs(h, &jitter);
        let sigma: Vec<_> = dirs.iter().map(|u| u * 0.04).collect();
        let normals: Vec<_> = dirs.iter().map(|u| -u).collect();
        let grasp = GraspForces::new(&sigma, &normals, mu, 1.5);
        prop_assume!(grasp.is_ok());
        let mut grasp = grasp.unwrap();
        let f0 = DVector::from_fn(3 * h, |i, _| f0[i]);
        let (k, dt) = (40.0, 1e-3);
        let mut rot = Rotation3::new(Vector3::from(axis));
        let spin = Vector3::from(spin);
        let mut phi = DVector::zeros(3 * h);
        for _ in 0..400 {
            let r = *rot.matrix();
            let (j_b, _) = body_jacobians(&r, &Vector3::zeros(), &sigma);
            let f = &f0 + &phi;
            phi = grasp.closed_loop(&r, &f, k, dt).clone();
            prop_assert!((j_b.transpose() * &phi).amax() < 1e-9 * (1.0 + phi.amax()));
            rot = Rotation3::new(spin * dt) * rot;
        }
        // hold still and let it settle
        let r = *rot.matrix();
        for _ in 0..600 {
            let f = &f0 + &phi;
            phi = grasp.closed_loop(&r, &f, k, dt).clone();
        }
        let f = &f0 + &phi;
        let (fm, _) = grasp.decompose(&r, &f);
        let g = (0..h).map(|i| fm.fixed_rows::<3>(3 * i).norm()).fold(0.0, f64::max);
        let margin = grasp.min_friction_margin(&r, &f);
        prop_assert!(margin >= 0.5 * g * 0.99 - 1e-6, "margin {} g {}", margin, g);
    }
}

/// The friction margin is the distance to the cone surface (positive inside).
#[test]
fn friction_margin_geometry() {
    let n = Vector3::z();
    // on the axis: distance f_n sin(atan mu)
    let m = friction_cone_margin(&Vector3::new(0.0, 0.0, 2.0), &n, 0.5);
    assert!((m - 2.0 * (0.5f64).atan().sin()).abs() < 1e-12);
    // on the surface
    assert!(friction_cone_margin(&Vector3::new(1.0, 0.0, 2.0), &n, 0.5).abs() < 1e-12);
    // pulling instead of pushing
    assert!(friction_cone_margin(&Vector3::new(0.0, 0.0, -1.0), &n, 0.5) < 0.0);
}

/// A grasp whose projected normals leave the cones is refused; so is a non-internal
/// reference.
#[test]
fn bad_grasps_are_refused() {
    // three contacts on one side of a sphere: the normals cannot squeeze
    let dirs = [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.9, 0.43589, 0.0),
        Vector3::new(0.9, 0.0, 0.43589),
    ];
    let sigma: Vec<_> = dirs.iter().map(|u| u * 0.03).collect();
    let normals: Vec<_> = dirs.iter().map(|u| -u).collect();
    assert!(GraspForces::new(&sigma, &normals, 0.5, 1.5).is_err());
    let dirs = contact_dirs(3, &[0.0; 6]);
    let sigma: Vec<_> = dirs.iter().map(|u| u * 0.03).collect();
    let normals: Vec<_> = dirs.iter().map(|u| -u).collect();
    assert!(GraspForces::new(&sigma, &normals, 0.5, 1.5).is_ok());
    let push = DVector::from_fn(9, |i, _| if i % 3 == 0 { 1.0 } else { 0.0 });
    assert!(GraspForces::with_reference(&sigma, &normals, 0.5, 1.5, &push).is_err());
    // G of (2.7): G^T of the symmetric squeeze is zero
    let g = grasp_jacobian(&sigma);
    let squeeze = DVector::from_fn(9, |i, _| normals[i / 3][i % 3]);
    assert!((g.transpose() * squeeze).amax() < 1e-12);
}

// ---------------------------------------------------------------- grasped body

/// A body held by three 3-joint fingers (constant, well-conditioned contact Jacobians),
/// with gravity, tracking a moving and turning goal under (2.29), (2.43), (2.51) and the
/// open-loop grasp force law (2.106), the plant being the KKT solution of the DAE.
/// The pose error decays at the rate of Pi and every contact force stays inside its cone.
#[test]
fn grasped_body_tracks_goal_with_forces_in_cones() {
    let h = 3;
    let n = 9;
    let mu = 0.6;
    let gamma = 1.5;
    let dirs = contact_dirs(h, &[0.1, -0.2, 0.3, 0.1, -0.1, 0.2]);
    let sigma: Vec<_> = dirs.iter().map(|u| u * 0.04).collect();
    let normals: Vec<_> = dirs.iter().map(|u| -u).collect();
    let mut grasp = GraspForces::new(&sigma, &normals, mu, gamma).unwrap();
    let mut law = TwoLevelLaw::new(n, h);
    let mut cf = ContactForces::new(n, h);
    let fingers = [0.3, -0.2, 0.5, 0.1, -0.4, 0.2, 0.3, 0.1, -0.3];
    let mut j_r = DMatrix::zeros(9, 9);
    for f in 0..3 {
        let jf =
            (Matrix3::identity() + mat(3, 3, &fingers[f..]).fixed_view::<3, 3>(0, 0) * 0.3) * 0.06;
        j_r.fixed_view_mut::<3, 3>(3 * f, 3 * f).copy_from(&jf);
    }
    let j_r_dot = DMatrix::zeros(9, 9);
    let a_r = spd(9, &fingers, 0.5) * 2e-4;
    let b_r = DMatrix::zeros(9, 9);
    let c_r = DVector::from_fn(9, |i, _| 0.01 * (i as f64 - 4.0));
    let robot = Dynamics {
        inertia: &a_r,
        coriolis: &b_r,
        gravity: &c_r,
    };
    let (mass, i_b) = (
        0.2,
        Matrix3::from_diagonal(&Vector3::new(1.5e-4, 2.0e-4, 1.0e-4)),
    );
    let pi = Matrix6::identity() * 4.0;
    let lambda = DMatrix::identity(9, 9) * 0.05;
    let w_a = Vector3::new(0.0, 0.2, 0.4);
    let goal = |t: f64| {
        let x = Vector3::new(
            0.02 * t.sin(),
            0.01 * (1.0 - t.cos()),
            0.3 + 0.01 * (2.0 * t).sin(),
        );
        let v = Vector3::new(0.02 * t.cos(), 0.01 * t.sin(), 0.02 * (2.0 * t).cos());
        let a = Vector3::new(-0.02 * t.sin(), 0.01 * t.cos(), -0.04 * (2.0 * t).sin());
        (x, Rotation3::new(w_a * t), v, a)
    };
    let (x0, r0, _, _) = goal(0.0);
    let mut x = x0 + Vector3::new(0.004, -0.003, 0.002);
    let mut rot = Rotation3::new(Vector3::new(0.1, -0.05, 0.08)) * r0;
    let mut v = Vector3::zeros();
    let mut w = Vector3::zeros();
    let dt = 5e-4;
    let mut e0 = None;
    let mut t = 0.0;
    for _ in 0..6000 {
        let (xa, ra, va, aa) = goal(t);
        let r = *rot.matrix();
        let rho = rotation_error(&rot, &ra, DEFAULT_SIN_EPS);
        let rho_dot = rotation_error_rate(&rot, &ra, &rho, &w, &w_a);
        let e = Vector6::new(
            x.x - xa.x,
            x.y - xa.y,
            x.z - xa.z,
            rho.rho.x,
            rho.rho.y,
            rho.rho.z,
        );
        let e_dot = Vector6::new(
            v.x - va.x,
            v.y - va.y,
            v.z - va.z,
            rho_dot.x,
            rho_dot.y,
            rho_dot.z,
        );
        let e_norm = e.norm();
        let e_start = *e0.get_or_insert(e_norm);
        // exp(-4 t) from (2.31), plus the transient of the velocity loop and the sampling
        assert!(
            e_norm <= 1.5 * e_start * (-3.0 * t).exp() + 2e-5,
            "t = {t}: |e| = {e_norm}"
        );
        let qa_dot = Vector6::new(va.x, va.y, va.z, w_a.x, w_a.y, w_a.z);
        let qa_ddot = Vector6::new(aa.x, aa.y, aa.z, 0.0, 0.0, 0.0);
        let qb_dot_ref = body_velocity_ref(&pi, &e, &qa_dot);
        let qb_ddot_ref = body_acceleration_ref(&pi, &e_dot, &qa_ddot);
        let (j_b, j_b_dot) = body_jacobians(&r, &w, &sigma);
        let kin = ContactKinematics {
            j_b: &j_b,
            j_b_dot: &j_b_dot,
            j_r: &j_r,
            j_r_dot: &j_r_dot,
        };
        let body = body_dynamics(mass, &i_b, &r, &w);
        let qb_dot = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        // fingers rigidly on the contact points: q_dot_r from (2.12)
        let qr_dot = j_r.clone().lu().solve(&(&j_b * qb_dot)).unwrap();
        law.references(&kin, &qb_dot_ref, &qb_ddot_ref).unwrap();
        let m0 = law
            .torque(
                &lambda,
                &robot,
                &qr_dot,
                &body,
                &kin,
                &qb_dot_ref,
                &qb_ddot_ref,
                None,
            )
            .unwrap()
            .clone();
        let f0 = cf
            .solve(&robot, &body, &kin, &qb_dot, &qr_dot, &m0)
            .unwrap()
            .clone();
        let phi = grasp.open_loop(&r, &f0).clone();
        let m = law
            .torque(
                &lambda,
                &robot,
                &qr_dot,
                &body,
                &kin,
                &qb_dot_ref,
                &qb_ddot_ref,
                Some(&phi),
            )
            .unwrap()
            .clone();
        let (acc, _, f) = kkt(&body, &robot, &kin, &qb_dot, &qr_dot, &m);
        let margin = grasp.min_friction_margin(&r, &f);
        assert!(
            margin > 0.0,
            "t = {t}: a contact force left its cone ({margin})"
        );
        v += acc.fixed_rows::<3>(0) * dt;
        w += acc.fixed_rows::<3>(3) * dt;
        x += v * dt;
        rot = Rotation3::new(w * dt) * rot;
        t += dt;
    }
    let (xa, ra, _, _) = goal(t);
    let rho = rotation_error(&rot, &ra, DEFAULT_SIN_EPS);
    assert!(
        (x - xa).norm() < 1e-4 && rho.rho.norm() < 1e-3,
        "final |d| {} |rho| {}",
        (x - xa).norm(),
        rho.rho.norm()
    );
}
