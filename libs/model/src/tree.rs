//! Rigid-body dynamics of the whole hand-arm tree (arm 6 joints, then fingers 4 x 4): the
//! recursive Newton-Euler algorithm (inverse dynamics, `tau = M(q) qdd + C(q, qd) qd + g(q)`,
//! the robot dynamics of (2.14)) and the composite-rigid-body algorithm (mass matrix M(q)),
//! in Featherstone's spatial-vector form.
//!
//! Spatial vectors are angular-first here (internal only): motion `(w, v)`, force `(n, f)`, both
//! in body coordinates. Every per-cycle call writes into a preallocated [`TreeWorkspace`].

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::chain::{JointLimit, skew};

/// Mass properties of one rigid body in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidInertia {
    /// mass, kg
    pub mass: f64,
    /// centre of mass, body frame, m
    pub com: Vector3<f64>,
    /// rotational inertia about the centre of mass, body-frame axes, kg m^2
    pub inertia: Matrix3<f64>,
}

impl RigidInertia {
    /// No mass at all.
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// The same body seen from a frame in which its frame sits at `pose`: the centre of mass
    /// is a point (rotated and translated), the inertia about it a tensor (rotated only).
    ///
    /// # Examples
    ///
    /// ```
    /// use handarm_model::RigidInertia;
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    ///
    /// // a 0.4 kg body 1 cm along its own x, in a frame 0.14 m out along z and turned
    /// // a quarter turn about z
    /// let body = RigidInertia {
    ///     mass: 0.4,
    ///     com: Vector3::new(0.01, 0.0, 0.0),
    ///     inertia: Matrix3::from_diagonal(&Vector3::new(1e-4, 2e-4, 3e-4)),
    /// };
    /// let pose = Isometry3::new(
    ///     Vector3::new(0.0, 0.0, 0.14),
    ///     Vector3::z() * std::f64::consts::FRAC_PI_2,
    /// );
    /// let seen = body.transformed(&pose);
    /// assert!((seen.com - Vector3::new(0.0, 0.01, 0.14)).norm() < 1e-15);
    /// assert!((seen.inertia[(0, 0)] - 2e-4).abs() < 1e-15);
    /// ```
    pub fn transformed(&self, pose: &Isometry3<f64>) -> Self {
        let r = pose.rotation.to_rotation_matrix();
        Self {
            mass: self.mass,
            com: pose
                .transform_point(&nalgebra::Point3::from(self.com))
                .coords,
            inertia: r.matrix() * self.inertia * r.matrix().transpose(),
        }
    }

    /// Two bodies welded together (same frame).
    pub fn combined(&self, other: &Self) -> Self {
        let m = self.mass + other.mass;
        if m <= 0.0 {
            return Self {
                mass: 0.0,
                com: Vector3::zeros(),
                inertia: self.inertia + other.inertia,
            };
        }
        let c = (self.com * self.mass + other.com * other.mass) / m;
        let shift = |b: &Self| {
            let d = b.com - c;
            b.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * b.mass
        };
        Self {
            mass: m,
            com: c,
            inertia: shift(self) + shift(other),
        }
    }
}

/// One moving body of the tree: a revolute joint and the link it turns.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// name of the joint (URDF)
    pub joint: String,
    /// index of the parent body, `None` for a body on the fixed base
    pub parent: Option<usize>,
    /// pose of the joint frame in the parent body's frame (or the base frame), at q = 0
    pub origin: Isometry3<f64>,
    /// joint axis, unit, joint frame
    pub axis: Unit<Vector3<f64>>,
    /// mass properties of the link (and everything welded to it), body frame
    pub inertia: RigidInertia,
    /// joint limits
    pub limit: JointLimit,
}

/// The rigid-body tree: bodies in an order where every parent comes before its children.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    bodies: Vec<Body>,
    /// spatial inertias about each body origin, body frame
    spatial: Vec<SpatialInertia>,
}

/// Preallocated scratch space of [`Tree`] calls.
#[derive(Debug, Clone)]
pub struct TreeWorkspace {
    xf: Vec<Xform>,
    v: Vec<Motion>,
    a: Vec<Motion>,
    f: Vec<Force>,
    ic: Vec<SpatialInertia>,
    pose: Vec<Isometry3<f64>>,
    zeros: DVector<f64>,
}

impl Tree {
    /// A tree from bodies listed parents-first. Panics if a parent index is not smaller than
    /// its child's (the loader builds them in order).
    pub fn new(bodies: Vec<Body>) -> Self {
        for (i, b) in bodies.iter().enumerate() {
            if let Some(p) = b.parent {
                assert!(p < i, "body {i}: parent {p} listed after it");
            }
        }
        let spatial = bodies
            .iter()
            .map(|b| SpatialInertia::from_rigid(&b.inertia))
            .collect();
        Self { bodies, spatial }
    }

    /// Number of joints (22 for the hand-arm).
    pub fn dof(&self) -> usize {
        self.bodies.len()
    }

    /// The bodies, in joint order.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Scratch space for the calls below.
    pub fn workspace(&self) -> TreeWorkspace {
        let n = self.dof();
        TreeWorkspace {
            xf: vec![Xform::identity(); n],
            v: vec![Motion::zero(); n],
            a: vec![Motion::zero(); n],
            f: vec![Force::zero(); n],
            ic: vec![SpatialInertia::zero(); n],
            pose: vec![Isometry3::identity(); n],
            zeros: DVector::zeros(n),
        }
    }

    /// Pose of body i's frame in its parent's frame at joint angle `q`.
    fn local_pose(&self, i: usize, q: f64) -> Isometry3<f64> {
        let b = &self.bodies[i];
        b.origin
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&b.axis, q),
            )
    }

    fn transforms(&self, q: &DVector<f64>, ws: &mut TreeWorkspace) {
        for i in 0..self.dof() {
            ws.xf[i] = Xform::from_pose(&self.local_pose(i, q[i]));
        }
    }

    /// Poses of every body frame in the base frame at q (link frame of joint i = the frame
    /// joint i turns).
    pub fn body_poses<'w>(
        &self,
        q: &DVector<f64>,
        ws: &'w mut TreeWorkspace,
    ) -> &'w [Isometry3<f64>] {
        for i in 0..self.dof() {
            let local = self.local_pose(i, q[i]);
            ws.pose[i] = match self.bodies[i].parent {
                Some(p) => ws.pose[p] * local,
                None => local,
            };
        }
        &ws.pose
    }

    /// Inverse dynamics by RNEA: `tau = M(q) qdd + C(q, qd) qd + g(q)` with `gravity` the
    /// gravitational acceleration in the base frame (e.g. (0, 0, -9.81)), m/s^2; tau in N m.
    pub fn rnea(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        qdd: &DVector<f64>,
        gravity: &Vector3<f64>,
        ws: &mut TreeWorkspace,
        tau: &mut DVector<f64>,
    ) {
        let n = self.dof();
        assert!(
            q.len() == n && qd.len() == n && qdd.len() == n && tau.len() == n,
            "rnea: vectors must have dof() rows"
        );
        self.transforms(q, ws);
        // a fictitious upward base acceleration stands for gravity
        let a0 = Motion {
            w: Vector3::zeros(),
            v: -gravity,
        };
        for i in 0..n {
            let s = self.bodies[i].axis.into_inner();
            let vj = Motion {
                w: s * qd[i],
                v: Vector3::zeros(),
            };
            let x = &ws.xf[i];
            let (vp, ap) = match self.bodies[i].parent {
                Some(p) => (x.motion(&ws.v[p]), x.motion(&ws.a[p])),
                None => (Motion::zero(), x.motion(&a0)),
            };
            let v = vp.add(&vj);
            let mut a = ap.add(&v.cross(&vj));
            a.w += s * qdd[i];
            let iv = self.spatial[i].apply(&v);
            ws.f[i] = self.spatial[i].apply(&a).add(&v.cross_force(&iv));
            ws.v[i] = v;
            ws.a[i] = a;
        }
        for i in (0..n).rev() {
            tau[i] = self.bodies[i].axis.dot(&ws.f[i].n);
            if let Some(p) = self.bodies[i].parent {
                let fp = ws.xf[i].force_in_parent(&ws.f[i]);
                ws.f[p] = ws.f[p].add(&fp);
            }
        }
    }

    /// Gravity torques g(q), N m (RNEA with qd = qdd = 0).
    pub fn gravity_torques(
        &self,
        q: &DVector<f64>,
        gravity: &Vector3<f64>,
        ws: &mut TreeWorkspace,
        tau: &mut DVector<f64>,
    ) {
        // the zero vector lives in the workspace so nothing allocates; take it out for the call
        let zero = std::mem::replace(&mut ws.zeros, DVector::zeros(0));
        self.rnea(q, &zero, &zero, gravity, ws, tau);
        ws.zeros = zero;
    }

    /// Joint-space mass matrix M(q) by CRBA, kg m^2; `m` must be dof x dof.
    pub fn mass_matrix(&self, q: &DVector<f64>, ws: &mut TreeWorkspace, m: &mut DMatrix<f64>) {
        let n = self.dof();
        assert!(
            q.len() == n && m.nrows() == n && m.ncols() == n,
            "mass_matrix: sizes must match dof()"
        );
        self.transforms(q, ws);
        ws.ic.copy_from_slice(&self.spatial);
        for i in (0..n).rev() {
            if let Some(p) = self.bodies[i].parent {
                let up = ws.ic[i].in_parent(&ws.xf[i]);
                ws.ic[p] = ws.ic[p].add(&up);
            }
        }
        m.fill(0.0);
        for i in 0..n {
            let s = self.bodies[i].axis.into_inner();
            let mut f = ws.ic[i].apply(&Motion {
                w: s,
                v: Vector3::zeros(),
            });
            m[(i, i)] = s.dot(&f.n);
            let mut j = i;
            while let Some(p) = self.bodies[j].parent {
                f = ws.xf[j].force_in_parent(&f);
                j = p;
                let mij = self.bodies[j].axis.dot(&f.n);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
            }
        }
    }

    /// Kinetic energy `1/2 qd^T M qd`, J, summed body by body (independent of CRBA).
    pub fn kinetic_energy(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        ws: &mut TreeWorkspace,
    ) -> f64 {
        self.transforms(q, ws);
        let mut e = 0.0;
        for i in 0..self.dof() {
            let vj = Motion {
                w: self.bodies[i].axis.into_inner() * qd[i],
                v: Vector3::zeros(),
            };
            let v = match self.bodies[i].parent {
                Some(p) => ws.xf[i].motion(&ws.v[p]).add(&vj),
                None => vj,
            };
            let h = self.spatial[i].apply(&v);
            e += 0.5 * (v.w.dot(&h.n) + v.v.dot(&h.f));
            ws.v[i] = v;
        }
        e
    }

    /// Potential energy `-sum m_i gravity . c_i` (c_i world centre of mass), J.
    pub fn potential_energy(
        &self,
        q: &DVector<f64>,
        gravity: &Vector3<f64>,
        ws: &mut TreeWorkspace,
    ) -> f64 {
        let poses = self.body_poses(q, ws);
        let mut e = 0.0;
        for (b, pose) in self.bodies.iter().zip(poses) {
            let c = pose * nalgebra::Point3::from(b.inertia.com);
            e -= b.inertia.mass * gravity.dot(&c.coords);
        }
        e
    }
}

/// Plücker transform from a parent frame to a child frame whose pose in the parent is
/// (R, p): `e = R^T`, `r = p`.
#[derive(Debug, Clone, Copy)]
struct Xform {
    e: Matrix3<f64>,
    r: Vector3<f64>,
}

impl Xform {
    fn identity() -> Self {
        Self {
            e: Matrix3::identity(),
            r: Vector3::zeros(),
        }
    }

    fn from_pose(pose: &Isometry3<f64>) -> Self {
        Self {
            e: pose.rotation.to_rotation_matrix().matrix().transpose(),
            r: pose.translation.vector,
        }
    }

    /// Motion vector from parent to child coordinates.
    fn motion(&self, m: &Motion) -> Motion {
        Motion {
            w: self.e * m.w,
            v: self.e * (m.v - self.r.cross(&m.w)),
        }
    }

    /// Force vector from child to parent coordinates (X^T f).
    fn force_in_parent(&self, f: &Force) -> Force {
        let ff = self.e.transpose() * f.f;
        Force {
            n: self.e.transpose() * f.n + self.r.cross(&ff),
            f: ff,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Motion {
    w: Vector3<f64>,
    v: Vector3<f64>,
}

impl Motion {
    fn zero() -> Self {
        Self {
            w: Vector3::zeros(),
            v: Vector3::zeros(),
        }
    }

    fn add(&self, o: &Self) -> Self {
        Self {
            w: self.w + o.w,
            v: self.v + o.v,
        }
    }

    /// Spatial motion cross product `self x m`.
    fn cross(&self, m: &Self) -> Self {
        Self {
            w: self.w.cross(&m.w),
            v: self.w.cross(&m.v) + self.v.cross(&m.w),
        }
    }

    /// Spatial force cross product `self x* f`.
    fn cross_force(&self, f: &Force) -> Force {
        Force {
            n: self.w.cross(&f.n) + self.v.cross(&f.f),
            f: self.w.cross(&f.f),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Force {
    n: Vector3<f64>,
    f: Vector3<f64>,
}

impl Force {
    fn zero() -> Self {
        Self {
            n: Vector3::zeros(),
            f: Vector3::zeros(),
        }
    }

    fn add(&self, o: &Self) -> Self {
        Self {
            n: self.n + o.n,
            f: self.f + o.f,
        }
    }
}

/// Spatial inertia about a frame origin: mass m, first moment h = m c, rotational inertia
/// about the origin ibar.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SpatialInertia {
    m: f64,
    h: Vector3<f64>,
    ibar: Matrix3<f64>,
}

impl SpatialInertia {
    fn zero() -> Self {
        Self {
            m: 0.0,
            h: Vector3::zeros(),
            ibar: Matrix3::zeros(),
        }
    }

    fn from_rigid(b: &RigidInertia) -> Self {
        let cx = skew(&b.com);
        Self {
            m: b.mass,
            h: b.com * b.mass,
            ibar: b.inertia - cx * cx * b.mass,
        }
    }

    fn apply(&self, v: &Motion) -> Force {
        Force {
            n: self.ibar * v.w + self.h.cross(&v.v),
            f: v.v * self.m - self.h.cross(&v.w),
        }
    }

    fn add(&self, o: &Self) -> Self {
        Self {
            m: self.m + o.m,
            h: self.h + o.h,
            ibar: self.ibar + o.ibar,
        }
    }

    /// `X^T I X`: this child-frame inertia in the parent frame of `x`.
    fn in_parent(&self, x: &Xform) -> Self {
        let et = x.e.transpose();
        let hp = et * self.h;
        let rx = skew(&x.r);
        let hx = skew(&hp);
        Self {
            m: self.m,
            h: hp + x.r * self.m,
            ibar: et * self.ibar * x.e - hx * rx - rx * hx - rx * rx * self.m,
        }
    }
}
