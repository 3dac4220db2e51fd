//! The plant's hand-arm tree with the four fingers evaluated side by side.
//!
//! The 22-joint tree is an arm chain (joints 0..6) that carries four 4-joint finger chains
//! on its last body: joint `6 + 4 f + j` is level `j` of finger `f`. Three quarters of the
//! work of [`crate::fast_tree::FastTree`] are the 16 finger bodies, and at each level the
//! four fingers go through exactly the same operations with their own constants.
//! [`HandTree`] therefore keeps level `j` of all four fingers as one structure of 4-lane
//! values (`F64x4`, one lane per finger) and runs the base-frame spatial algebra of `FastTree`
//! on it, the arm in scalars:
//! * poses: `R_i = R_p R0_i Rot(axis_i, q_i)` (Rodrigues), Plücker axes `S_i = (s_i, o_i x s_i)`
//!   and link inertias about the base origin;
//! * the mass matrix `A_r(q)` of (2.14) by CRBA, `M_ij = S_j . (I^c_i S_i)`, the fingers'
//!   composites summed over the lanes into the wrist;
//! * the bias `B_r(q, qd) qd + C_r(q)` of (2.14) by RNEA with `qdd = 0`, the fingers' forces
//!   summed over the lanes into the wrist; its body velocities give the fingertip
//!   velocities of (2.114), (2.116) ([`HandTree::velocity`]);
//! * `M + dt D = L^T L` (Featherstone's sparse factorization of `dynamics::TreeFactor`) and
//!   its solve, finger rows in lanes, written by the CRBA straight into the factor's
//!   storage ([`Dynamics::assemble_factor`]).
//!
//! On x86-64 CPUs with AVX2 the lane arithmetic is compiled for 256-bit registers (detected
//! once at construction; the same code runs in 128-bit SSE2 otherwise; each lane method is
//! written once, `lanes::lane_dispatch`). The results are `FastTree`'s to round-off: the
//! tests compare M, h, poses and the potential energy.
//!
//! The lane types (`F64x4`, `Vec3x4`, `Mat3x4`, `Inertia0x4`) are the crate's `lanes`; the
//! factorization and its solve are `factor`.

mod factor;

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use handarm_model::Tree;

use self::factor::HandFactor;
use crate::PlantError;
use crate::dynamics::{Dynamics, TreeFactor};
use crate::fast_tree::{EXACT_EVERY, FastBody, MAX_STEP, Scratch, advance_sin_cos};
use crate::lanes::{
    F64x4, Inertia0x4, LANES, Mat3x4, Vec3x4, advance_sin_cos4, lane_dispatch, wide_lanes_available,
};

/// Joints of the arm chain.
const ARM: usize = 6;
/// Joints of each finger chain.
const LEVELS: usize = 4;

/// Longest packed row of `M`: a fingertip joint, its 3 finger ancestors and the arm.
const ROW: usize = LEVELS + ARM;

/// Index of level `j` of finger `f` in the tree.
const fn idx(f: usize, j: usize) -> usize {
    ARM + LEVELS * f + j
}

/// Parent of joint `i` in the hand-arm tree: the joint below in the arm chain or the
/// finger, the arm's last joint for a finger's first.
const fn parent(i: usize) -> Option<usize> {
    match finger_level(i) {
        _ if i == 0 => None,
        Some((_, 0)) => Some(ARM - 1),
        _ => Some(i - 1),
    }
}

/// `(f, j)` of joint `i` if it is a finger's (the inverse of [`idx`]), `None` for the arm.
const fn finger_level(i: usize) -> Option<(usize, usize)> {
    if i < ARM {
        None
    } else {
        Some(((i - ARM) / LEVELS, (i - ARM) % LEVELS))
    }
}

/// Constants of one finger level, lanes = fingers (see `fast_tree::FastBody`).
#[derive(Debug, Clone, Copy)]
struct Level {
    r0: Mat3x4,
    r0k: Mat3x4,
    r0k2: Mat3x4,
    p0: Vec3x4,
    axis: Vec3x4,
    mass: F64x4,
    com: Vec3x4,
    inertia: Mat3x4,
}

/// Scratch values of one finger level, base frame.
#[derive(Debug, Clone, Copy, Default)]
struct LevelScratch {
    sn: F64x4,
    cs: F64x4,
    rot: Mat3x4,
    o: Vec3x4,
    s: Vec3x4,
    so: Vec3x4,
    body: Inertia0x4,
    composite: Inertia0x4,
    vw: Vec3x4,
    vv: Vec3x4,
    aw: Vec3x4,
    av: Vec3x4,
    fn_: Vec3x4,
    ff: Vec3x4,
}

/// Mass matrix and bias of the hand-arm tree, fingers in lanes (see the module docs).
#[derive(Debug, Clone)]
pub struct HandTree {
    arm: Vec<FastBody>,
    arm_s: [Scratch; ARM],
    levels: [Level; LEVELS],
    ls: [LevelScratch; LEVELS],
    /// configuration the poses belong to
    q_cached: DVector<f64>,
    valid: bool,
    /// pose updates since `sin q`, `cos q` were last evaluated exactly
    since_exact: u32,
    /// lane arithmetic in 256-bit registers (the CPU has AVX2 and FMA)
    wide: bool,
    /// the factorization's storage (see `factor::HandFactor`)
    factor: HandFactor,
}

impl HandTree {
    /// The plant's tree: an arm chain of 6 joints, then 4 finger chains of 4 joints each on
    /// the arm's last body. Any other shape is a [`PlantError::Model`].
    pub fn new(tree: &Tree) -> Result<Self, PlantError> {
        let bodies = tree.bodies();
        let parent_ok = |i: usize| bodies[i].parent == parent(i);
        if bodies.len() != ARM + LANES * LEVELS || !(0..bodies.len()).all(parent_ok) {
            return Err(PlantError::Model {
                what: format!(
                    "tree of {} joints with parents {:?}: the plant needs an arm chain of \
                     {ARM} joints carrying {LANES} finger chains of {LEVELS} joints",
                    bodies.len(),
                    bodies.iter().map(|b| b.parent).collect::<Vec<_>>()
                ),
            });
        }
        let arm: Vec<FastBody> = bodies[..ARM].iter().map(FastBody::from_model).collect();
        let levels = std::array::from_fn(|j| {
            let b: [FastBody; LANES] =
                std::array::from_fn(|f| FastBody::from_model(&bodies[idx(f, j)]));
            Level {
                r0: Mat3x4::from_lanes(std::array::from_fn(|f| b[f].r0)),
                r0k: Mat3x4::from_lanes(std::array::from_fn(|f| b[f].r0k)),
                r0k2: Mat3x4::from_lanes(std::array::from_fn(|f| b[f].r0k2)),
                p0: Vec3x4::from_lanes(std::array::from_fn(|f| b[f].p0)),
                axis: Vec3x4::from_lanes(std::array::from_fn(|f| b[f].axis)),
                mass: F64x4::from_fn(|f| b[f].mass),
                com: Vec3x4::from_lanes(std::array::from_fn(|f| b[f].com)),
                inertia: Mat3x4::from_lanes(std::array::from_fn(|f| b[f].inertia)),
            }
        });
        Ok(Self {
            arm,
            arm_s: [Scratch::zero(); ARM],
            levels,
            ls: [LevelScratch::default(); LEVELS],
            q_cached: DVector::zeros(ARM + LANES * LEVELS),
            valid: false,
            since_exact: 0,
            wide: wide_lanes_available(),
            factor: HandFactor::default(),
        })
    }

    /// Uses the 256-bit lane code if `wide` and the CPU has it (the default), the 128-bit
    /// one otherwise (for the tests and benches that compare the two).
    pub fn set_wide(&mut self, wide: bool) {
        self.wide = wide && wide_lanes_available();
    }

    /// True when the 256-bit lane code runs.
    pub fn is_wide(&self) -> bool {
        self.wide
    }

    /// Pose of body `i` (rotation, origin) in the base frame at the last [`HandTree::update`].
    pub fn frame(&self, i: usize) -> (Matrix3<f64>, Vector3<f64>) {
        match finger_level(i) {
            None => (self.arm_s[i].rot, self.arm_s[i].o),
            Some((f, j)) => (self.ls[j].rot.lane(f), self.ls[j].o.lane(f)),
        }
    }

    /// Joint axis `i` in the base frame (direction, a point on it) at the last update.
    pub fn axis(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        match finger_level(i) {
            None => (self.arm_s[i].s, self.arm_s[i].o),
            Some((f, j)) => (self.ls[j].s.lane(f), self.ls[j].o.lane(f)),
        }
    }

    /// Spatial velocity of body `i` (angular, linear of the body point at the base origin),
    /// base frame, from the last bias evaluation ([`Dynamics::bias`]'s `qd`): the velocity of
    /// a point `p` of the body is `v + w x p`.
    pub fn velocity(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        match finger_level(i) {
            None => (self.arm_s[i].vw, self.arm_s[i].vv),
            Some((f, j)) => (self.ls[j].vw.lane(f), self.ls[j].vv.lane(f)),
        }
    }

    /// Poses, Plücker axes and base-frame link inertias at `q` (cached: a second call with
    /// the same `q` does nothing).
    pub fn update(&mut self, q: &DVector<f64>) {
        self.poses(q);
    }

    fn poses(&mut self, q: &DVector<f64>) {
        if self.valid && self.q_cached.as_slice() == q.as_slice() {
            return;
        }
        self.poses_dispatch(q);
    }

    lane_dispatch! {
        /// Poses, Plücker axes and base-frame link inertias at `q`, not cached (see `poses`).
        fn poses_dispatch / poses_wide / poses_lanes(&mut self, q: &DVector<f64>) {
            let (q, qc) = (q.as_slice(), self.q_cached.as_slice());
            let mut incremental = self.valid && self.since_exact < EXACT_EVERY;
            for i in 0..q.len() {
                incremental &= (q[i] - qc[i]).abs() <= MAX_STEP;
            }
            self.since_exact = if incremental { self.since_exact + 1 } else { 0 };
            for i in 0..ARM {
                let (sn, cs) = if incremental {
                    let sc = &self.arm_s[i];
                    advance_sin_cos(sc.sn, sc.cs, q[i] - qc[i])
                } else {
                    q[i].sin_cos()
                };
                let (head, tail) = self.arm_s.split_at_mut(i);
                let parent = head.last().map(|p| (&p.rot, &p.o));
                self.arm[i].pose(sn, cs, parent, &mut tail[0]);
            }
            let wrist = &self.arm_s[ARM - 1];
            let (wrist_rot, wrist_o) = (Mat3x4::splat(&wrist.rot), Vec3x4::splat(&wrist.o));
            for j in 0..LEVELS {
                let qj = F64x4::from_fn(|f| q[idx(f, j)]);
                let (done, rest) = self.ls.split_at_mut(j);
                let (prot, po) = match done.last() {
                    Some(p) => (&p.rot, &p.o),
                    None => (&wrist_rot, &wrist_o),
                };
                let ls = &mut rest[0];
                let (sn, cs) = if incremental {
                    let dq = qj - F64x4::from_fn(|f| qc[idx(f, j)]);
                    advance_sin_cos4(ls.sn, ls.cs, dq)
                } else {
                    let (mut sn, mut cs) = (F64x4::default(), F64x4::default());
                    for f in 0..LANES {
                        (sn.0[f], cs.0[f]) = qj.0[f].sin_cos();
                    }
                    (sn, cs)
                };
                let lv = &self.levels[j];
                let local = lv
                    .r0
                    .add_scaled2(&lv.r0k, sn, &lv.r0k2, F64x4::splat(1.0) - cs);
                ls.rot = prot.mul(&local);
                ls.o = *po + prot.mul_v(&lv.p0);
                ls.s = ls.rot.mul_v(&lv.axis);
                ls.so = ls.o.cross(&ls.s);
                let c = ls.o + ls.rot.mul_v(&lv.com);
                let ri = ls.rot.mul(&lv.inertia);
                // parallel axis: I0 = R I R^T + m (|c|^2 1 - c c^T)
                let cc = c.dot(&c);
                let cv = [c.x, c.y, c.z];
                for r in 0..3 {
                    for k in 0..3 {
                        let rirt = ri.0[r][0] * ls.rot.0[k][0]
                            + ri.0[r][1] * ls.rot.0[k][1]
                            + ri.0[r][2] * ls.rot.0[k][2];
                        let d = if r == k { cc } else { F64x4::splat(0.0) };
                        ls.body.i0.0[r][k] = rirt + lv.mass * (d - cv[r] * cv[k]);
                    }
                }
                ls.body.m = lv.mass;
                ls.body.h = c.scale(lv.mass);
                ls.sn = sn;
                ls.cs = cs;
            }
            self.q_cached.copy_from_slice(q);
            self.valid = true;
        }
    }

    /// CRBA: poses, then `M` (see `HandTree::crba_dispatch`), each row `k` in the packed
    /// order of [`TreeFactor::row_mut`] (`[M_kk, M_k,parent, ...]`) to `put(k, row)`.
    fn crba(&mut self, q: &DVector<f64>, put: &mut dyn FnMut(usize, &[f64])) {
        self.poses(q);
        self.crba_dispatch();
        let hf = &self.factor;
        for i in 0..ARM {
            put(i, &hf.arm[i][..=i]);
        }
        let mut row = [0.0; ROW];
        for j in 0..LEVELS {
            let len = j + 1 + ARM;
            for fi in 0..LANES {
                for (x, v) in row[..len].iter_mut().zip(&hf.fingers[j][..len]) {
                    *x = v.0[fi];
                }
                put(idx(fi, j), &row[..len]);
            }
        }
    }

    lane_dispatch! {
        /// `M` by CRBA at the cached poses into the rows of `self.factor` (not yet factored):
        /// composites leaves first (the fingers summed into the wrist), then
        /// `M_ij = S_j . (I^c_i S_i)` for each joint and its ancestors.
        fn crba_dispatch / crba_wide / crba_lanes(&mut self) {
            // composites: finger levels from the tip down, then the arm from the wrist down
            self.ls[LEVELS - 1].composite = self.ls[LEVELS - 1].body;
            for j in (0..LEVELS - 1).rev() {
                self.ls[j].composite = self.ls[j].body.add(&self.ls[j + 1].composite);
            }
            let fingers = self.ls[0].composite.sum();
            for i in (0..ARM).rev() {
                let mut c = self.arm_s[i].body;
                if i == ARM - 1 {
                    c.add(&fingers);
                } else {
                    c.add(&self.arm_s[i + 1].composite);
                }
                self.arm_s[i].composite = c;
            }
            // arm rows: ancestors are the arm joints below
            for i in 0..ARM {
                let si = &self.arm_s[i];
                let (nn, f) = si.composite.apply(&si.s, &si.so);
                for (t, x) in self.factor.arm[i][..=i].iter_mut().enumerate() {
                    let sj = &self.arm_s[i - t];
                    *x = sj.s.dot(&nn) + sj.so.dot(&f);
                }
            }
            // finger rows: the finger's levels below, then the whole arm
            let mut arm_axes = [(Vec3x4::default(), Vec3x4::default()); ARM];
            for (a, s) in arm_axes.iter_mut().zip(&self.arm_s) {
                *a = (Vec3x4::splat(&s.s), Vec3x4::splat(&s.so));
            }
            for j in 0..LEVELS {
                let vals = &mut self.factor.fingers[j];
                let lj = &self.ls[j];
                let (nn, f) = lj.composite.apply(&lj.s, &lj.so);
                for t in 0..=j {
                    let lt = &self.ls[j - t];
                    vals[t] = lt.s.dot(&nn) + lt.so.dot(&f);
                }
                for (t, (s, so)) in arm_axes.iter().rev().enumerate() {
                    vals[j + 1 + t] = s.dot(&nn) + so.dot(&f);
                }
            }
        }
    }

    lane_dispatch! {
        /// RNEA with `qdd = 0`: arm outwards, fingers outwards from the wrist, then the forces
        /// back in (the fingers' summed into the wrist).
        fn bias_dispatch / bias_wide / bias_lanes(
            &mut self,
            qd: &DVector<f64>,
            gravity: &Vector3<f64>,
            h: &mut DVector<f64>,
        ) {
            let z = Vector3::zeros();
            // gravity as an upward acceleration of the base
            let mut parent = (z, z, z, -gravity);
            for i in 0..ARM {
                let s = &mut self.arm_s[i];
                s.rnea_forward(parent, qd[i]);
                parent = (s.vw, s.vv, s.aw, s.av);
            }
            let (mut pw, mut pv, mut paw, mut pav) = (
                Vec3x4::splat(&parent.0),
                Vec3x4::splat(&parent.1),
                Vec3x4::splat(&parent.2),
                Vec3x4::splat(&parent.3),
            );
            for j in 0..LEVELS {
                let qdj = F64x4::from_fn(|f| qd[idx(f, j)]);
                let l = &mut self.ls[j];
                let (jw, jv) = (l.s.scale(qdj), l.so.scale(qdj));
                let (vw, vv) = (pw + jw, pv + jv);
                // A = A_p + V x (S qd)
                let aw = paw + vw.cross(&jw);
                let av = pav + vw.cross(&jv) + vv.cross(&jw);
                let (an, af) = l.body.apply(&aw, &av);
                let (ln, lf) = l.body.apply(&vw, &vv);
                // f = I A + V x* (I V)
                l.fn_ = an + vw.cross(&ln) + vv.cross(&lf);
                l.ff = af + vw.cross(&lf);
                (l.vw, l.vv, l.aw, l.av) = (vw, vv, aw, av);
                (pw, pv, paw, pav) = (vw, vv, aw, av);
            }
            for j in (0..LEVELS).rev() {
                let l = &self.ls[j];
                let hj = l.s.dot(&l.fn_) + l.so.dot(&l.ff);
                let (fnn, ff) = (l.fn_, l.ff);
                for f in 0..LANES {
                    h[idx(f, j)] = hj.0[f];
                }
                if j > 0 {
                    self.ls[j - 1].fn_ += fnn;
                    self.ls[j - 1].ff += ff;
                } else {
                    self.arm_s[ARM - 1].fn_ += fnn.sum();
                    self.arm_s[ARM - 1].ff += ff.sum();
                }
            }
            for i in (0..ARM).rev() {
                let s = &self.arm_s[i];
                h[i] = s.s.dot(&s.fn_) + s.so.dot(&s.ff);
                if i > 0 {
                    let (fnn, ff) = (s.fn_, s.ff);
                    self.arm_s[i - 1].fn_ += fnn;
                    self.arm_s[i - 1].ff += ff;
                }
            }
        }
    }
}

impl Dynamics for HandTree {
    fn dof(&self) -> usize {
        ARM + LANES * LEVELS
    }

    fn parents(&self) -> Vec<Option<usize>> {
        (0..self.dof()).map(parent).collect()
    }

    fn mass_matrix(&mut self, q: &DVector<f64>, m: &mut DMatrix<f64>) {
        let parents = self.parents();
        m.fill(0.0);
        self.crba(q, &mut |k, row| {
            m[(k, k)] = row[0];
            let mut j = k;
            for &v in &row[1..] {
                j = parents[j].expect("a packed row walks up to the root");
                m[(k, j)] = v;
                m[(j, k)] = v;
            }
        });
    }

    fn mass_matrix_packed(&mut self, q: &DVector<f64>, m: &mut TreeFactor) {
        self.crba(q, &mut |k, row| m.row_mut(k).copy_from_slice(row));
    }

    fn bias(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        gravity: &Vector3<f64>,
        h: &mut DVector<f64>,
    ) {
        self.poses(q);
        self.bias_dispatch(qd, gravity, h);
    }

    fn factor(&mut self, m: &mut TreeFactor) -> Result<(), PlantError> {
        self.factor_dispatch(m)
    }

    fn assemble_factor(
        &mut self,
        q: &DVector<f64>,
        extra: &[f64],
        _m: &mut TreeFactor,
    ) -> Result<(), PlantError> {
        self.poses(q);
        self.assemble_factor_dispatch(extra)
    }

    fn solve(&self, _m: &TreeFactor, b: &mut [f64]) {
        self.solve_dispatch(b);
    }

    fn potential_energy(&mut self, q: &DVector<f64>, gravity: &Vector3<f64>) -> f64 {
        self.poses(q);
        let arm: f64 = self.arm_s.iter().map(|s| gravity.dot(&s.body.h)).sum();
        let g = Vec3x4::splat(gravity);
        let fingers: f64 = self.ls.iter().map(|l| g.dot(&l.body.h).sum()).sum();
        -(arm + fingers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fast_tree::FastTree;
    use crate::noise::SplitMix64;

    fn trees() -> (FastTree, Vec<HandTree>) {
        let model = handarm_model::HandArm::load_shipped().expect("shipped model");
        let fast = FastTree::new(&model.dynamics);
        let mut narrow = HandTree::new(&model.dynamics).expect("hand-arm shape");
        narrow.set_wide(false);
        let mut wide = narrow.clone();
        wide.set_wide(true);
        (fast, vec![narrow, wide])
    }

    #[test]
    fn agrees_with_fast_tree_in_both_lane_widths() {
        let (mut fast, hands) = trees();
        let n = fast.dof();
        let g = Vector3::new(0.3, -0.2, -9.81);
        for mut hand in hands {
            let mut rng = SplitMix64::new(7);
            let mut q = DVector::from_fn(n, |_, _| 4.0 * rng.next_f64() - 2.0);
            for step in 0..300 {
                // mostly small steps (the incremental sin/cos path), now and then a jump
                let d = if step % 50 == 0 { 1.0 } else { 2e-3 };
                q.iter_mut()
                    .for_each(|x| *x += d * (2.0 * rng.next_f64() - 1.0));
                let qd = DVector::from_fn(n, |_, _| 6.0 * rng.next_f64() - 3.0);
                let (mut m1, mut m2) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
                fast.mass_matrix(&q, &mut m1);
                hand.mass_matrix(&q, &mut m2);
                let dm = (&m1 - &m2).amax();
                assert!(
                    dm < 1e-12 * m1.amax(),
                    "M differs by {dm} (wide {})",
                    hand.wide
                );
                let (mut h1, mut h2) = (DVector::zeros(n), DVector::zeros(n));
                fast.bias(&q, &qd, &g, &mut h1);
                hand.bias(&q, &qd, &g, &mut h2);
                let dh = (&h1 - &h2).amax();
                assert!(
                    dh < 1e-11 * h1.amax(),
                    "h differs by {dh} (wide {})",
                    hand.wide
                );
                for i in 0..n {
                    let (a, b) = (fast.frame(i), hand.frame(i));
                    assert!((a.0 - b.0).amax() < 1e-13 && (a.1 - b.1).amax() < 1e-13);
                    let (a, b) = (fast.axis(i), hand.axis(i));
                    assert!((a.0 - b.0).amax() < 1e-13 && (a.1 - b.1).amax() < 1e-13);
                }
                let (e1, e2) = (fast.potential_energy(&q, &g), hand.potential_energy(&q, &g));
                assert!((e1 - e2).abs() < 1e-12 * (1.0 + e1.abs()), "{e1} vs {e2}");
            }
        }
    }

    #[test]
    fn packed_rows_are_the_dense_matrix() {
        let (_, mut hands) = trees();
        let hand = &mut hands[0];
        let n = hand.dof();
        let q = DVector::from_fn(n, |i, _| 0.1 * i as f64 - 1.0);
        let mut dense = DMatrix::zeros(n, n);
        hand.mass_matrix(&q, &mut dense);
        let mut packed = TreeFactor::new(&hand.parents());
        hand.mass_matrix_packed(&q, &mut packed);
        let mut from_dense = TreeFactor::new(&hand.parents());
        from_dense.load(&dense);
        for k in 0..n {
            assert_eq!(packed.row_mut(k), from_dense.row_mut(k), "row {k}");
        }
    }

    #[test]
    fn factor_and_solve_agree_with_the_tree_factor_in_both_lane_widths() {
        let (_, hands) = trees();
        let mut rng = SplitMix64::new(9);
        for mut hand in hands {
            let n = hand.dof();
            for round in 0..50 {
                let q = DVector::from_fn(n, |_, _| 4.0 * rng.next_f64() - 2.0);
                let mut packed = TreeFactor::new(&hand.parents());
                hand.mass_matrix_packed(&q, &mut packed);
                // the implicit friction terms make the diagonal heavier, sometimes a lot
                let extra: Vec<f64> = (0..n)
                    .map(|_| if round % 2 == 0 { 0.0 } else { rng.next_f64() })
                    .collect();
                for k in 0..n {
                    packed.row_mut(k)[0] += extra[k];
                }
                let b: Vec<f64> = (0..n).map(|_| 2.0 * rng.next_f64() - 1.0).collect();
                let mut reference = packed.clone();
                let mut x1 = b.clone();
                reference.factor_in_place().expect("spd");
                reference.solve(&mut x1);
                let mut x2 = b.clone();
                hand.factor(&mut packed).expect("spd");
                hand.solve(&packed, &mut x2);
                // the plant's path: CRBA straight into the factor's storage
                let mut x3 = b.clone();
                let mut unused = TreeFactor::new(&hand.parents());
                hand.assemble_factor(&q, &extra, &mut unused).expect("spd");
                hand.solve(&unused, &mut x3);
                let scale = x1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for i in 0..n {
                    for x in [x2[i], x3[i]] {
                        assert!(
                            (x1[i] - x).abs() < 1e-9 * scale,
                            "x[{i}] {} vs {x} (wide {})",
                            x1[i],
                            hand.wide
                        );
                    }
                }
            }
            // a finger pivot that is not positive names its joint
            let q = DVector::zeros(n);
            let mut packed = TreeFactor::new(&hand.parents());
            hand.mass_matrix_packed(&q, &mut packed);
            packed.row_mut(idx(2, 1))[0] = -1.0;
            let err = hand.factor(&mut packed).expect_err("not positive definite");
            assert!(
                matches!(err, PlantError::NotPositiveDefinite { joint, .. } if joint == idx(2, 1)),
                "{err}"
            );
        }
    }

    #[test]
    fn the_wide_lanes_run_where_the_cpu_has_them() {
        let (_, hands) = trees();
        assert!(!hands[0].is_wide());
        assert_eq!(hands[1].is_wide(), wide_lanes_available());
    }

    #[test]
    fn another_tree_shape_is_a_model_error() {
        let model = handarm_model::HandArm::load_shipped().expect("shipped model");
        let arm_only = Tree::new(model.dynamics.bodies()[..6].to_vec());
        let err = HandTree::new(&arm_only).expect_err("six joints are not the hand-arm tree");
        assert!(err.to_string().contains("finger chains"), "{err}");
        // the right count, but finger 2 hangs on finger 1's tip
        let mut bodies = model.dynamics.bodies().to_vec();
        bodies[idx(2, 0)].parent = Some(idx(1, 3));
        let err = HandTree::new(&Tree::new(bodies)).expect_err("a chained finger");
        assert!(err.to_string().contains("22 joints"), "{err}");
    }
}
