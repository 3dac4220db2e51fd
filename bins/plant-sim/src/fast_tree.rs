//! The model's rigid-body tree, evaluated fast enough for a 10 kHz plant.
//!
//! [`FastTree`] takes the bodies of `handarm_model::Tree` (parents, joint origins, axes,
//! link mass properties) and evaluates the same two quantities as `Tree::mass_matrix`
//! (CRBA) and `Tree::rnea` with `qdd = 0` (the bias of (2.14)), but with everything in the
//! tree's base frame: one pose pass per configuration (shared by both calls) gives each
//! joint axis as a Plücker line `S_i = (s_i, o_i x s_i)` and each link's inertia about the
//! base origin, so that
//! * CRBA needs no frame changes: composite inertias are sums, and
//!   `M_ij = S_j . (I^c_i S_i)` costs 11 flops per ancestor pair;
//! * RNEA is the spatial recursion `V_i = V_p + S_i qd_i`, `A_i = A_p + V_i x S_i qd_i`
//!   (`A_0 = (0, -g)`), `f_i = I_i A_i + V_i x* I_i V_i`, `tau_i = S_i . sum f`.
//!
//! It is several times faster than the reference (see `benches/plant.rs`), which the
//! plant's step budget of a few microseconds needs; a test checks both agree to round-off.
//!
//! Conventions as in the model: body `i`'s frame is its joint frame turned by `q_i` about
//! `axis_i`; its pose in the parent frame is `origin_i * Rot(axis_i, q_i)`.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use handarm_model::Tree;

use crate::dynamics::{Dynamics, TreeFactor};

#[derive(Debug, Clone)]
pub(crate) struct FastBody {
    pub(crate) parent: Option<usize>,
    /// joint origin rotation and its products with the axis' cross matrix K:
    /// `r0 Rot(axis, q) = r0 + sin q (r0 K) + (1 - cos q) (r0 K^2)` (Rodrigues)
    pub(crate) r0: Matrix3<f64>,
    pub(crate) r0k: Matrix3<f64>,
    pub(crate) r0k2: Matrix3<f64>,
    pub(crate) p0: Vector3<f64>,
    pub(crate) axis: Vector3<f64>,
    pub(crate) mass: f64,
    pub(crate) com: Vector3<f64>,
    pub(crate) inertia: Matrix3<f64>,
}

impl FastBody {
    /// The constants of a model body.
    pub(crate) fn from_model(b: &handarm_model::Body) -> Self {
        let r0 = *b.origin.rotation.to_rotation_matrix().matrix();
        let k = handarm_model::skew(&b.axis.into_inner());
        FastBody {
            parent: b.parent,
            r0,
            r0k: r0 * k,
            r0k2: r0 * k * k,
            p0: b.origin.translation.vector,
            axis: b.axis.into_inner(),
            mass: b.inertia.mass,
            com: b.inertia.com,
            inertia: b.inertia.inertia,
        }
    }

    /// Pose of this body at `sin q`, `cos q` below its parent's pose (`None`: on the
    /// base), with its Plücker axis and base-frame inertia, into `sc`.
    pub(crate) fn pose(
        &self,
        sn: f64,
        cs: f64,
        parent: Option<(&Matrix3<f64>, &Vector3<f64>)>,
        sc: &mut Scratch,
    ) {
        let local = self.r0 + self.r0k * sn + self.r0k2 * (1.0 - cs);
        let (rot, o) = match parent {
            Some((pr, po)) => (pr * local, po + pr * self.p0),
            None => (local, self.p0),
        };
        let s = rot * self.axis;
        let c = o + rot * self.com;
        let ic = rot * self.inertia * rot.transpose();
        let i0 = ic + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * self.mass;
        sc.sn = sn;
        sc.cs = cs;
        sc.rot = rot;
        sc.o = o;
        sc.s = s;
        sc.so = o.cross(&s);
        sc.body = Inertia0 {
            m: self.mass,
            h: c * self.mass,
            i0,
        };
    }
}

/// Spatial inertia about the base origin, base axes: mass, first moment `m c`, rotational
/// inertia about the origin.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Inertia0 {
    pub(crate) m: f64,
    pub(crate) h: Vector3<f64>,
    pub(crate) i0: Matrix3<f64>,
}

impl Inertia0 {
    pub(crate) fn zero() -> Self {
        Self {
            m: 0.0,
            h: Vector3::zeros(),
            i0: Matrix3::zeros(),
        }
    }
    pub(crate) fn add(&mut self, o: &Self) {
        self.m += o.m;
        self.h += o.h;
        self.i0 += o.i0;
    }
    /// Momentum `(I0 w + h x v, m v - h x w)` of the motion `(w, v)`.
    pub(crate) fn apply(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (self.i0 * w + self.h.cross(v), self.m * v - self.h.cross(w))
    }
}

/// Per-body scratch values, base frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scratch {
    /// `sin q`, `cos q` of the cached configuration
    pub(crate) sn: f64,
    pub(crate) cs: f64,
    pub(crate) rot: Matrix3<f64>,
    pub(crate) o: Vector3<f64>,
    /// Plücker axis: direction and moment `o x s`
    pub(crate) s: Vector3<f64>,
    pub(crate) so: Vector3<f64>,
    pub(crate) body: Inertia0,
    pub(crate) composite: Inertia0,
    pub(crate) vw: Vector3<f64>,
    pub(crate) vv: Vector3<f64>,
    pub(crate) aw: Vector3<f64>,
    pub(crate) av: Vector3<f64>,
    pub(crate) fn_: Vector3<f64>,
    pub(crate) ff: Vector3<f64>,
}

impl Scratch {
    pub(crate) fn zero() -> Self {
        let z = Vector3::zeros();
        Scratch {
            sn: 0.0,
            cs: 1.0,
            rot: Matrix3::identity(),
            o: z,
            s: z,
            so: z,
            body: Inertia0::zero(),
            composite: Inertia0::zero(),
            vw: z,
            vv: z,
            aw: z,
            av: z,
            fn_: z,
            ff: z,
        }
    }

    /// One forward step of the RNEA of (2.14) with `qdd = 0`: this body's velocity and
    /// acceleration from its parent's `(vw, vv, aw, av)` and its joint rate `qd`, then the
    /// force `f = I A + V x* (I V)` it needs.
    pub(crate) fn rnea_forward(
        &mut self,
        parent: (Vector3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>),
        qd: f64,
    ) {
        let (pw, pv, paw, pav) = parent;
        let (jw, jv) = (self.s * qd, self.so * qd);
        let (vw, vv) = (pw + jw, pv + jv);
        // A = A_p + V x (S qd)
        let aw = paw + vw.cross(&jw);
        let av = pav + vw.cross(&jv) + vv.cross(&jw);
        let (an, af) = self.body.apply(&aw, &av);
        let (ln, lf) = self.body.apply(&vw, &vv);
        // f = I A + V x* (I V)
        self.fn_ = an + vw.cross(&ln) + vv.cross(&lf);
        self.ff = af + vw.cross(&lf);
        self.vw = vw;
        self.vv = vv;
        self.aw = aw;
        self.av = av;
    }
}

/// Mass matrix and bias of a revolute-joint tree in base-frame spatial algebra.
#[derive(Debug, Clone)]
pub struct FastTree {
    bodies: Vec<FastBody>,
    s: Vec<Scratch>,
    /// configuration the poses in `s` belong to
    q_cached: DVector<f64>,
    valid: bool,
    /// pose updates since `sin q`, `cos q` were last evaluated exactly
    since_exact: u32,
}

/// Pose updates between exact `sin_cos` evaluations (in between, the angle-addition step
/// of [`advance_sin_cos`] carries them; its round-off grows by ~1e-16 per update).
pub(crate) const EXACT_EVERY: u32 = 256;
/// Largest joint-angle change carried by the angle-addition step, rad.
pub(crate) const MAX_STEP: f64 = 0.05;

/// `(sin(q + d), cos(q + d))` from `(sin q, cos q)` for a small `d` (|d| <= [`MAX_STEP`]):
/// Taylor series of `sin d` to d^7 and of `cos d` to d^8 (truncation below 1e-17), then the
/// angle-addition formulas. A 10 kHz step moves a joint by milliradians, and this is a few
/// multiplications where `sin_cos` is a libm call (a fifth of the pose pass).
pub(crate) fn advance_sin_cos(sn: f64, cs: f64, d: f64) -> (f64, f64) {
    // Horner form with the factorials' reciprocals as constants (no divisions)
    const S3: f64 = -1.0 / 6.0;
    const S5: f64 = 1.0 / 120.0;
    const S7: f64 = -1.0 / 5040.0;
    const C2: f64 = -0.5;
    const C4: f64 = 1.0 / 24.0;
    const C6: f64 = -1.0 / 720.0;
    const C8: f64 = 1.0 / 40320.0;
    let d2 = d * d;
    let sd = d + d * d2 * (S3 + d2 * (S5 + d2 * S7));
    let cd = 1.0 + d2 * (C2 + d2 * (C4 + d2 * (C6 + d2 * C8)));
    (sn * cd + cs * sd, cs * cd - sn * sd)
}

impl FastTree {
    /// Takes the bodies of a model tree.
    pub fn new(tree: &Tree) -> Self {
        let bodies: Vec<FastBody> = tree.bodies().iter().map(FastBody::from_model).collect();
        let n = bodies.len();
        Self {
            bodies,
            s: vec![Scratch::zero(); n],
            q_cached: DVector::zeros(n),
            valid: false,
            since_exact: 0,
        }
    }

    /// Pose of body `i` (rotation, origin) in the base frame at the last [`FastTree::update`].
    pub fn frame(&self, i: usize) -> (Matrix3<f64>, Vector3<f64>) {
        (self.s[i].rot, self.s[i].o)
    }

    /// Joint axis `i` in the base frame (direction, a point on it) at the last update.
    pub fn axis(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        (self.s[i].s, self.s[i].o)
    }

    /// Poses, Plücker axes and base-frame link inertias at `q` (cached: a second call with
    /// the same `q` does nothing).
    pub fn update(&mut self, q: &DVector<f64>) {
        self.poses(q);
    }

    /// Poses, then the composite inertias (leaves first: plain sums in the base frame).
    fn composites(&mut self, q: &DVector<f64>) {
        self.poses(q);
        let n = self.bodies.len();
        for i in 0..n {
            self.s[i].composite = self.s[i].body;
        }
        for i in (0..n).rev() {
            if let Some(p) = self.bodies[i].parent {
                let c = self.s[i].composite;
                self.s[p].composite.add(&c);
            }
        }
    }

    /// The wrench (about the base origin: moment, force) that a unit acceleration of joint
    /// `i` needs from the composite body it moves; `M_ij = S_j . wrench`.
    fn unit_wrench(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let si = &self.s[i];
        si.composite.apply(&si.s, &si.so)
    }

    fn poses(&mut self, q: &DVector<f64>) {
        if self.valid && self.q_cached == *q {
            return;
        }
        let incremental = self.valid
            && self.since_exact < EXACT_EVERY
            && q.iter()
                .zip(self.q_cached.iter())
                .all(|(a, b)| (a - b).abs() <= MAX_STEP);
        self.since_exact = if incremental { self.since_exact + 1 } else { 0 };
        for i in 0..self.bodies.len() {
            let (sn, cs) = if incremental {
                let sc = &self.s[i];
                advance_sin_cos(sc.sn, sc.cs, q[i] - self.q_cached[i])
            } else {
                q[i].sin_cos()
            };
            let b = &self.bodies[i];
            match b.parent {
                Some(p) => {
                    let (head, tail) = self.s.split_at_mut(i);
                    let sp = &head[p];
                    b.pose(sn, cs, Some((&sp.rot, &sp.o)), &mut tail[0]);
                }
                None => b.pose(sn, cs, None, &mut self.s[i]),
            }
        }
        self.q_cached.copy_from(q);
        self.valid = true;
    }
}

impl Dynamics for FastTree {
    fn dof(&self) -> usize {
        self.bodies.len()
    }

    fn parents(&self) -> Vec<Option<usize>> {
        self.bodies.iter().map(|b| b.parent).collect()
    }

    fn mass_matrix(&mut self, q: &DVector<f64>, m: &mut DMatrix<f64>) {
        self.composites(q);
        m.fill(0.0);
        for i in 0..self.bodies.len() {
            let (nn, f) = self.unit_wrench(i);
            let si = &self.s[i];
            m[(i, i)] = si.s.dot(&nn) + si.so.dot(&f);
            let mut j = i;
            while let Some(p) = self.bodies[j].parent {
                j = p;
                let sj = &self.s[j];
                let mij = sj.s.dot(&nn) + sj.so.dot(&f);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
            }
        }
    }

    fn mass_matrix_packed(&mut self, q: &DVector<f64>, m: &mut TreeFactor) {
        self.composites(q);
        for i in 0..self.bodies.len() {
            let (nn, f) = self.unit_wrench(i);
            let row = m.row_mut(i);
            let si = &self.s[i];
            row[0] = si.s.dot(&nn) + si.so.dot(&f);
            // the walk up the tree visits the ancestors in the packed-row order
            let mut j = i;
            for x in &mut row[1..] {
                j = self.bodies[j].parent.unwrap_or(j);
                let sj = &self.s[j];
                *x = sj.s.dot(&nn) + sj.so.dot(&f);
            }
        }
    }

    fn bias(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        gravity: &Vector3<f64>,
        h: &mut DVector<f64>,
    ) {
        self.poses(q);
        let n = self.bodies.len();
        for i in 0..n {
            let parent = match self.bodies[i].parent {
                Some(p) => {
                    let sp = &self.s[p];
                    (sp.vw, sp.vv, sp.aw, sp.av)
                }
                // gravity as an upward acceleration of the base
                None => (
                    Vector3::zeros(),
                    Vector3::zeros(),
                    Vector3::zeros(),
                    -gravity,
                ),
            };
            self.s[i].rnea_forward(parent, qd[i]);
        }
        for i in (0..n).rev() {
            let si = &self.s[i];
            h[i] = si.s.dot(&si.fn_) + si.so.dot(&si.ff);
            if let Some(p) = self.bodies[i].parent {
                let (fnn, ff) = (si.fn_, si.ff);
                self.s[p].fn_ += fnn;
                self.s[p].ff += ff;
            }
        }
    }

    fn potential_energy(&mut self, q: &DVector<f64>, gravity: &Vector3<f64>) -> f64 {
        self.poses(q);
        -self.s.iter().map(|s| gravity.dot(&s.body.h)).sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::SplitMix64;

    #[test]
    fn angle_addition_tracks_sin_cos() {
        let mut rng = SplitMix64::new(11);
        for _ in 0..1000 {
            let q = 6.0 * rng.next_f64() - 3.0;
            let d = MAX_STEP * (2.0 * rng.next_f64() - 1.0);
            let (s, c) = advance_sin_cos(q.sin(), q.cos(), d);
            assert!((s - (q + d).sin()).abs() < 4e-16, "sin at {q} + {d}");
            assert!((c - (q + d).cos()).abs() < 4e-16, "cos at {q} + {d}");
        }
    }

    #[test]
    fn incremental_poses_stay_within_round_off_of_exact_ones() {
        let model = handarm_model::HandArm::load_shipped().expect("shipped model");
        let mut fast = FastTree::new(&model.dynamics);
        let mut exact = FastTree::new(&model.dynamics);
        let n = model.dynamics.dof();
        let mut rng = SplitMix64::new(5);
        let mut q = DVector::from_fn(n, |_, _| 2.0 * rng.next_f64() - 1.0);
        let mut worst: f64 = 0.0;
        for step in 0..3 * EXACT_EVERY {
            // small steps, as a 10 kHz integration makes (and one jump past MAX_STEP)
            let jump = if step == 100 { 0.3 } else { 1e-3 };
            q.iter_mut()
                .for_each(|x| *x += jump * (2.0 * rng.next_f64() - 1.0));
            fast.update(&q);
            exact.valid = false;
            exact.update(&q);
            for i in 0..n {
                worst = worst.max((fast.frame(i).0 - exact.frame(i).0).amax());
            }
        }
        assert!(worst < 1e-13, "rotations drift by {worst}");
        assert!(worst > 0.0, "the incremental path never ran");
    }

    #[test]
    fn agrees_with_the_model_tree() {
        let model = handarm_model::HandArm::load_shipped().expect("shipped model");
        let tree = &model.dynamics;
        let mut fast = FastTree::new(tree);
        let mut ws = tree.workspace();
        let n = tree.dof();
        let mut rng = SplitMix64::new(3);
        let g = Vector3::new(0.3, -0.2, -9.81);
        for _ in 0..50 {
            let q = DVector::from_fn(n, |_, _| 4.0 * rng.next_f64() - 2.0);
            let qd = DVector::from_fn(n, |_, _| 6.0 * rng.next_f64() - 3.0);
            let (mut m1, mut m2) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
            tree.mass_matrix(&q, &mut ws, &mut m1);
            fast.mass_matrix(&q, &mut m2);
            let scale = m1.amax();
            assert!(
                (&m1 - &m2).amax() < 1e-12 * scale,
                "M differs by {}",
                (&m1 - &m2).amax()
            );
            let (mut h1, mut h2) = (DVector::zeros(n), DVector::zeros(n));
            tree.rnea(&q, &qd, &DVector::zeros(n), &g, &mut ws, &mut h1);
            fast.bias(&q, &qd, &g, &mut h2);
            let scale = h1.amax();
            assert!(
                (&h1 - &h2).amax() < 1e-11 * scale,
                "h differs by {}",
                (&h1 - &h2).amax()
            );
        }
    }
}
