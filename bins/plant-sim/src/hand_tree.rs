//! The plant's hand-arm tree with the four fingers evaluated side by side.
//!
//! The 22-joint tree is an arm chain (joints 0..6) that carries four 4-joint finger chains
//! on its last body: joint `6 + 4 f + j` is level `j` of finger `f`. Three quarters of the
//! work of [`crate::fast_tree::FastTree`] are the 16 finger bodies, and at each level the
//! four fingers go through exactly the same operations with their own constants.
//! [`HandTree`] therefore keeps level `j` of all four fingers as one structure of 4-lane
//! values (`F4`, one lane per finger) and runs the base-frame spatial algebra of `FastTree`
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
//! once at construction; the same code runs in 128-bit SSE2 otherwise). The results are
//! `FastTree`'s to round-off: the tests compare M, h, poses and the potential energy.

use std::ops::{Add, AddAssign, Sub};

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use handarm_model::Tree;

use crate::PlantError;
use crate::dynamics::{Dynamics, TreeFactor};
use crate::fast_tree::{EXACT_EVERY, FastBody, Inertia0, MAX_STEP, Scratch, advance_sin_cos};
use crate::lanes::{F4, LANES, wide_lanes_available};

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

/// One 3-vector per finger.
#[derive(Debug, Clone, Copy, Default)]
struct V4 {
    x: F4,
    y: F4,
    z: F4,
}

impl V4 {
    #[inline(always)]
    fn splat(v: &Vector3<f64>) -> Self {
        V4 {
            x: F4::splat(v.x),
            y: F4::splat(v.y),
            z: F4::splat(v.z),
        }
    }
    fn from_lanes(v: [Vector3<f64>; LANES]) -> Self {
        V4 {
            x: F4::from_fn(|l| v[l].x),
            y: F4::from_fn(|l| v[l].y),
            z: F4::from_fn(|l| v[l].z),
        }
    }
    #[inline(always)]
    fn lane(&self, l: usize) -> Vector3<f64> {
        Vector3::new(self.x.0[l], self.y.0[l], self.z.0[l])
    }
    #[inline(always)]
    fn sum(&self) -> Vector3<f64> {
        Vector3::new(self.x.sum(), self.y.sum(), self.z.sum())
    }
    #[inline(always)]
    fn scale(&self, k: F4) -> V4 {
        V4 {
            x: self.x * k,
            y: self.y * k,
            z: self.z * k,
        }
    }
    #[inline(always)]
    fn dot(&self, o: &V4) -> F4 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    fn cross(&self, o: &V4) -> V4 {
        V4 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
}

impl Add for V4 {
    type Output = V4;
    #[inline(always)]
    fn add(self, o: V4) -> V4 {
        V4 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}

impl Sub for V4 {
    type Output = V4;
    #[inline(always)]
    fn sub(self, o: V4) -> V4 {
        V4 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}

impl AddAssign for V4 {
    #[inline(always)]
    fn add_assign(&mut self, o: V4) {
        *self = *self + o;
    }
}

/// One 3x3 matrix per finger, rows of lanes.
#[derive(Debug, Clone, Copy, Default)]
struct M4([[F4; 3]; 3]);

impl M4 {
    fn splat(m: &Matrix3<f64>) -> Self {
        let mut r = M4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = F4::splat(m[(i, j)]);
            }
        }
        r
    }
    fn from_lanes(m: [Matrix3<f64>; LANES]) -> Self {
        let mut r = M4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = F4::from_fn(|l| m[l][(i, j)]);
            }
        }
        r
    }
    fn lane(&self, l: usize) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.0[r][c].0[l])
    }
    #[inline(always)]
    fn sum(&self) -> Matrix3<f64> {
        let mut r = Matrix3::zeros();
        for i in 0..3 {
            for j in 0..3 {
                r[(i, j)] = self.0[i][j].sum();
            }
        }
        r
    }
    #[inline(always)]
    fn mul_v(&self, v: &V4) -> V4 {
        let m = &self.0;
        V4 {
            x: m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            y: m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            z: m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        }
    }
    #[inline(always)]
    fn mul(&self, o: &M4) -> M4 {
        let (a, b) = (&self.0, &o.0);
        let mut r = M4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
            }
        }
        r
    }
    /// `self + a k + b l` (the Rodrigues form of a joint rotation)
    #[inline(always)]
    fn add_scaled2(&self, a: &M4, k: F4, b: &M4, l: F4) -> M4 {
        let mut r = M4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = self.0[i][j] + a.0[i][j] * k + b.0[i][j] * l;
            }
        }
        r
    }
}

impl Add for M4 {
    type Output = M4;
    #[inline(always)]
    fn add(self, o: M4) -> M4 {
        let mut r = self;
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = r.0[i][j] + o.0[i][j];
            }
        }
        r
    }
}

/// One spatial inertia about the base origin per finger (see `fast_tree::Inertia0`).
#[derive(Debug, Clone, Copy, Default)]
struct I4 {
    m: F4,
    h: V4,
    i0: M4,
}

impl I4 {
    /// Momentum `(I0 w + h x v, m v - h x w)` of the motions `(w, v)`.
    #[inline(always)]
    fn apply(&self, w: &V4, v: &V4) -> (V4, V4) {
        (
            self.i0.mul_v(w) + self.h.cross(v),
            v.scale(self.m) - self.h.cross(w),
        )
    }
    #[inline(always)]
    fn add(&self, o: &I4) -> I4 {
        I4 {
            m: self.m + o.m,
            h: self.h + o.h,
            i0: self.i0 + o.i0,
        }
    }
    /// The four fingers' inertias as one (all about the base origin: a plain sum).
    #[inline(always)]
    fn sum(&self) -> Inertia0 {
        Inertia0 {
            m: self.m.sum(),
            h: self.h.sum(),
            i0: self.i0.sum(),
        }
    }
}

/// Constants of one finger level, lanes = fingers (see `fast_tree::FastBody`).
#[derive(Debug, Clone, Copy)]
struct Level {
    r0: M4,
    r0k: M4,
    r0k2: M4,
    p0: V4,
    axis: V4,
    mass: F4,
    com: V4,
    inertia: M4,
}

/// Scratch values of one finger level, base frame.
#[derive(Debug, Clone, Copy, Default)]
struct LevelScratch {
    sn: F4,
    cs: F4,
    rot: M4,
    o: V4,
    s: V4,
    so: V4,
    body: I4,
    composite: I4,
    vw: V4,
    vv: V4,
    aw: V4,
    av: V4,
    fn_: V4,
    ff: V4,
}

/// `advance_sin_cos` on four lanes.
#[inline(always)]
fn advance_sin_cos4(sn: F4, cs: F4, d: F4) -> (F4, F4) {
    let c = |x: f64| F4::splat(x);
    let d2 = d * d;
    let sd = d + d * d2 * (c(-1.0 / 6.0) + d2 * (c(1.0 / 120.0) + d2 * c(-1.0 / 5040.0)));
    let cd = c(1.0)
        + d2 * (c(-0.5) + d2 * (c(1.0 / 24.0) + d2 * (c(-1.0 / 720.0) + d2 * c(1.0 / 40320.0))));
    (sn * cd + cs * sd, cs * cd - sn * sd)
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
    /// the factorization's storage (see [`HandFactor`])
    factor: HandFactor,
}

/// `M = L^T L` of the hand-arm tree (Featherstone's branch-induced sparse factorization,
/// as `dynamics::TreeFactor`, in the same packed row order), the finger rows in lanes.
/// Eliminating a finger row updates its finger's rows above it and the arm rows; the four
/// fingers' arm updates are summed over the lanes, then the arm block is factored in
/// scalars.
#[derive(Debug, Clone, Copy, Default)]
struct HandFactor {
    /// finger rows by level: `[L_kk, L_k,level j-1, ..., L_k,level 0, L_k,arm 5, ..., L_k,arm 0]`
    fingers: [[F4; ROW]; LEVELS],
    /// arm rows: `[L_ii, L_i,i-1, ..., L_i,0]`
    arm: [[f64; ARM]; ARM],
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
                r0: M4::from_lanes(std::array::from_fn(|f| b[f].r0)),
                r0k: M4::from_lanes(std::array::from_fn(|f| b[f].r0k)),
                r0k2: M4::from_lanes(std::array::from_fn(|f| b[f].r0k2)),
                p0: V4::from_lanes(std::array::from_fn(|f| b[f].p0)),
                axis: V4::from_lanes(std::array::from_fn(|f| b[f].axis)),
                mass: F4::from_fn(|f| b[f].mass),
                com: V4::from_lanes(std::array::from_fn(|f| b[f].com)),
                inertia: M4::from_lanes(std::array::from_fn(|f| b[f].inertia)),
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
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is only set when the CPU has AVX2 and FMA
            unsafe { self.poses_wide(q) };
            return;
        }
        self.poses_lanes(q);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn poses_wide(&mut self, q: &DVector<f64>) {
        self.poses_lanes(q);
    }

    #[inline(always)]
    fn poses_lanes(&mut self, q: &DVector<f64>) {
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
        let (wrist_rot, wrist_o) = (M4::splat(&wrist.rot), V4::splat(&wrist.o));
        for j in 0..LEVELS {
            let qj = F4::from_fn(|f| q[idx(f, j)]);
            let (done, rest) = self.ls.split_at_mut(j);
            let (prot, po) = match done.last() {
                Some(p) => (&p.rot, &p.o),
                None => (&wrist_rot, &wrist_o),
            };
            let ls = &mut rest[0];
            let (sn, cs) = if incremental {
                let dq = qj - F4::from_fn(|f| qc[idx(f, j)]);
                advance_sin_cos4(ls.sn, ls.cs, dq)
            } else {
                let (mut sn, mut cs) = (F4::default(), F4::default());
                for f in 0..LANES {
                    (sn.0[f], cs.0[f]) = qj.0[f].sin_cos();
                }
                (sn, cs)
            };
            let lv = &self.levels[j];
            let local = lv
                .r0
                .add_scaled2(&lv.r0k, sn, &lv.r0k2, F4::splat(1.0) - cs);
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
                    let d = if r == k { cc } else { F4::splat(0.0) };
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

    /// CRBA: poses, then `M` (see [`HandTree::crba_lanes`]), each row `k` in the packed
    /// order of [`TreeFactor::row_mut`] (`[M_kk, M_k,parent, ...]`) to `put(k, row)`.
    fn crba(&mut self, q: &DVector<f64>, put: &mut dyn FnMut(usize, &[f64])) {
        self.poses(q);
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is only set when the CPU has AVX2 and FMA
            unsafe { self.crba_wide() };
        } else {
            self.crba_lanes();
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.crba_lanes();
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

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn crba_wide(&mut self) {
        self.crba_lanes();
    }

    /// `M` by CRBA at the cached poses into the rows of `self.factor` (not yet factored):
    /// composites leaves first (the fingers summed into the wrist), then
    /// `M_ij = S_j . (I^c_i S_i)` for each joint and its ancestors.
    #[inline(always)]
    fn crba_lanes(&mut self) {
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
        let mut arm_axes = [(V4::default(), V4::default()); ARM];
        for (a, s) in arm_axes.iter_mut().zip(&self.arm_s) {
            *a = (V4::splat(&s.s), V4::splat(&s.so));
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

    fn bias_dispatch(&mut self, qd: &DVector<f64>, gravity: &Vector3<f64>, h: &mut DVector<f64>) {
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is only set when the CPU has AVX2 and FMA
            unsafe { self.bias_wide(qd, gravity, h) };
            return;
        }
        self.bias_lanes(qd, gravity, h);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn bias_wide(&mut self, qd: &DVector<f64>, gravity: &Vector3<f64>, h: &mut DVector<f64>) {
        self.bias_lanes(qd, gravity, h);
    }

    /// RNEA with `qdd = 0`: arm outwards, fingers outwards from the wrist, then the forces
    /// back in (the fingers' summed into the wrist).
    #[inline(always)]
    fn bias_lanes(&mut self, qd: &DVector<f64>, gravity: &Vector3<f64>, h: &mut DVector<f64>) {
        let z = Vector3::zeros();
        // gravity as an upward acceleration of the base
        let mut parent = (z, z, z, -gravity);
        for i in 0..ARM {
            let s = &mut self.arm_s[i];
            s.rnea_forward(parent, qd[i]);
            parent = (s.vw, s.vv, s.aw, s.av);
        }
        let (mut pw, mut pv, mut paw, mut pav) = (
            V4::splat(&parent.0),
            V4::splat(&parent.1),
            V4::splat(&parent.2),
            V4::splat(&parent.3),
        );
        for j in 0..LEVELS {
            let qdj = F4::from_fn(|f| qd[idx(f, j)]);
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

impl HandTree {
    /// Factorizes the packed `m` of a [`TreeFactor`] (left as it is) into `self.factor`.
    fn factor_dispatch(&mut self, m: &TreeFactor) -> Result<(), PlantError> {
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is only set when the CPU has AVX2 and FMA
            return unsafe { self.factor_wide(m) };
        }
        self.factor_lanes(m)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn factor_wide(&mut self, m: &TreeFactor) -> Result<(), PlantError> {
        self.factor_lanes(m)
    }

    /// Solves `M x = b` in place with the last factorization.
    fn solve_dispatch(&self, b: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is only set when the CPU has AVX2 and FMA
            return unsafe { self.solve_wide(b) };
        }
        self.solve_lanes(b)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn solve_wide(&self, b: &mut [f64]) {
        self.solve_lanes(b)
    }

    /// `M(q) + diag(extra)` by CRBA and factorized, without a packed copy in between.
    fn assemble_factor_dispatch(
        &mut self,
        q: &DVector<f64>,
        extra: &[f64],
    ) -> Result<(), PlantError> {
        self.poses(q);
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` is only set when the CPU has AVX2 and FMA
            return unsafe { self.assemble_factor_wide(extra) };
        }
        self.assemble_factor_lanes(extra)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn assemble_factor_wide(&mut self, extra: &[f64]) -> Result<(), PlantError> {
        self.assemble_factor_lanes(extra)
    }

    #[inline(always)]
    fn assemble_factor_lanes(&mut self, extra: &[f64]) -> Result<(), PlantError> {
        self.crba_lanes();
        let hf = &mut self.factor;
        for i in 0..ARM {
            hf.arm[i][0] += extra[i];
        }
        for j in 0..LEVELS {
            hf.fingers[j][0] = hf.fingers[j][0] + F4::from_fn(|f| extra[idx(f, j)]);
        }
        self.factor_in_place_lanes()
    }

    #[inline(always)]
    fn factor_lanes(&mut self, m: &TreeFactor) -> Result<(), PlantError> {
        let hf = &mut self.factor;
        for j in 0..LEVELS {
            for f in 0..LANES {
                for (t, v) in m.row(idx(f, j)).iter().enumerate() {
                    hf.fingers[j][t].0[f] = *v;
                }
            }
        }
        for i in 0..ARM {
            hf.arm[i][..=i].copy_from_slice(m.row(i));
        }
        self.factor_in_place_lanes()
    }

    /// Factorizes `self.factor` in place.
    #[inline(always)]
    fn factor_in_place_lanes(&mut self) -> Result<(), PlantError> {
        let hf = &mut self.factor;
        // finger rows, tip level first; their updates of the arm rows summed in `delta`
        // (one function per level: constant trip counts, unrolled, no bounds checks)
        let mut delta = [[F4::default(); ARM]; ARM];
        eliminate::<3>(hf, &mut delta)?;
        eliminate::<2>(hf, &mut delta)?;
        eliminate::<1>(hf, &mut delta)?;
        eliminate::<0>(hf, &mut delta)?;
        for i in 0..ARM {
            for u in 0..=i {
                hf.arm[i][u] -= delta[i][u].sum();
            }
        }
        for k in (0..ARM).rev() {
            let piv = hf.arm[k][0];
            if piv.is_nan() || piv <= 0.0 {
                return Err(PlantError::NotPositiveDefinite {
                    joint: k,
                    pivot: piv,
                });
            }
            let d = piv.sqrt();
            let mut r = hf.arm[k];
            r[0] = d;
            for x in &mut r[1..=k] {
                *x /= d;
            }
            hf.arm[k] = r;
            for t in 1..=k {
                let row = &mut hf.arm[k - t];
                for u in 0..=k - t {
                    row[u] -= r[t] * r[t + u];
                }
            }
        }
        Ok(())
    }

    #[inline(always)]
    fn solve_lanes(&self, b: &mut [f64]) {
        let hf = &self.factor;
        // L^T y = b, from the leaves up
        let mut bf = [F4::default(); LEVELS];
        for (j, x) in bf.iter_mut().enumerate() {
            *x = F4::from_fn(|f| b[idx(f, j)]);
        }
        let mut ba = [0.0; ARM];
        ba.copy_from_slice(&b[..ARM]);
        let mut acc = [F4::default(); ARM];
        forward::<3>(hf, &mut bf, &mut acc);
        forward::<2>(hf, &mut bf, &mut acc);
        forward::<1>(hf, &mut bf, &mut acc);
        forward::<0>(hf, &mut bf, &mut acc);
        for a in 0..ARM {
            ba[a] -= acc[a].sum();
        }
        for i in (0..ARM).rev() {
            let r = &hf.arm[i];
            ba[i] /= r[0];
            for t in 1..=i {
                ba[i - t] -= r[t] * ba[i];
            }
        }
        // L x = y, from the root down
        for i in 0..ARM {
            let r = &hf.arm[i];
            let mut x = ba[i];
            for t in 1..=i {
                x -= r[t] * ba[i - t];
            }
            ba[i] = x / r[0];
        }
        back::<0>(hf, &mut bf, &ba);
        back::<1>(hf, &mut bf, &ba);
        back::<2>(hf, &mut bf, &ba);
        back::<3>(hf, &mut bf, &ba);
        b[..ARM].copy_from_slice(&ba);
        for (j, x) in bf.iter().enumerate() {
            for f in 0..LANES {
                b[idx(f, j)] = x.0[f];
            }
        }
    }
}

/// Eliminates finger level `J` (all four fingers): `L_kk = sqrt(M_kk)`, the row divided by
/// it, then its outer product subtracted from the rows of its ancestors (the finger's
/// levels below in place, the arm's into `delta`).
#[inline(always)]
fn eliminate<const J: usize>(
    hf: &mut HandFactor,
    delta: &mut [[F4; ARM]; ARM],
) -> Result<(), PlantError> {
    let len = J + 1 + ARM;
    let (below, rest) = hf.fingers.split_at_mut(J);
    let r = &mut rest[0];
    let piv = r[0];
    for f in 0..LANES {
        if piv.0[f].is_nan() || piv.0[f] <= 0.0 {
            return Err(PlantError::NotPositiveDefinite {
                joint: idx(f, J),
                pivot: piv.0[f],
            });
        }
    }
    let d = F4::from_fn(|f| piv.0[f].sqrt());
    let inv = F4::splat(1.0) / d;
    r[0] = d;
    for t in 1..len {
        r[t] = r[t] * inv;
    }
    let r = &*r;
    for t in 1..=J {
        let row = &mut below[J - t];
        for u in 0..len - t {
            row[u] = row[u] - r[t] * r[t + u];
        }
    }
    for t in J + 1..len {
        let row = &mut delta[ARM - 1 - (t - J - 1)];
        for u in 0..len - t {
            row[u] = row[u] + r[t] * r[t + u];
        }
    }
    Ok(())
}

/// `L^T y = b` at finger level `J`: `y_k = b_k / L_kk`, then `b_j -= L_kj y_k` for its
/// ancestors (the arm's summed into `acc`).
#[inline(always)]
fn forward<const J: usize>(hf: &HandFactor, bf: &mut [F4; LEVELS], acc: &mut [F4; ARM]) {
    let r = &hf.fingers[J];
    let bj = bf[J] / r[0];
    bf[J] = bj;
    for t in 1..=J {
        bf[J - t] = bf[J - t] - r[t] * bj;
    }
    for u in 0..ARM {
        acc[ARM - 1 - u] = acc[ARM - 1 - u] + r[J + 1 + u] * bj;
    }
}

/// `L x = y` at finger level `J`, its ancestors (the arm's `ba`) already solved.
#[inline(always)]
fn back<const J: usize>(hf: &HandFactor, bf: &mut [F4; LEVELS], ba: &[f64; ARM]) {
    let r = &hf.fingers[J];
    let mut x = bf[J];
    for t in 1..=J {
        x = x - r[t] * bf[J - t];
    }
    for u in 0..ARM {
        x = x - r[J + 1 + u] * F4::splat(ba[ARM - 1 - u]);
    }
    bf[J] = x / r[0];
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
        self.assemble_factor_dispatch(q, extra)
    }

    fn solve(&self, _m: &TreeFactor, b: &mut [f64]) {
        self.solve_dispatch(b);
    }

    fn potential_energy(&mut self, q: &DVector<f64>, gravity: &Vector3<f64>) -> f64 {
        self.poses(q);
        let arm: f64 = self.arm_s.iter().map(|s| gravity.dot(&s.body.h)).sum();
        let g = V4::splat(gravity);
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
