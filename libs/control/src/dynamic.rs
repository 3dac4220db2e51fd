//! Dynamic two-level law of Chapter 2 and grasp-force control, for a torque-controlled
//! plant: a robot (joints `q_r`, `n` of them) holding a rigid body with `h` point contacts.
//!
//! Implemented equations:
//! - upper level: body velocity reference `q_dot_b = -Pi e + q_dot_a` (2.29) and its rate
//!   `q_ddot_b = -Pi e_dot + q_ddot_a` (2.78); joint velocity reference
//!   `q_dot_r = J_r# J_b q_dot_b` (2.30) and its rate (2.80), with
//!   `d/dt J# = [J_dot^T - J^T (J J^T)^-1 (J_dot J^T + J J_dot^T)] (J J^T)^-1` (2.82)-(2.84),
//!   `J_r#` the Moore-Penrose right inverse ([`TwoLevelLaw::references`]);
//! - lower level: joint torques
//!   `m = -Lambda dq_dot_r + (A_r q_ddot_r + B_r q_dot_r + C_r) + (J_b+ J_r)^T (A_b q_ddot_b + B_b q_dot_b + C_b) + J_r^T Phi`
//!   (2.43), (2.51), with `Phi` in `ker(J_b^T)` ([`robot_torque`], [`TwoLevelLaw::torque`]);
//! - the contact forces of the rigid-contact DAE for given torques (2.89)-(2.90)
//!   ([`ContactForces`]), which the open-loop force law needs;
//! - motion / internal decomposition `F = P_b F + (I - P_b) F`,
//!   `P_b = J_b (J_b^T J_b)^-1 J_b^T` (2.96)-(2.98);
//! - a reference set of internal forces (2.99)-(2.103) with unit distance from the friction
//!   cones, the open-loop law (2.104)-(2.106) and the closed-loop law (2.107)
//!   ([`GraspForces`]).
//!
//! Conventions: every vector is projected on the base frame `<0>` unless named otherwise;
//! `q_dot_b = col(v, omega)` of the body frame (2.4), linear part first; `F` stacks the
//! contact forces acting on the body (2.8); `J_b = R^(h) G R^(2)T` (2.7) with
//! `G = [I_3, -[sigma_i x]]_i`, 3h x 6. `B` matrices are Coriolis/centrifugal matrices
//! with `A_dot - 2B` skew-symmetric, the property the Lyapunov argument (2.40) rests on.
//!
//! Sizes vary with the robot, so the matrices are `DMatrix`/`DVector`; every per-cycle call
//! works in workspaces preallocated by the constructors and does not allocate.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn, Matrix3, Matrix6, Vector3, Vector6};

use crate::ControlError;

/// Body velocity reference (2.29): `q_dot_b = -Pi e + q_dot_a`. `pi`: positive definite
/// gain, 1/s; `e = col(d, rho)` (2.24), m and rad; `qa_dot`: goal twist (2.28), m/s, rad/s.
pub fn body_velocity_ref(
    pi: &Matrix6<f64>,
    e: &Vector6<f64>,
    qa_dot: &Vector6<f64>,
) -> Vector6<f64> {
    qa_dot - pi * e
}

/// Body acceleration reference (2.78): `q_ddot_b = -Pi e_dot + q_ddot_a`, with
/// `e_dot = col(x_dot - x_dot_a, rho_dot)` (2.55).
pub fn body_acceleration_ref(
    pi: &Matrix6<f64>,
    e_dot: &Vector6<f64>,
    qa_ddot: &Vector6<f64>,
) -> Vector6<f64> {
    qa_ddot - pi * e_dot
}

/// Dynamics of the robot at the current state, (2.14): `A_r q_ddot + B_r q_dot + C_r`.
#[derive(Debug, Clone, Copy)]
pub struct Dynamics<'a> {
    /// inertia matrix A_r, n x n, positive definite, kg m^2
    pub inertia: &'a DMatrix<f64>,
    /// Coriolis/centrifugal matrix B_r(q, q_dot), n x n, with `A_dot - 2 B` skew
    pub coriolis: &'a DMatrix<f64>,
    /// gravity torques C_r, n, N m
    pub gravity: &'a DVector<f64>,
}

/// Dynamics of the held body at the current state, written at the origin of its frame
/// `<b>`, base-frame projections (2.9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDynamics {
    /// generalized inertia A_b(R), positive definite
    pub inertia: Matrix6<f64>,
    /// centrifugal/Coriolis matrix B_b(R, q_dot_b), with `A_b_dot - 2 B_b` skew
    pub coriolis: Matrix6<f64>,
    /// gravity term C_b(R) (force, torque), N and N m
    pub gravity: Vector6<f64>,
}

/// Contact kinematics of the grasp at the current state.
#[derive(Debug, Clone, Copy)]
pub struct ContactKinematics<'a> {
    /// body Jacobian J_b at the contact points (2.6), 3h x 6
    pub j_b: &'a DMatrix<f64>,
    /// its derivative (2.88), 3h x 6
    pub j_b_dot: &'a DMatrix<f64>,
    /// robot Jacobian J_r of the contact points (2.10), 3h x n, full row rank
    pub j_r: &'a DMatrix<f64>,
    /// its derivative (2.87), 3h x n
    pub j_r_dot: &'a DMatrix<f64>,
}

/// Robot part of the lower-level law (2.43):
/// `out = -Lambda (q_dot - q_dot_ref) + A q_ddot_ref + B q_dot_ref + C`, N m.
///
/// Alone (no held body) it is the free-motion joint velocity tracking law the thesis
/// extends: `U = 1/2 dq_dot^T A dq_dot` then decreases as `U_dot = -dq_dot^T Lambda dq_dot`.
///
/// # Panics
/// If the sizes disagree.
pub fn robot_torque(
    lambda: &DMatrix<f64>,
    robot: &Dynamics<'_>,
    q_dot: &DVector<f64>,
    q_dot_ref: &DVector<f64>,
    q_ddot_ref: &DVector<f64>,
    out: &mut DVector<f64>,
) {
    out.copy_from(robot.gravity);
    out.gemv(1.0, robot.inertia, q_ddot_ref, 1.0);
    out.gemv(1.0, robot.coriolis, q_dot_ref, 1.0);
    out.gemv(-1.0, lambda, q_dot, 1.0);
    out.gemv(1.0, lambda, q_dot_ref, 1.0);
}

/// `out = M M^T` for a (rows x cols) `M`, without allocating.
fn gram_rows(m: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    let (r, c) = m.shape();
    for i in 0..r {
        for j in 0..=i {
            let mut s = 0.0;
            for l in 0..c {
                s += m[(i, l)] * m[(j, l)];
            }
            out[(i, j)] = s;
            out[(j, i)] = s;
        }
    }
}

/// `J_b^T J_b` (6 x 6) of a 3h x 6 body Jacobian.
fn gram_cols6(j_b: &DMatrix<f64>) -> Matrix6<f64> {
    let mut g = Matrix6::zeros();
    for a in 0..6 {
        for b in 0..=a {
            let s = j_b.column(a).dot(&j_b.column(b));
            g[(a, b)] = s;
            g[(b, a)] = s;
        }
    }
    g
}

/// A Cholesky slot holding the factor of an identity, so the storage exists before the
/// first cycle.
fn identity_factor(n: usize) -> Option<Cholesky<f64, Dyn>> {
    Cholesky::new(DMatrix::identity(n, n))
}

/// Cholesky factorisation of an `n x n` matrix in the storage of `slot`: the previous
/// factor's matrix is refilled by `fill` and factored in place. Allocates only after a
/// failed factorisation (which consumed the storage).
fn factor(
    slot: &mut Option<Cholesky<f64, Dyn>>,
    n: usize,
    fill: impl FnOnce(&mut DMatrix<f64>),
    what: &'static str,
) -> Result<(), ControlError> {
    let mut m = match slot.take() {
        Some(c) => c.unpack_dirty(),
        None => DMatrix::zeros(n, n),
    };
    fill(&mut m);
    *slot = Cholesky::new(m);
    if slot.is_some() {
        Ok(())
    } else {
        Err(ControlError::Singular { what })
    }
}

/// Workspace and result of the two-level law (2.29)-(2.30), (2.43)/(2.51), (2.80).
#[derive(Debug, Clone)]
pub struct TwoLevelLaw {
    joints: usize,
    rows: usize,
    /// Cholesky factor of J_r J_r^T
    gram: Option<Cholesky<f64, Dyn>>,
    v: DVector<f64>,
    w: DVector<f64>,
    s: DVector<f64>,
    a1: DVector<f64>,
    qr_dot_ref: DVector<f64>,
    qr_ddot_ref: DVector<f64>,
    f_motion: DVector<f64>,
    torque: DVector<f64>,
}

impl TwoLevelLaw {
    /// Workspace for a robot of `joints` joints holding a body at `contacts` points.
    pub fn new(joints: usize, contacts: usize) -> Self {
        let rows = 3 * contacts;
        Self {
            joints,
            rows,
            gram: identity_factor(rows),
            v: DVector::zeros(rows),
            w: DVector::zeros(rows),
            s: DVector::zeros(rows),
            a1: DVector::zeros(joints),
            qr_dot_ref: DVector::zeros(joints),
            qr_ddot_ref: DVector::zeros(joints),
            f_motion: DVector::zeros(rows),
            torque: DVector::zeros(joints),
        }
    }

    fn check(&self, kin: &ContactKinematics<'_>) {
        assert_eq!(kin.j_b.shape(), (self.rows, 6), "J_b must be 3h x 6");
        assert_eq!(
            kin.j_b_dot.shape(),
            (self.rows, 6),
            "J_b_dot must be 3h x 6"
        );
        assert_eq!(
            kin.j_r.shape(),
            (self.rows, self.joints),
            "J_r must be 3h x n"
        );
        assert_eq!(
            kin.j_r_dot.shape(),
            (self.rows, self.joints),
            "J_r_dot must be 3h x n"
        );
    }

    /// Joint velocity reference (2.30) and its rate (2.80), (2.84), from the body
    /// references of (2.29), (2.78). Read them with [`TwoLevelLaw::qr_dot_ref`] and
    /// [`TwoLevelLaw::qr_ddot_ref`]. `J_r` must have full row rank.
    ///
    /// # Panics
    /// If the sizes disagree with [`TwoLevelLaw::new`].
    pub fn references(
        &mut self,
        kin: &ContactKinematics<'_>,
        qb_dot_ref: &Vector6<f64>,
        qb_ddot_ref: &Vector6<f64>,
    ) -> Result<(), ControlError> {
        self.check(kin);
        let j_r = kin.j_r;
        factor(
            &mut self.gram,
            self.rows,
            |m| gram_rows(j_r, m),
            "J_r J_r^T",
        )?;
        let chol = self.gram.as_ref().expect("factor stored");
        // v = J_b q_dot_b; w = (J J^T)^-1 v; q_dot_r = J^T w = J# J_b q_dot_b (2.30)
        self.v.gemv(1.0, kin.j_b, qb_dot_ref, 0.0);
        self.w.copy_from(&self.v);
        chol.solve_mut(&mut self.w);
        self.qr_dot_ref.gemv_tr(1.0, j_r, &self.w, 0.0);
        // (d/dt J#) v = J_dot^T w - J^T (J J^T)^-1 (J_dot q_dot_r + J J_dot^T w) (2.84)
        self.a1.gemv_tr(1.0, kin.j_r_dot, &self.w, 0.0);
        self.s.gemv(1.0, kin.j_r_dot, &self.qr_dot_ref, 0.0);
        self.s.gemv(1.0, j_r, &self.a1, 1.0);
        chol.solve_mut(&mut self.s);
        self.qr_ddot_ref.copy_from(&self.a1);
        self.qr_ddot_ref.gemv_tr(-1.0, j_r, &self.s, 1.0);
        // + J# (J_b_dot q_dot_b + J_b q_ddot_b) (2.80)
        self.s.gemv(1.0, kin.j_b_dot, qb_dot_ref, 0.0);
        self.s.gemv(1.0, kin.j_b, qb_ddot_ref, 1.0);
        chol.solve_mut(&mut self.s);
        self.qr_ddot_ref.gemv_tr(1.0, j_r, &self.s, 1.0);
        Ok(())
    }

    /// Joint velocity reference of the last [`TwoLevelLaw::references`] (2.30), rad/s.
    pub fn qr_dot_ref(&self) -> &DVector<f64> {
        &self.qr_dot_ref
    }

    /// Joint acceleration reference of the last [`TwoLevelLaw::references`] (2.80), rad/s^2.
    pub fn qr_ddot_ref(&self) -> &DVector<f64> {
        &self.qr_ddot_ref
    }

    /// Minimum-norm motion forces `F_bar = (J_b+)^T (A_b q_ddot_b + B_b q_dot_b + C_b)`
    /// (first term of (2.95)) of the last [`TwoLevelLaw::torque`], N, base frame.
    pub fn motion_force_ref(&self) -> &DVector<f64> {
        &self.f_motion
    }

    /// Joint torques of (2.43), plus `J_r^T Phi` of (2.51) when `phi` (in `ker(J_b^T)`,
    /// e.g. from [`GraspForces::open_loop`]) is given, N m. Uses the joint references of
    /// the last [`TwoLevelLaw::references`]. `lambda`: positive definite gain, N m s;
    /// `qr_dot`: measured joint velocities; `body.coriolis` is evaluated at the actual
    /// body velocity (2.33).
    ///
    /// # Panics
    /// If the sizes disagree with [`TwoLevelLaw::new`].
    #[allow(clippy::too_many_arguments)]
    pub fn torque(
        &mut self,
        lambda: &DMatrix<f64>,
        robot: &Dynamics<'_>,
        qr_dot: &DVector<f64>,
        body: &BodyDynamics,
        kin: &ContactKinematics<'_>,
        qb_dot_ref: &Vector6<f64>,
        qb_ddot_ref: &Vector6<f64>,
        phi: Option<&DVector<f64>>,
    ) -> Result<&DVector<f64>, ControlError> {
        self.check(kin);
        robot_torque(
            lambda,
            robot,
            qr_dot,
            &self.qr_dot_ref,
            &self.qr_ddot_ref,
            &mut self.torque,
        );
        // (J_b+ J_r)^T w_b = J_r^T J_b (J_b^T J_b)^-1 w_b = J_r^T F_bar
        let w_b = body.inertia * qb_ddot_ref + body.coriolis * qb_dot_ref + body.gravity;
        let y = Cholesky::new(gram_cols6(kin.j_b))
            .ok_or(ControlError::Singular { what: "J_b^T J_b" })?
            .solve(&w_b);
        self.f_motion.gemv(1.0, kin.j_b, &y, 0.0);
        self.torque.gemv_tr(1.0, kin.j_r, &self.f_motion, 1.0);
        if let Some(phi) = phi {
            self.torque.gemv_tr(1.0, kin.j_r, phi, 1.0);
        }
        Ok(&self.torque)
    }
}

/// Contact forces of the rigid-contact DAE (2.15) for given joint torques, (2.89)-(2.90):
/// `F = -(J A^-1 J^T)^-1 [J A^-1 (mu - B q_dot - C) + J_dot q_dot]`, `J = [J_b, -J_r]`.
///
/// The open-loop force law (2.106) needs `F_bar + dF_bar` of (2.95); that is this `F` for
/// the torques of (2.51) with `Phi = 0`.
#[derive(Debug, Clone)]
pub struct ContactForces {
    joints: usize,
    rows: usize,
    inertia: Option<Cholesky<f64, Dyn>>,
    gram: Option<Cholesky<f64, Dyn>>,
    /// A_r^-1 J_r^T, n x 3h
    x_r: DMatrix<f64>,
    /// J_b A_b^-1, 3h x 6
    y_b: DMatrix<f64>,
    acc_r: DVector<f64>,
    force: DVector<f64>,
}

impl ContactForces {
    /// Workspace for a robot of `joints` joints holding a body at `contacts` points.
    pub fn new(joints: usize, contacts: usize) -> Self {
        let rows = 3 * contacts;
        Self {
            joints,
            rows,
            inertia: identity_factor(joints),
            gram: identity_factor(rows),
            x_r: DMatrix::zeros(joints, rows),
            y_b: DMatrix::zeros(rows, 6),
            acc_r: DVector::zeros(joints),
            force: DVector::zeros(rows),
        }
    }

    /// The contact forces on the body (2.90), N, base frame, for joint torques `m`.
    /// `qb_dot`, `qr_dot`: actual body twist and joint velocities.
    ///
    /// # Panics
    /// If the sizes disagree with [`ContactForces::new`].
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        robot: &Dynamics<'_>,
        body: &BodyDynamics,
        kin: &ContactKinematics<'_>,
        qb_dot: &Vector6<f64>,
        qr_dot: &DVector<f64>,
        m: &DVector<f64>,
    ) -> Result<&DVector<f64>, ControlError> {
        assert_eq!(kin.j_b.shape(), (self.rows, 6), "J_b must be 3h x 6");
        assert_eq!(
            kin.j_r.shape(),
            (self.rows, self.joints),
            "J_r must be 3h x n"
        );
        assert_eq!(m.len(), self.joints, "m must have n entries");
        let inertia = robot.inertia;
        factor(
            &mut self.inertia,
            self.joints,
            |a| a.copy_from(inertia),
            "A_r",
        )?;
        let ar = self.inertia.as_ref().expect("factor stored");
        let ab_inv = Cholesky::new(body.inertia)
            .ok_or(ControlError::Singular { what: "A_b" })?
            .inverse();
        // X_r = A_r^-1 J_r^T
        self.x_r.tr_copy_from(kin.j_r);
        ar.solve_mut(&mut self.x_r);
        // Y_b = J_b A_b^-1
        for i in 0..self.rows {
            for c in 0..6 {
                let mut s = 0.0;
                for l in 0..6 {
                    s += kin.j_b[(i, l)] * ab_inv[(l, c)];
                }
                self.y_b[(i, c)] = s;
            }
        }
        let (j_r, j_b, x_r, y_b) = (kin.j_r, kin.j_b, &self.x_r, &self.y_b);
        let rows = self.rows;
        factor(
            &mut self.gram,
            rows,
            |g| {
                // J A^-1 J^T = J_b A_b^-1 J_b^T + J_r A_r^-1 J_r^T (plain loops: gemm on
                // dynamic matrices allocates packing buffers)
                for i in 0..rows {
                    for j in 0..rows {
                        let mut s = 0.0;
                        for l in 0..j_r.ncols() {
                            s += j_r[(i, l)] * x_r[(l, j)];
                        }
                        for l in 0..6 {
                            s += y_b[(i, l)] * j_b[(j, l)];
                        }
                        g[(i, j)] = s;
                    }
                }
            },
            "J A^-1 J^T",
        )?;
        // J A^-1 (mu - B q_dot - C) + J_dot q_dot
        self.acc_r.copy_from(m);
        self.acc_r.gemv(-1.0, robot.coriolis, qr_dot, 1.0);
        self.acc_r -= robot.gravity;
        ar.solve_mut(&mut self.acc_r);
        let acc_b_free = ab_inv * (-(body.coriolis * qb_dot) - body.gravity);
        self.force.gemv(-1.0, kin.j_r, &self.acc_r, 0.0);
        self.force.gemv(1.0, kin.j_b, &acc_b_free, 1.0);
        self.force.gemv(1.0, kin.j_b_dot, qb_dot, 1.0);
        self.force.gemv(-1.0, kin.j_r_dot, qr_dot, 1.0);
        self.gram
            .as_ref()
            .expect("factor stored")
            .solve_mut(&mut self.force);
        self.force.neg_mut();
        Ok(&self.force)
    }
}

/// Signed distance of a contact force from the surface of its friction cone (2.102):
/// `(mu f_n - |f_t|) / sqrt(1 + mu^2)`, positive inside. `n`: unit inward normal, `mu`:
/// static friction coefficient. Exact Euclidean distance for forces inside the cone.
pub fn friction_cone_margin(f: &Vector3<f64>, n: &Vector3<f64>, mu: f64) -> f64 {
    let f_n = f.dot(n);
    let f_t = (f - n * f_n).norm();
    (mu * f_n - f_t) / (1.0 + mu * mu).sqrt()
}

/// Grasp geometry and internal-force control (2.96)-(2.107).
///
/// Holds the constant body-frame geometry: contact points `sigma_i`, inward unit normals
/// `n_i`, the projector `P_G = G (G^T G)^-1 G^T` onto `span(G)` (so that
/// `P_b = R^(h) P_G R^(h)T`, (2.97)), and the reference internal forces `Psi_o_bar`
/// (2.103), at unit minimum distance from the friction cones.
#[derive(Debug, Clone)]
pub struct GraspForces {
    normals: Vec<Vector3<f64>>,
    mu: f64,
    gamma: f64,
    /// projector onto span(G), body frame, 3h x 3h
    p_g: DMatrix<f64>,
    /// Psi_o_bar (2.103), body frame
    psi_ref: DVector<f64>,
    /// closed-loop (2.107) state, body frame, in ker(G^T)
    psi_phi: DVector<f64>,
    body: DVector<f64>,
    tmp: DVector<f64>,
    f_m: DVector<f64>,
    f_o: DVector<f64>,
    phi: DVector<f64>,
}

fn rotate_blocks(r: &Matrix3<f64>, from: &DVector<f64>, to: &mut DVector<f64>, transpose: bool) {
    for i in 0..from.len() / 3 {
        let v = Vector3::new(from[3 * i], from[3 * i + 1], from[3 * i + 2]);
        let w = if transpose { r.tr_mul(&v) } else { r * v };
        to[3 * i] = w.x;
        to[3 * i + 1] = w.y;
        to[3 * i + 2] = w.z;
    }
}

fn block(v: &DVector<f64>, i: usize) -> Vector3<f64> {
    Vector3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2])
}

/// `G = [I_3, -[sigma_i x]]_i` (2.6)-(2.7), body frame, 3h x 6.
pub fn grasp_jacobian(sigma: &[Vector3<f64>]) -> DMatrix<f64> {
    let mut g = DMatrix::zeros(3 * sigma.len(), 6);
    for (i, s) in sigma.iter().enumerate() {
        g.fixed_view_mut::<3, 3>(3 * i, 0)
            .copy_from(&Matrix3::identity());
        g.fixed_view_mut::<3, 3>(3 * i, 3)
            .copy_from(&(-s.cross_matrix()));
    }
    g
}

impl GraspForces {
    /// Grasp with the reference internal forces of the thesis's simulation (2.5.2): the
    /// inward normals projected on the internal-force space, `Psi_o = (I - P_G) N 1`
    /// (the `lambda = 0` form of (2.99)-(2.101)), scaled by (2.102)-(2.103).
    ///
    /// `sigma`: contact points, m, body frame (h >= 3, not collinear); `normals`: inward
    /// normals, body frame; `mu`: static friction coefficient (> 0); `gamma` > 1 of (2.105).
    /// Fails if the projected normals leave a friction cone; then compute a reference by
    /// linear programming on (2.100) and use [`GraspForces::with_reference`].
    pub fn new(
        sigma: &[Vector3<f64>],
        normals: &[Vector3<f64>],
        mu: f64,
        gamma: f64,
    ) -> Result<Self, ControlError> {
        let (p_g, normals) = Self::geometry(sigma, normals, mu, gamma)?;
        let h = sigma.len();
        let mut n1 = DVector::zeros(3 * h);
        for (i, n) in normals.iter().enumerate() {
            n1.fixed_rows_mut::<3>(3 * i).copy_from(n);
        }
        let psi = &n1 - &p_g * &n1;
        Self::build(p_g, normals, mu, gamma, psi)
    }

    /// Grasp with a given internal-force reference `psi_o` (body frame, 3h), e.g. from a
    /// linear program on (2.100). Fails unless `G^T psi_o = 0` and every `psi_o,i` is
    /// strictly inside its friction cone.
    pub fn with_reference(
        sigma: &[Vector3<f64>],
        normals: &[Vector3<f64>],
        mu: f64,
        gamma: f64,
        psi_o: &DVector<f64>,
    ) -> Result<Self, ControlError> {
        let (p_g, normals) = Self::geometry(sigma, normals, mu, gamma)?;
        if psi_o.len() != 3 * sigma.len() {
            return Err(ControlError::InvalidConfig {
                field: "psi_o",
                reason: "must have 3 entries per contact",
            });
        }
        let motion = &p_g * psi_o;
        if motion.norm() > 1e-9 * psi_o.norm() {
            return Err(ControlError::InvalidConfig {
                field: "psi_o",
                reason: "not an internal force: G^T psi_o != 0",
            });
        }
        Self::build(p_g, normals, mu, gamma, psi_o.clone())
    }

    fn geometry(
        sigma: &[Vector3<f64>],
        normals: &[Vector3<f64>],
        mu: f64,
        gamma: f64,
    ) -> Result<(DMatrix<f64>, Vec<Vector3<f64>>), ControlError> {
        if sigma.len() < 3 || normals.len() != sigma.len() {
            return Err(ControlError::InvalidConfig {
                field: "contacts",
                reason: "need h >= 3 contact points, each with a normal",
            });
        }
        if !(mu.is_finite() && mu > 0.0) {
            return Err(ControlError::InvalidConfig {
                field: "mu",
                reason: "the friction coefficient must be > 0",
            });
        }
        if !(gamma.is_finite() && gamma > 1.0) {
            return Err(ControlError::InvalidConfig {
                field: "gamma",
                reason: "must be > 1 (2.105)",
            });
        }
        if sigma
            .iter()
            .chain(normals)
            .any(|v| !v.iter().all(|x| x.is_finite()))
        {
            return Err(ControlError::NonFinite {
                what: "grasp geometry",
            });
        }
        let mut unit = Vec::with_capacity(normals.len());
        for n in normals {
            let norm = n.norm();
            if norm < 1e-12 {
                return Err(ControlError::InvalidConfig {
                    field: "normals",
                    reason: "a contact normal is zero",
                });
            }
            unit.push(n / norm);
        }
        let g = grasp_jacobian(sigma);
        let gtg = g.tr_mul(&g);
        let chol = Cholesky::new(gtg).ok_or(ControlError::Singular {
            what: "G^T G (collinear contact points)",
        })?;
        let p_g = &g * chol.inverse() * g.transpose();
        Ok((p_g, unit))
    }

    fn build(
        p_g: DMatrix<f64>,
        normals: Vec<Vector3<f64>>,
        mu: f64,
        gamma: f64,
        psi: DVector<f64>,
    ) -> Result<Self, ControlError> {
        // (2.102): smallest distance from the cone surfaces
        let beta = (0..normals.len())
            .map(|i| friction_cone_margin(&block(&psi, i), &normals[i], mu))
            .fold(f64::INFINITY, f64::min);
        if beta.is_nan() || beta <= 1e-12 * psi.norm() {
            return Err(ControlError::InvalidConfig {
                field: "psi_o",
                reason: "the reference internal forces leave a friction cone (2.100)",
            });
        }
        let rows = psi.len();
        Ok(Self {
            normals,
            mu,
            gamma,
            p_g,
            psi_ref: psi / beta, // (2.103)
            psi_phi: DVector::zeros(rows),
            body: DVector::zeros(rows),
            tmp: DVector::zeros(rows),
            f_m: DVector::zeros(rows),
            f_o: DVector::zeros(rows),
            phi: DVector::zeros(rows),
        })
    }

    /// Number of contacts h.
    pub fn contacts(&self) -> usize {
        self.normals.len()
    }

    /// Reference internal forces `Psi_o_bar` (2.103), body frame, unit minimum distance from
    /// the friction cones.
    pub fn reference(&self) -> &DVector<f64> {
        &self.psi_ref
    }

    /// Friction coefficient.
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// Smallest signed distance of the contact forces `f` (base frame) from their friction
    /// cones, N (positive: all inside), for the body attitude `r`.
    pub fn min_friction_margin(&self, r: &Matrix3<f64>, f: &DVector<f64>) -> f64 {
        (0..self.contacts())
            .map(|i| friction_cone_margin(&block(f, i), &(r * self.normals[i]), self.mu))
            .fold(f64::INFINITY, f64::min)
    }

    /// Decomposition (2.96)-(2.97) of contact forces `f` (base frame) into motion forces
    /// `P_b f` in `span(J_b)` and internal forces `(I - P_b) f` in `ker(J_b^T)`, for the body
    /// attitude `r`. Returns `(F_m, F_o)`.
    pub fn decompose(
        &mut self,
        r: &Matrix3<f64>,
        f: &DVector<f64>,
    ) -> (&DVector<f64>, &DVector<f64>) {
        assert_eq!(f.len(), self.psi_ref.len(), "F must have 3h entries");
        rotate_blocks(r, f, &mut self.body, true);
        self.tmp.gemv(1.0, &self.p_g, &self.body, 0.0);
        rotate_blocks(r, &self.tmp, &mut self.f_m, false);
        self.f_o.copy_from(f);
        self.f_o -= &self.f_m;
        (&self.f_m, &self.f_o)
    }

    /// `g(F_m) = max_i |f_m,i|` (2.104), N.
    fn g_of(f_m: &DVector<f64>) -> f64 {
        (0..f_m.len() / 3)
            .map(|i| block(f_m, i).norm())
            .fold(0.0, f64::max)
    }

    /// Open-loop internal force law (2.106):
    /// `Phi = gamma g(F_m) R^(h) Psi_o_bar - (I - P_b) dF_bar`, from the contact forces
    /// `f0 = F_bar + dF_bar` that the torques (2.51) with `Phi = 0` produce (from
    /// [`ContactForces::solve`]). The resulting forces `f0 + Phi` have internal part
    /// (2.105) and stay inside every friction cone with margin `(gamma - 1) g(F_m)`.
    pub fn open_loop(&mut self, r: &Matrix3<f64>, f0: &DVector<f64>) -> &DVector<f64> {
        self.decompose(r, f0);
        let scale = self.gamma * Self::g_of(&self.f_m);
        rotate_blocks(r, &self.psi_ref, &mut self.phi, false);
        self.phi *= scale;
        self.phi -= &self.f_o;
        &self.phi
    }

    /// Forget the state of the closed-loop law (2.107).
    pub fn reset(&mut self) {
        self.psi_phi.fill(0.0);
    }

    /// One step of the closed-loop internal force law (2.107),
    /// `Phi_dot = K [gamma g(F_m) R^(h) Psi_o_bar - F_o]`, with `F_m`, `F_o` from the
    /// measured contact forces `f` (base frame) by (2.96)-(2.97); `k`: gain, 1/s; `dt`: s.
    /// Returns `Phi` (base frame) for (2.51).
    ///
    /// The integral is kept in body-frame projection and projected on `ker(G^T)` each
    /// step, so `Phi` stays in `ker(J_b^T)` as (2.51) requires while the body rotates
    /// (integrating in `<0>` as written would let it drift out); for a body that does not
    /// rotate the two are the same.
    pub fn closed_loop(
        &mut self,
        r: &Matrix3<f64>,
        f: &DVector<f64>,
        k: f64,
        dt: f64,
    ) -> &DVector<f64> {
        self.decompose(r, f);
        let scale = self.gamma * Self::g_of(&self.f_m);
        rotate_blocks(r, &self.f_o, &mut self.body, true);
        // psi += k dt (gamma g Psi_bar - R^T F_o), then keep it internal
        self.psi_phi.axpy(k * dt * scale, &self.psi_ref, 1.0);
        self.psi_phi.axpy(-k * dt, &self.body, 1.0);
        self.tmp.gemv(1.0, &self.p_g, &self.psi_phi, 0.0);
        self.psi_phi -= &self.tmp;
        rotate_blocks(r, &self.psi_phi, &mut self.phi, false);
        &self.phi
    }
}
