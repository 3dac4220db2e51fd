//! Joint-space multibody dynamics of the robot tree, (2.14):
//! `A_r(q) qdd + B_r(q, qd) qd + C_r(q) = m - J_r^T F`,
//! written here as `M(q) qdd + h(q, qd) = tau`.
//!
//! Each step the mass matrix `M` (CRBA) and the bias `h = B_r qd + C_r` (RNEA with qdd = 0)
//! come from a [`Dynamics`] implementation (`hand_tree::HandTree` in the plant, which also
//! brings its own factorization; `fast_tree::FastTree` for any revolute tree;
//! `plant::TreeDynamics` for the model's own `Tree`; small closed-form systems in tests).
//! A step is split in two: [`JointSpace::prepare`] needs the state alone (so a lockstep
//! master can run it while the controllers compute), [`JointSpace::integrate`] adds the
//! applied torques, solves and integrates. `M` is factorized by the branch-induced sparse
//! `L^T L` factorization of Featherstone ("Efficient factorization of the joint-space inertia
//! matrix for branched kinematic trees", IJRR 2005): for a tree, `M[i][j] != 0` only if
//! one joint is an ancestor of the other, so the factor has no fill-in and the 22-DOF
//! hand-arm tree (an arm chain carrying four 4-joint finger chains) costs a fraction of a
//! dense Cholesky ([`TreeFactor`], packed rows). All storage is allocated once in
//! [`JointSpace::new`].
//!
//! ## Integrator
//! Semi-implicit (symplectic) Euler: `qd' = qd + dt qdd(q, qd)`, then `q' = q + dt qd'`.
//! It is first order but symplectic for separable systems, so with no damping the energy
//! error oscillates, bounded, instead of drifting like explicit Euler; it needs one
//! dynamics evaluation per step (RK4 would need four, and the budget is a few us a step).
//! The dissipative parts are *linearly implicit*: joint viscous friction, the slope of the
//! regularized Coulomb friction (steep: `c / v` is large for light phalanges) and the stop
//! damping enter as `(M + dt D) dqd = dt (tau - h)`, unconditionally stable in them and
//! diagonal, so the tree sparsity is kept. Conservative forces (tendons, stop springs,
//! contacts) stay explicit so that the scheme stays symplectic: their stability bound
//! `w dt < 2` is checked against the shipped numbers in the tests (all below 0.5).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::PlantError;

/// A joint-space rigid multibody model: the mass matrix and the bias forces.
pub trait Dynamics {
    /// number of joints
    fn dof(&self) -> usize;
    /// parent of each joint in the tree, `None` for a joint on the fixed base; a parent
    /// always has a smaller index than its child
    fn parents(&self) -> Vec<Option<usize>>;
    /// joint-space inertia matrix `M(q)` (full, symmetric), into `m` (dof x dof)
    fn mass_matrix(&mut self, q: &DVector<f64>, m: &mut DMatrix<f64>);
    /// `M(q)` straight into the packed rows of a [`TreeFactor`] (see
    /// [`TreeFactor::row_mut`]); by default through [`Dynamics::mass_matrix`] and a dense
    /// scratch matrix kept in the factor.
    fn mass_matrix_packed(&mut self, q: &DVector<f64>, m: &mut TreeFactor) {
        let mut dense = std::mem::replace(&mut m.dense, DMatrix::zeros(0, 0));
        self.mass_matrix(q, &mut dense);
        m.load(&dense);
        m.dense = dense;
    }
    /// bias forces `h(q, qd) = C(q, qd) qd + g(q)` (RNEA with qdd = 0), gravity in the
    /// base frame of the tree, into `h` (dof)
    fn bias(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        gravity: &Vector3<f64>,
        h: &mut DVector<f64>,
    );
    /// gravitational potential energy, J (for energy checks)
    fn potential_energy(&mut self, q: &DVector<f64>, gravity: &Vector3<f64>) -> f64;
    /// Factorizes the packed symmetric positive definite `m` (the mass matrix with the
    /// implicit terms) for [`Dynamics::solve`]. By default [`TreeFactor::factor_in_place`].
    fn factor(&mut self, m: &mut TreeFactor) -> Result<(), PlantError> {
        m.factor_in_place()
    }
    /// `M(q) + diag(extra)` (the mass matrix with the implicit terms), factorized for
    /// [`Dynamics::solve`]; `m` is the storage to use, if the implementation has none of
    /// its own. By default [`Dynamics::mass_matrix_packed`], the diagonal, then
    /// [`Dynamics::factor`].
    fn assemble_factor(
        &mut self,
        q: &DVector<f64>,
        extra: &[f64],
        m: &mut TreeFactor,
    ) -> Result<(), PlantError> {
        self.mass_matrix_packed(q, m);
        for (i, e) in extra.iter().enumerate() {
            m.row_mut(i)[0] += e;
        }
        self.factor(m)
    }
    /// Solves `m x = b` in place (`b` becomes `x`) with the last [`Dynamics::factor`] or
    /// [`Dynamics::assemble_factor`]. By default [`TreeFactor::solve`].
    fn solve(&self, m: &TreeFactor, b: &mut [f64]) {
        m.solve(b);
    }
}

/// The smooth sign `s(x) = x / sqrt(1 + x^2)` of the regularized Coulomb friction and its
/// slope `(1 + x^2)^(-3/2)` (cheaper than `tanh`, same shape: odd, saturating, slope 1 at 0).
pub fn smooth_sign(x: f64) -> (f64, f64) {
    let r = 1.0 / (1.0 + x * x).sqrt();
    (x * r, r * r * r)
}

/// Per-joint friction and limit stops.
#[derive(Debug, Clone, PartialEq)]
pub struct JointParams {
    /// viscous friction, N m s/rad
    pub viscous: f64,
    /// Coulomb friction level, N m
    pub coulomb: f64,
    /// Coulomb regularization velocity, rad/s: `tau = -c s(qd / v)` with the smooth sign
    /// `s(x) = x / sqrt(1 + x^2)`
    pub coulomb_velocity: f64,
    /// lower and upper limit, rad
    pub limits: (f64, f64),
    /// stop stiffness beyond a limit, N m/rad
    pub stop_stiffness: f64,
    /// stop damping beyond a limit, N m s/rad
    pub stop_damping: f64,
}

impl JointParams {
    /// A frictionless, unlimited joint.
    pub fn free() -> Self {
        Self {
            viscous: 0.0,
            coulomb: 0.0,
            coulomb_velocity: 1.0,
            limits: (f64::NEG_INFINITY, f64::INFINITY),
            stop_stiffness: 0.0,
            stop_damping: 0.0,
        }
    }

    /// Friction plus stop torque at (q, qd), and its damping `-d tau/d qd` (for the
    /// linearly implicit step). The stop *spring* stays explicit (symplectic, so a resolved
    /// bounce conserves energy). What it must resolve is `w = sqrt(k (M^-1)_jj)`, the joint's
    /// effective inertia with every other joint free, not `M_jj`: it is stable while
    /// `w dt < 2` and accurate for `w dt` of a few tenths. The shipped arm stops are far below
    /// that in ordinary postures, but at the wrist singularity (joints 4 and 6 aligned) with
    /// free fingers, joint 6's effective inertia falls by more than ten times and its stop
    /// reaches `w dt` of about 0.7 at 10 kHz: such an impact is not resolved (docs/DESIGN.md,
    /// *Known gaps*).
    fn passive(&self, q: f64, qd: f64) -> (f64, f64) {
        let inv_v = 1.0 / self.coulomb_velocity;
        let (sg, slope) = smooth_sign(qd * inv_v);
        let mut tau = -self.viscous * qd - self.coulomb * sg;
        let mut d = self.viscous + self.coulomb * inv_v * slope;
        let pen = if q < self.limits.0 {
            q - self.limits.0
        } else if q > self.limits.1 {
            q - self.limits.1
        } else {
            0.0
        };
        if pen != 0.0 {
            tau -= self.stop_stiffness * pen;
            // the damper only brakes motion into the stop, it never pulls the joint back in
            if qd * pen > 0.0 {
                tau -= self.stop_damping * qd;
                d += self.stop_damping;
            }
        }
        (tau, d)
    }

    /// Elastic energy stored in the stops, J.
    pub fn stop_energy(&self, q: f64) -> f64 {
        let pen = if q < self.limits.0 {
            q - self.limits.0
        } else if q > self.limits.1 {
            q - self.limits.1
        } else {
            0.0
        };
        0.5 * self.stop_stiffness * pen * pen
    }
}

/// Sparse `L^T L` factorization of a tree-structured SPD matrix (Featherstone 2005),
/// stored packed: row `k` of `L` holds only its diagonal and its entries at the ancestors
/// of joint `k`, contiguously, in the order parent, grandparent, ... . Because the
/// ancestors of an ancestor `i` of `k` are a suffix of `k`'s list, every update of the
/// factorization is a contiguous slice operation.
#[derive(Debug, Clone)]
pub struct TreeFactor {
    /// start of each packed row in `vals`
    start: Vec<usize>,
    /// ancestors of each joint, nearest first, concatenated (row k: `anc[start[k] - k..]`)
    anc: Vec<usize>,
    /// packed rows: `[L_kk, L_k,anc_0, L_k,anc_1, ...]` (or of `M` before factoring)
    vals: Vec<f64>,
    /// dense scratch for [`Dynamics::mass_matrix_packed`]'s default
    dense: DMatrix<f64>,
    /// update schedule of the factorization: for row k, `pairs[pair_start[k]..pair_start[k+1]]`
    /// are `(start of row i, offset of L_ki in row k)` for each ancestor i of k
    pairs: Vec<(u32, u32)>,
    pair_start: Vec<usize>,
}

impl TreeFactor {
    /// Storage for a tree with these parents (a parent index is smaller than its child's).
    pub fn new(parents: &[Option<usize>]) -> Self {
        let mut start = Vec::with_capacity(parents.len() + 1);
        let mut anc = Vec::new();
        let mut len = 0;
        for k in 0..parents.len() {
            start.push(len);
            let mut j = parents[k];
            let mut d = 0;
            while let Some(jj) = j {
                anc.push(jj);
                d += 1;
                j = parents[jj];
            }
            len += 1 + d;
        }
        start.push(len);
        let n = parents.len();
        let mut pairs = Vec::new();
        let mut pair_start = Vec::with_capacity(n + 1);
        for k in 0..n {
            pair_start.push(pairs.len());
            let a0 = start[k] - k;
            for t in 0..(start[k + 1] - start[k] - 1) {
                pairs.push((start[anc[a0 + t]] as u32, (1 + t) as u32));
            }
        }
        pair_start.push(pairs.len());
        Self {
            start,
            anc,
            vals: vec![0.0; len],
            dense: DMatrix::zeros(n, n),
            pairs,
            pair_start,
        }
    }

    /// Packed row `k` of the matrix: `[M_kk, M_k,parent(k), M_k,parent(parent(k)), ...]`,
    /// nearest ancestor first (the order of walking up the tree).
    pub fn row_mut(&mut self, k: usize) -> &mut [f64] {
        let (a, b) = (self.start[k], self.start[k + 1]);
        &mut self.vals[a..b]
    }

    /// Packed row `k` (see [`TreeFactor::row_mut`]).
    pub fn row(&self, k: usize) -> &[f64] {
        &self.vals[self.start[k]..self.start[k + 1]]
    }

    fn row_len(&self, k: usize) -> usize {
        self.start[k + 1] - self.start[k]
    }

    fn ancestors(&self, k: usize) -> &[usize] {
        // row k has 1 + d_k values and d_k ancestors; the ancestor lists are concatenated
        let a0 = self.start[k] - k;
        &self.anc[a0..a0 + self.row_len(k) - 1]
    }

    /// Copies the tree pattern of the symmetric `m` (lower triangle) into the packed rows.
    pub fn load(&mut self, m: &DMatrix<f64>) {
        let n = self.start.len() - 1;
        for k in 0..n {
            let s0 = self.start[k];
            self.vals[s0] = m[(k, k)];
            let a0 = s0 - k;
            for t in 0..self.row_len(k) - 1 {
                self.vals[s0 + 1 + t] = m[(k, self.anc[a0 + t])];
            }
        }
    }

    /// Copies the tree pattern of the symmetric `m` and factorizes it.
    pub fn factor(&mut self, m: &DMatrix<f64>) -> Result<(), PlantError> {
        self.load(m);
        self.factor_in_place()
    }

    /// Factorizes the packed matrix in place (`M = L^T L`).
    pub fn factor_in_place(&mut self) -> Result<(), PlantError> {
        let n = self.start.len() - 1;
        for k in (0..n).rev() {
            let s0 = self.start[k];
            let len = self.row_len(k);
            let (before, row_k) = self.vals.split_at_mut(s0);
            let row_k = &mut row_k[..len];
            let pivot = row_k[0];
            if pivot.is_nan() || pivot <= 0.0 {
                return Err(PlantError::NotPositiveDefinite { joint: k, pivot });
            }
            let d = pivot.sqrt();
            row_k[0] = d;
            let inv = 1.0 / d;
            for v in &mut row_k[1..] {
                *v *= inv;
            }
            for &(si, off) in &self.pairs[self.pair_start[k]..self.pair_start[k + 1]] {
                // row i = [L_ii, L_i,anc(i)...] lines up with row_k[off..]
                let src = &row_k[off as usize..];
                let lki = src[0];
                let si = si as usize;
                let row_i = &mut before[si..si + src.len()];
                for (x, y) in row_i.iter_mut().zip(src) {
                    *x -= lki * y;
                }
            }
        }
        Ok(())
    }

    /// Solves `L^T L x = b` in place (`b` becomes `x`) with the last factor.
    pub fn solve(&self, b: &mut [f64]) {
        let n = self.start.len() - 1;
        // L^T y = b (upper triangular, from the leaves up)
        for i in (0..n).rev() {
            let row = &self.vals[self.start[i]..self.start[i + 1]];
            b[i] /= row[0];
            let bi = b[i];
            for (&j, l) in self.ancestors(i).iter().zip(&row[1..]) {
                b[j] -= l * bi;
            }
        }
        // L x = y (lower triangular, from the root down)
        for i in 0..n {
            let row = &self.vals[self.start[i]..self.start[i + 1]];
            let mut acc = b[i];
            for (&j, l) in self.ancestors(i).iter().zip(&row[1..]) {
                acc -= l * b[j];
            }
            b[i] = acc / row[0];
        }
    }
}

/// State and preallocated storage of the joint-space integrator.
#[derive(Debug, Clone)]
pub struct JointSpace {
    /// joint angles, rad
    pub q: DVector<f64>,
    /// joint velocities, rad/s
    pub qd: DVector<f64>,
    /// per-joint friction and stops
    pub joints: Vec<JointParams>,
    /// parent array of the tree
    pub parents: Vec<Option<usize>>,
    /// mass matrix (with the implicit terms added), packed, then its factor
    factor: TreeFactor,
    /// bias forces, then the right-hand side, then the velocity increment
    pub(crate) rhs: DVector<f64>,
    /// last passive (friction + stop) torques, N m
    pub passive: Vec<f64>,
    /// their implicit part on the diagonal, `dt d`, N m s/rad
    implicit: Vec<f64>,
}

impl JointSpace {
    /// Allocates everything for a model with `dyn_.dof()` joints.
    pub fn new<D: Dynamics + ?Sized>(dyn_: &D, q0: &[f64], joints: Vec<JointParams>) -> Self {
        let n = dyn_.dof();
        assert_eq!(q0.len(), n, "q0 length");
        assert_eq!(joints.len(), n, "joint params length");
        let parents = dyn_.parents();
        let factor = TreeFactor::new(&parents);
        assert!(
            parents
                .iter()
                .enumerate()
                .all(|(i, p)| p.is_none_or(|p| p < i)),
            "parent order"
        );
        Self {
            q: DVector::from_column_slice(q0),
            qd: DVector::zeros(n),
            joints,
            parents,
            factor,
            rhs: DVector::zeros(n),
            passive: vec![0.0; n],
            implicit: vec![0.0; n],
        }
    }

    /// First half of a step, from the state alone: `M` plus the implicit passive terms
    /// factorized, and the right-hand side `passive - h` (the applied torques come in
    /// [`JointSpace::integrate`]). It can run while the inputs of the step are not known yet.
    pub fn prepare<D: Dynamics + ?Sized>(
        &mut self,
        dyn_: &mut D,
        gravity: &Vector3<f64>,
        dt: f64,
    ) -> Result<(), PlantError> {
        for i in 0..self.q.len() {
            let (tp, d) = self.joints[i].passive(self.q[i], self.qd[i]);
            self.passive[i] = tp;
            self.implicit[i] = dt * d;
        }
        dyn_.assemble_factor(&self.q, &self.implicit, &mut self.factor)?;
        dyn_.bias(&self.q, &self.qd, gravity, &mut self.rhs);
        for i in 0..self.q.len() {
            self.rhs[i] = self.passive[i] - self.rhs[i];
        }
        Ok(())
    }

    /// Second half of a step: with `tau` (every applied joint torque, N m) solve
    /// `(M + dt D) dqd = dt (tau + passive - h)` for the velocity increment, then
    /// semi-implicit Euler. Call after [`JointSpace::prepare`] at the same state.
    pub fn integrate<D: Dynamics + ?Sized>(&mut self, dyn_: &D, tau: &[f64], dt: f64) {
        for i in 0..self.q.len() {
            self.rhs[i] += tau[i];
        }
        dyn_.solve(&self.factor, self.rhs.as_mut_slice());
        for i in 0..self.q.len() {
            self.qd[i] += dt * self.rhs[i];
            self.q[i] += dt * self.qd[i];
        }
    }

    /// Kinetic energy `1/2 qd^T M qd` (allocates a mass matrix: for tests and diagnostics).
    pub fn kinetic_energy<D: Dynamics + ?Sized>(&self, dyn_: &mut D) -> f64 {
        let n = self.q.len();
        let mut m = DMatrix::zeros(n, n);
        dyn_.mass_matrix(&self.q, &mut m);
        0.5 * self.qd.dot(&(&m * &self.qd))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A planar double pendulum (point masses on massless rods) in the x-z plane, joint
    /// axes along y, gravity along world -z: closed-form M and h.
    #[derive(Debug, Clone)]
    pub(crate) struct Pendulum2 {
        pub(crate) m: [f64; 2],
        pub(crate) l: [f64; 2],
    }

    impl Dynamics for Pendulum2 {
        fn dof(&self) -> usize {
            2
        }
        fn parents(&self) -> Vec<Option<usize>> {
            vec![None, Some(0)]
        }
        fn mass_matrix(&mut self, q: &DVector<f64>, m: &mut DMatrix<f64>) {
            let ([m1, m2], [l1, l2]) = (self.m, self.l);
            let c2 = q[1].cos();
            m[(0, 0)] = (m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2.0 * m2 * l1 * l2 * c2;
            m[(0, 1)] = m2 * l2 * l2 + m2 * l1 * l2 * c2;
            m[(1, 0)] = m[(0, 1)];
            m[(1, 1)] = m2 * l2 * l2;
        }
        fn bias(
            &mut self,
            q: &DVector<f64>,
            qd: &DVector<f64>,
            g: &Vector3<f64>,
            h: &mut DVector<f64>,
        ) {
            let ([m1, m2], [l1, l2]) = (self.m, self.l);
            let s2 = q[1].sin();
            let gz = -g.z;
            // angles from the downward vertical
            h[0] = -m2 * l1 * l2 * s2 * (2.0 * qd[0] * qd[1] + qd[1] * qd[1])
                + (m1 + m2) * gz * l1 * q[0].sin()
                + m2 * gz * l2 * (q[0] + q[1]).sin();
            h[1] = m2 * l1 * l2 * s2 * qd[0] * qd[0] + m2 * gz * l2 * (q[0] + q[1]).sin();
        }
        fn potential_energy(&mut self, q: &DVector<f64>, g: &Vector3<f64>) -> f64 {
            let ([m1, m2], [l1, l2]) = (self.m, self.l);
            let z1 = -l1 * q[0].cos();
            let z2 = z1 - l2 * (q[0] + q[1]).cos();
            -g.z * (m1 * z1 + m2 * z2)
        }
    }

    #[test]
    fn double_pendulum_energy_is_conserved() {
        let mut p = Pendulum2 {
            m: [1.0, 0.5],
            l: [0.3, 0.2],
        };
        let g = Vector3::new(0.0, 0.0, -9.81);
        let mut js = JointSpace::new(&p, &[1.0, -0.5], vec![JointParams::free(); 2]);
        let dt = 1e-4;
        let e0 = js.kinetic_energy(&mut p) + p.potential_energy(&js.q, &g);
        let scale = p.potential_energy(
            &DVector::from_column_slice(&[std::f64::consts::PI, 0.0]),
            &g,
        ) - p.potential_energy(&DVector::zeros(2), &g);
        let mut worst: f64 = 0.0;
        for k in 0..100_000 {
            js.prepare(&mut p, &g, dt).expect("spd");
            js.integrate(&p, &[0.0, 0.0], dt);
            if k % 100 == 0 {
                let e = js.kinetic_energy(&mut p) + p.potential_energy(&js.q, &g);
                worst = worst.max((e - e0).abs());
            }
        }
        // chaotic motion for 10 s: energy error relative to the energy scale of the swing
        assert!(worst / scale < 1e-3, "energy error {worst} of {scale}");
    }

    #[test]
    fn viscous_friction_dissipates_and_stops_hold() {
        let mut p = Pendulum2 {
            m: [1.0, 0.5],
            l: [0.3, 0.2],
        };
        let g = Vector3::new(0.0, 0.0, -9.81);
        let jp = JointParams {
            viscous: 0.3,
            coulomb: 0.01,
            coulomb_velocity: 0.01,
            limits: (-0.1, 0.5),
            stop_stiffness: 500.0,
            stop_damping: 2.0,
        };
        let mut js = JointSpace::new(&p, &[0.4, 0.0], vec![jp; 2]);
        let dt = 1e-4;
        let mut min_q = f64::INFINITY;
        for _ in 0..100_000 {
            js.prepare(&mut p, &g, dt).expect("spd");
            js.integrate(&p, &[0.0, 0.0], dt);
            min_q = min_q.min(js.q[0]);
        }
        // it swung, was damped, and the stop kept it near its limit
        assert!(min_q < -0.1, "did not reach the stop: {min_q}");
        assert!(min_q > -0.1 - 0.02, "stop did not hold: {min_q}");
        assert!(
            js.qd.iter().all(|v| v.abs() < 1e-2),
            "not damped: {:?}",
            js.qd
        );
    }

    /// A random tree (parent of i uniformly among 0..i or none) and a random SPD matrix
    /// with its sparsity pattern.
    fn tree_and_matrix(seed: u64, n: usize) -> (Vec<Option<usize>>, DMatrix<f64>) {
        let mut s = crate::noise::SplitMix64::new(seed);
        let parents: Vec<Option<usize>> = (0..n)
            .map(|i| {
                if i == 0 || s.next_f64() < 0.2 {
                    None
                } else {
                    Some((s.next_u64() % i as u64) as usize)
                }
            })
            .collect();
        // L lower with the tree pattern, M = L^T L
        let mut l = DMatrix::zeros(n, n);
        for i in 0..n {
            l[(i, i)] = 0.5 + s.next_f64();
            let mut j = parents[i];
            while let Some(jj) = j {
                l[(i, jj)] = s.next_f64() - 0.5;
                j = parents[jj];
            }
        }
        (parents, l.transpose() * l)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]
        #[test]
        fn tree_factor_solves_like_dense_cholesky(seed in any::<u64>(), n in 1usize..23) {
            let (parents, m) = tree_and_matrix(seed, n);
            let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
            let mut f = TreeFactor::new(&parents);
            f.factor(&m).expect("spd");
            let mut x = b.clone();
            f.solve(&mut x);
            let dense = m.clone().cholesky().expect("spd").solve(&nalgebra::DVector::from_column_slice(&b));
            for i in 0..n {
                prop_assert!((x[i] - dense[i]).abs() < 1e-8 * (1.0 + dense[i].abs()), "{} vs {}", x[i], dense[i]);
            }
        }
    }
}
