//! The model's rigid-body tree, evaluated fast enough for a 10 kHz plant.
//!
//! [`FastTree`] takes the bodies of `handarm_model::Tree` (parents, joint origins, axes,
//! link mass properties) and evaluates the same two quantities as `Tree::mass_matrix`
//! (CRBA) and `Tree::rnea` with `qdd = 0` (the bias of (2.14)), but with plain 3-D vectors
//! and 3x3 matrices instead of 6-D spatial algebra, and with the joint transforms computed
//! once per configuration for both calls. Measured on this machine it is several times
//! faster than the reference, which the plant's step budget (a few microseconds) needs; a
//! test checks both agree to round-off at random states.
//!
//! Conventions as in the model: body `i`'s frame is its joint frame turned by `q_i` about
//! `axis_i`; its pose in the parent frame is `origin_i * Rot(axis_i, q_i)`.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Unit, Vector3};

use handarm_model::{RigidInertia, Tree};

use crate::dynamics::Dynamics;

#[derive(Debug, Clone)]
struct FastBody {
    parent: Option<usize>,
    r0: Matrix3<f64>,
    p: Vector3<f64>,
    axis: Unit<Vector3<f64>>,
    mass: f64,
    com: Vector3<f64>,
    inertia: Matrix3<f64>,
}

/// Per-body scratch values.
#[derive(Debug, Clone, Copy)]
struct Scratch {
    /// rotation body -> parent at the current q
    r: Matrix3<f64>,
    w: Vector3<f64>,
    dw: Vector3<f64>,
    a: Vector3<f64>,
    f: Vector3<f64>,
    n: Vector3<f64>,
    composite: RigidInertia,
}

/// Mass matrix and bias of a revolute-joint tree with 3-D vector algebra.
#[derive(Debug, Clone)]
pub struct FastTree {
    bodies: Vec<FastBody>,
    s: Vec<Scratch>,
    /// configuration the rotations in `s` belong to
    q_cached: DVector<f64>,
    valid: bool,
    /// potential energy needs body poses: use the reference tree (diagnostics only)
    reference: Tree,
    ws: handarm_model::TreeWorkspace,
}

impl FastTree {
    /// Takes the bodies of a model tree.
    pub fn new(tree: &Tree) -> Self {
        let bodies: Vec<FastBody> = tree
            .bodies()
            .iter()
            .map(|b| FastBody {
                parent: b.parent,
                r0: *b.origin.rotation.to_rotation_matrix().matrix(),
                p: b.origin.translation.vector,
                axis: b.axis,
                mass: b.inertia.mass,
                com: b.inertia.com,
                inertia: b.inertia.inertia,
            })
            .collect();
        let n = bodies.len();
        let zero = Scratch {
            r: Matrix3::identity(),
            w: Vector3::zeros(),
            dw: Vector3::zeros(),
            a: Vector3::zeros(),
            f: Vector3::zeros(),
            n: Vector3::zeros(),
            composite: RigidInertia::zero(),
        };
        Self {
            bodies,
            s: vec![zero; n],
            q_cached: DVector::zeros(n),
            valid: false,
            ws: tree.workspace(),
            reference: tree.clone(),
        }
    }

    fn rotations(&mut self, q: &DVector<f64>) {
        if self.valid && self.q_cached == *q {
            return;
        }
        for (i, b) in self.bodies.iter().enumerate() {
            self.s[i].r = b.r0 * Rotation3::from_axis_angle(&b.axis, q[i]).matrix();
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
        self.rotations(q);
        let n = self.bodies.len();
        for i in 0..n {
            let b = &self.bodies[i];
            self.s[i].composite = RigidInertia {
                mass: b.mass,
                com: b.com,
                inertia: b.inertia,
            };
        }
        // composite inertias, leaves first, each moved into its parent's frame
        for i in (0..n).rev() {
            if let Some(p) = self.bodies[i].parent {
                let c = &self.s[i].composite;
                let rc = self.s[i].r;
                let moved = RigidInertia {
                    mass: c.mass,
                    com: rc * c.com + self.bodies[i].p,
                    inertia: rc * c.inertia * rc.transpose(),
                };
                self.s[p].composite = self.s[p].composite.combined(&moved);
            }
        }
        // every entry of the tree pattern is written; the others (zero for a tree) are left
        for i in 0..n {
            let s = self.bodies[i].axis.into_inner();
            let c = &self.s[i].composite;
            // unit acceleration of joint i: the force and moment (about body i's origin) the
            // composite body needs
            let mut f = c.mass * s.cross(&c.com);
            let mut nn = c.inertia * s + c.com.cross(&f);
            // about the origin: I_c s + c x (m s x c) is the parallel-axis moment
            m[(i, i)] = s.dot(&nn);
            let mut j = i;
            while let Some(p) = self.bodies[j].parent {
                let r = self.s[j].r;
                f = r * f;
                nn = r * nn + self.bodies[j].p.cross(&f);
                j = p;
                let mij = self.bodies[j].axis.dot(&nn);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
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
        self.rotations(q);
        let n = self.bodies.len();
        // forward: angular velocity, angular acceleration and the acceleration of each body
        // origin (gravity as an upward base acceleration), body coordinates
        for i in 0..n {
            let b = &self.bodies[i];
            let s = b.axis.into_inner();
            let rt = self.s[i].r.transpose();
            let (wp, dwp, ap) = match b.parent {
                Some(p) => (self.s[p].w, self.s[p].dw, self.s[p].a),
                None => (Vector3::zeros(), Vector3::zeros(), -gravity),
            };
            // parent quantities at this body's origin, then rotated into this body
            let a_o = ap + dwp.cross(&b.p) + wp.cross(&wp.cross(&b.p));
            let wpi = rt * wp;
            let w = wpi + s * qd[i];
            let dw = rt * dwp + wpi.cross(&(s * qd[i]));
            let a = rt * a_o;
            // Newton-Euler of the link: force, and moment about its origin
            let acom = a + dw.cross(&b.com) + w.cross(&w.cross(&b.com));
            let f = b.mass * acom;
            let nn = b.inertia * dw + w.cross(&(b.inertia * w)) + b.com.cross(&f);
            let sc = &mut self.s[i];
            sc.w = w;
            sc.dw = dw;
            sc.a = a;
            sc.f = f;
            sc.n = nn;
        }
        // backward: accumulate into parents, project on the axes
        for i in (0..n).rev() {
            h[i] = self.bodies[i].axis.dot(&self.s[i].n);
            if let Some(p) = self.bodies[i].parent {
                let r = self.s[i].r;
                let fp = r * self.s[i].f;
                let np = r * self.s[i].n + self.bodies[i].p.cross(&fp);
                self.s[p].f += fp;
                self.s[p].n += np;
            }
        }
    }

    fn potential_energy(&mut self, q: &DVector<f64>, gravity: &Vector3<f64>) -> f64 {
        self.reference.potential_energy(q, gravity, &mut self.ws)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::SplitMix64;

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
