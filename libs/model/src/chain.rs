//! Serial chains of revolute joints: forward kinematics, the geometric Jacobian, its time
//! derivative (2.85)-(2.87), the linear Jacobian at a point (4.59) and the velocity transfer
//! matrix S (4.26), (4.56).
//!
//! A chain is stored the URDF way: joint i sits at a fixed pose `origins[i]` in the frame of
//! the previous link (the chain base for i = 0) and rotates its link by `q_i` about `axes[i]`
//! (a unit vector in the joint frame); the end frame sits at `tip` in the last link's frame.
//! A standard-DH row `A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)` maps onto this form by moving
//! `Tz(d) Tx(a) Rx(alpha)` into the origin of the next joint ([`Chain::from_dh`]).
//!
//! Every per-cycle call works on fixed-size nalgebra types: nothing allocates.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, SMatrix, SVector, Translation3, Unit, UnitQuaternion, Vector3,
};

use crate::bounds::{JOINT_EFFORT, JOINT_POSITION, JOINT_VELOCITY};
use crate::error::ModelError;

/// Limits of one revolute joint, as in the URDF `<limit>` element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    /// lowest joint angle, rad
    pub lower: f64,
    /// highest joint angle, rad
    pub upper: f64,
    /// largest joint speed magnitude, rad/s
    pub velocity: f64,
    /// largest joint torque magnitude, N m
    pub effort: f64,
}

impl JointLimit {
    /// Checks the bounds within [`JOINT_POSITION`] and ordered, the velocity within
    /// [`JOINT_VELOCITY`] and the effort within [`JOINT_EFFORT`]; `what` names the joint in
    /// the error.
    pub fn validate(&self, file: &str, what: &str) -> Result<(), ModelError> {
        let bad = |reason: String| ModelError::BadLimit {
            file: file.to_owned(),
            joint: what.to_owned(),
            reason,
        };
        let checks = [
            (JOINT_POSITION, "limit.lower", self.lower),
            (JOINT_POSITION, "limit.upper", self.upper),
            (JOINT_VELOCITY, "limit.velocity", self.velocity),
            (JOINT_EFFORT, "limit.effort", self.effort),
        ];
        for (bound, field, v) in checks {
            if let Some(e) = bound.check(field, v) {
                return Err(bad(e));
            }
        }
        if self.lower > self.upper {
            return Err(bad(format!("lower {} > upper {}", self.lower, self.upper)));
        }
        Ok(())
    }

    /// True when `q` lies inside [lower, upper].
    pub fn contains(&self, q: f64) -> bool {
        q >= self.lower && q <= self.upper
    }
}

/// The position-limit guard of the LLC processes (arm and fingers): cuts every component of
/// `qdot` that would carry joint i past its position limit within one period `dt_s`, to
/// reach the limit exactly; a joint already past its limit may only stay or move back
/// (never pushed back faster than commanded). Returns how many components were cut.
/// Cutting only shrinks components, so velocity limits stay satisfied.
pub fn guard_position_limits<const N: usize>(
    qdot: &mut SVector<f64, N>,
    q: &SVector<f64, N>,
    limits: &[JointLimit; N],
    dt_s: f64,
) -> usize {
    let mut cuts = 0;
    for i in 0..N {
        let hi = ((limits[i].upper - q[i]) / dt_s).max(0.0);
        let lo = ((limits[i].lower - q[i]) / dt_s).min(0.0);
        let v = qdot[i].clamp(lo, hi);
        if v != qdot[i] {
            qdot[i] = v;
            cuts += 1;
        }
    }
    cuts
}

/// One standard Denavit-Hartenberg row, `A_i = Rz(theta_i) Tz(d) Tx(a) Rx(alpha)` with
/// `theta_i = q_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dh {
    /// link length a, m
    pub a: f64,
    /// link twist alpha, rad
    pub alpha: f64,
    /// link offset d, m
    pub d: f64,
}

impl Dh {
    /// The fixed part `Tz(d) Tx(a) Rx(alpha)` of the row.
    pub fn fixed(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.a, 0.0, self.d),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha),
        )
    }
}

/// A serial chain of N revolute joints from a base frame to an end frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain<const N: usize> {
    /// pose of joint frame i in the frame of link i-1 (the base frame for i = 0), at q_i = 0
    origins: [Isometry3<f64>; N],
    /// joint axis i, unit, in joint frame i
    axes: [Unit<Vector3<f64>>; N],
    /// pose of the end frame in the frame of link N-1
    tip: Isometry3<f64>,
    limits: [JointLimit; N],
}

/// World (chain-base) positions and axes of every joint, and the end pose, at one q.
struct Frames<const N: usize> {
    /// joint origins, base frame, m
    p: [Vector3<f64>; N],
    /// joint axes, unit, base frame
    z: [Vector3<f64>; N],
    end: Isometry3<f64>,
}

impl<const N: usize> Chain<N> {
    /// A chain from joint origins, joint axes (normalised here), tip and limits.
    pub fn new(
        origins: [Isometry3<f64>; N],
        axes: [Vector3<f64>; N],
        tip: Isometry3<f64>,
        limits: [JointLimit; N],
    ) -> Self {
        Self {
            origins,
            axes: axes.map(Unit::new_normalize),
            tip,
            limits,
        }
    }

    /// A chain from standard DH rows (joint i rotates about z of DH frame i-1): the fixed part
    /// of row i becomes the origin of joint i+1, the last row's fixed part becomes the tip.
    pub fn from_dh(dh: [Dh; N], limits: [JointLimit; N]) -> Self {
        let mut origins = [Isometry3::identity(); N];
        for i in 1..N {
            origins[i] = dh[i - 1].fixed();
        }
        let tip = if N > 0 {
            dh[N - 1].fixed()
        } else {
            Isometry3::identity()
        };
        Self::new(origins, [Vector3::z(); N], tip, limits)
    }

    /// The same chain seen from a new base: `base` is the pose of the old base frame in the
    /// new one.
    pub fn with_base(&self, base: &Isometry3<f64>) -> Self {
        let mut c = self.clone();
        if N > 0 {
            c.origins[0] = base * c.origins[0];
        } else {
            c.tip = base * c.tip;
        }
        c
    }

    /// The same chain with a further fixed offset after the end frame (for example the tool
    /// frame of (4.55): `arm.with_tip(&tool)` ends at the palm).
    pub fn with_tip(&self, extra: &Isometry3<f64>) -> Self {
        let mut c = self.clone();
        c.tip *= extra;
        c
    }

    /// Joint limits, in joint order.
    pub fn limits(&self) -> &[JointLimit; N] {
        &self.limits
    }

    /// Pose of joint frame i in the previous link's frame at q_i = 0.
    pub fn origins(&self) -> &[Isometry3<f64>; N] {
        &self.origins
    }

    /// Joint axes in their joint frames.
    pub fn axes(&self) -> &[Unit<Vector3<f64>>; N] {
        &self.axes
    }

    /// Pose of the end frame in the last link's frame.
    pub fn tip(&self) -> &Isometry3<f64> {
        &self.tip
    }

    /// Poses of every link frame (link i = the frame that joint i moves) in the base frame.
    pub fn link_poses(&self, q: &SVector<f64, N>) -> [Isometry3<f64>; N] {
        let mut t = Isometry3::identity();
        let mut out = [Isometry3::identity(); N];
        for i in 0..N {
            t = t * self.origins[i] * joint_rotation(&self.axes[i], q[i]);
            out[i] = t;
        }
        out
    }

    fn frames(&self, q: &SVector<f64, N>) -> Frames<N> {
        let mut t = Isometry3::identity();
        let mut p = [Vector3::zeros(); N];
        let mut z = [Vector3::zeros(); N];
        for i in 0..N {
            t *= self.origins[i];
            p[i] = t.translation.vector;
            z[i] = t.rotation * self.axes[i].into_inner();
            t *= joint_rotation(&self.axes[i], q[i]);
        }
        Frames {
            p,
            z,
            end: t * self.tip,
        }
    }

    /// Forward kinematics: the end frame in the chain base frame.
    ///
    /// # Examples
    ///
    /// ```
    /// use handarm_model::HandArm;
    /// use nalgebra::SVector;
    ///
    /// let robot = HandArm::load_shipped().unwrap();
    /// // the index fingertip's contact point in the palm frame, fingers at their zero posture
    /// let tip = robot.fingers[1].fk(&SVector::<f64, 4>::zeros());
    /// assert!(tip.translation.vector.norm() > 0.05);
    /// // the palm frame in the arm base frame (the arm chain plus the tool offset (4.55))
    /// let palm = robot.palm_chain().fk(&SVector::<f64, 6>::zeros());
    /// assert!(palm.translation.vector.iter().all(|x| x.is_finite()));
    /// ```
    pub fn fk(&self, q: &SVector<f64, N>) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        for i in 0..N {
            t = t * self.origins[i] * joint_rotation(&self.axes[i], q[i]);
        }
        t * self.tip
    }

    /// Forward kinematics and geometric Jacobian in one pass.
    pub fn fk_jacobian(&self, q: &SVector<f64, N>) -> (Isometry3<f64>, SMatrix<f64, 6, N>) {
        let f = self.frames(q);
        let pe = f.end.translation.vector;
        let mut j = SMatrix::<f64, 6, N>::zeros();
        for i in 0..N {
            let v = f.z[i].cross(&(pe - f.p[i]));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&f.z[i]);
        }
        (f.end, j)
    }

    /// Geometric Jacobian of the end frame: rows 0..3 the linear velocity of the end-frame
    /// origin, rows 3..6 the angular velocity, both in the base frame.
    ///
    /// # Examples
    ///
    /// ```
    /// use handarm_model::HandArm;
    /// use nalgebra::SVector;
    ///
    /// let robot = HandArm::load_shipped().unwrap();
    /// let arm = robot.palm_chain();
    /// let q = SVector::<f64, 6>::from([0.1, 0.9, -1.2, 0.2, 0.5, -0.3]);
    /// let qd = SVector::<f64, 6>::from([0.2, -0.1, 0.3, 0.0, 0.1, 0.2]);
    /// // the linear rows map joint rates to the palm origin's velocity: check against FK
    /// let h = 1e-6;
    /// let v = (arm.fk(&(q + qd * h)).translation.vector
    ///     - arm.fk(&(q - qd * h)).translation.vector)
    ///     / (2.0 * h);
    /// let j = arm.jacobian(&q);
    /// assert!((j.fixed_rows::<3>(0) * qd - v).norm() < 1e-8);
    /// ```
    pub fn jacobian(&self, q: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        self.fk_jacobian(q).1
    }

    /// Linear Jacobian of a point fixed on the last link, given by its coordinates
    /// `r_end` in the end frame: `J_L,P = [I  -[r x]] J_e` with r the base-frame vector from
    /// the end-frame origin to the point (4.59).
    pub fn jacobian_at_point(
        &self,
        q: &SVector<f64, N>,
        r_end: &Vector3<f64>,
    ) -> SMatrix<f64, 3, N> {
        let (end, j) = self.fk_jacobian(q);
        let r = end.rotation * r_end;
        linear_transfer(&(-r)) * j
    }

    /// Geometric Jacobian of a frame fixed on the last link whose origin has coordinates
    /// `r_end` in the end frame: `J_f = S J_e` with S of (4.26) (as (4.56) for the tool frame).
    pub fn jacobian_at_offset(
        &self,
        q: &SVector<f64, N>,
        r_end: &Vector3<f64>,
    ) -> SMatrix<f64, 6, N> {
        let (end, j) = self.fk_jacobian(q);
        let r = end.rotation * r_end;
        transfer(&(-r)) * j
    }

    /// Time derivative of the geometric Jacobian along (q, qd), analytically (the product
    /// (2.86) of dJ/dq with qd, assembled as (2.85)). Same row layout as [`Chain::jacobian`].
    pub fn jacobian_dot(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        let f = self.frames(q);
        let pe = f.end.translation.vector;
        // velocity of the end-frame origin
        let mut ve = Vector3::zeros();
        for i in 0..N {
            ve += f.z[i].cross(&(pe - f.p[i])) * qd[i];
        }
        let mut jd = SMatrix::<f64, 6, N>::zeros();
        // running angular velocity of link i-1 and the velocity of joint origin i
        let mut w = Vector3::zeros();
        for i in 0..N {
            let mut vi = Vector3::zeros();
            for k in 0..i {
                vi += f.z[k].cross(&(f.p[i] - f.p[k])) * qd[k];
            }
            // z_i is fixed in link i-1, so it turns with that link's angular velocity
            let zd = w.cross(&f.z[i]);
            let lin = zd.cross(&(pe - f.p[i])) + f.z[i].cross(&(ve - vi));
            jd.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jd.fixed_view_mut::<3, 1>(3, i).copy_from(&zd);
            w += f.z[i] * qd[i];
        }
        jd
    }
}

/// Rotation of a link by angle `q` about `axis`.
pub(crate) fn joint_rotation(axis: &Unit<Vector3<f64>>, q: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(axis, q),
    )
}

/// Skew-symmetric matrix `[r x]` with `[r x] v = r x v`.
pub fn skew(r: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0)
}

/// Velocity transfer matrix S of (4.26): with `r = O_b - O_a` (base-frame vector), the twist
/// (v, w) of frame b maps to the twist of frame a on the same rigid link,
/// `(v_a, w_a) = transfer(r) (v_b, w_b)`, i.e. `v_a = v_b + r x w`. For the tool frame of
/// (4.56), `J_p = transfer(O_t - O_p) J_t`.
pub fn transfer(r: &Vector3<f64>) -> Matrix6<f64> {
    let mut s = Matrix6::identity();
    s.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(r));
    s
}

/// Linear part `[I  [r x]]` of the transfer matrix (4.59): `v_a = [I [r x]] (v_b, w_b)` with
/// `r = O_b - O_a`.
pub fn linear_transfer(r: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
    let mut s = SMatrix::<f64, 3, 6>::zeros();
    s.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    s.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(r));
    s
}
