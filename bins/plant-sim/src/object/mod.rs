//! The manipulated object: a rigid body (2.9) with a [`Shape`], and its world, the table
//! and the support block ([`Ground`]).
//!
//! The body state is position `x`, orientation `R` (a unit quaternion), linear velocity `v`
//! and the *angular momentum* `L` about the center of mass, all in world <0>. (2.9) at the
//! center of mass is `m vdot = f + m g`, `Ldot = tau` with `omega = R I_b^-1 R^T L`, so the
//! gyroscopic term `omega x I omega` of the velocity form is carried exactly by the
//! momentum form. Integration is semi-implicit Euler: momenta from the forces at the
//! current pose, then `x += dt v` and the strapdown equation (2.3) integrated on the
//! rotation group by a symplectic splitting (see [`RigidObject::integrate`]).
//!
//! The shape is the one seam between the body and its contacts (an enum, one module per
//! shape: `shape_box`, `shape_cylinder`, `shape_sphere`): the closest surface point of a
//! body point with its outward normal and signed distance (what the fingertip contacts
//! (2.108)-(2.119) anchor on, `contact`), the uniform-density inertia, the candidate
//! contact points against a plane ([`Shape::fixed_points`], [`Shape::deepest_points`]) and
//! the half extent along a direction (how high it rests on a surface). The contacts with
//! the table and the support block are in `ground`.

use nalgebra::{Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::scene::Scene;

mod ground;
mod shape_box;
mod shape_cylinder;
mod shape_sphere;

pub use ground::{Ground, GroundContact, Surface};

/// The shape of the object, in its body frame (centred on the center of mass, principal
/// axes along the body axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// a box of half edge lengths `half`, m
    Box {
        /// half edge lengths along the body axes, m
        half: Vector3<f64>,
    },
    /// a solid cylinder with its axis along body z
    Cylinder {
        /// radius, m
        radius: f64,
        /// half the height, m
        half_height: f64,
    },
    /// a ball
    Sphere {
        /// radius, m
        radius: f64,
    },
}

/// The closest surface point of a body-frame point ([`Shape::surface_point`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// the closest point of the surface, body frame, m
    pub point: Vector3<f64>,
    /// the outward unit normal there, body frame
    pub normal: Vector3<f64>,
    /// signed distance of the queried point from the surface, m (negative inside)
    pub distance: f64,
}

/// Most body-fixed contact points of a shape: a box's 8 corners or a cylinder's two rims.
pub const MAX_FIXED_POINTS: usize = if 2 * shape_cylinder::RIM_POINTS > 8 {
    2 * shape_cylinder::RIM_POINTS
} else {
    8
};

/// A shape's body-fixed contact points ([`Shape::fixed_points`]), in a fixed-size array.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedPoints {
    points: [Vector3<f64>; MAX_FIXED_POINTS],
    len: usize,
}

impl FixedPoints {
    /// The points, body frame, m.
    pub fn as_slice(&self) -> &[Vector3<f64>] {
        &self.points[..self.len]
    }
}

impl Shape {
    /// The shape of a (validated) scene's object.
    pub fn from_scene(s: &Scene) -> Self {
        s.object_shape()
    }

    /// Closest point of the surface to the body-frame point `p`, its outward normal (body
    /// frame) and the signed distance (negative inside).
    pub fn surface_point(&self, p: &Vector3<f64>) -> SurfacePoint {
        match self {
            Shape::Box { half } => shape_box::surface_point(half, p),
            Shape::Cylinder {
                radius,
                half_height,
            } => shape_cylinder::surface_point(*radius, *half_height, p),
            Shape::Sphere { radius } => shape_sphere::surface_point(*radius, p),
        }
    }

    /// A smooth convex stand-in for the signed distance of the body-frame point `p`, and its
    /// gradient (body frame): the largest excess over the box's faces, or over a
    /// cylinder's mantle and caps, as a soft maximum of width `round` (m), so the crease
    /// along an edge is rounded (`distance <= value <= distance + round ln 3` inside);
    /// a sphere's own distance. What the support block's edges press into: a block edge
    /// lying across one of the object's edges then feels one smooth force, not one that
    /// flips between two faces from one step to the next.
    pub fn rounded_distance(&self, p: &Vector3<f64>, round: f64) -> (f64, Vector3<f64>) {
        match self {
            Shape::Box { half } => {
                let x = Vector3::new(p.x.abs() - half.x, p.y.abs() - half.y, p.z.abs() - half.z);
                let sign = Vector3::new(1f64.copysign(p.x), 1f64.copysign(p.y), 1f64.copysign(p.z));
                let (value, w) = soft_max(&[x.x, x.y, x.z], round);
                (value, Vector3::new(w[0], w[1], w[2]).component_mul(&sign))
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let rho = p.x.hypot(p.y);
                let u = if rho > 0.0 {
                    Vector3::new(p.x / rho, p.y / rho, 0.0)
                } else {
                    Vector3::x()
                };
                let (value, w) = soft_max(&[rho - radius, p.z.abs() - half_height], round);
                (value, w[0] * u + Vector3::new(0.0, 0.0, w[1].copysign(p.z)))
            }
            Shape::Sphere { radius } => {
                let sp = shape_sphere::surface_point(*radius, p);
                (sp.distance, sp.normal)
            }
        }
    }

    /// Principal inertia of the shape filled uniformly with mass `m`, body axes, kg m^2.
    pub fn inertia(&self, m: f64) -> Vector3<f64> {
        match self {
            Shape::Box { half } => shape_box::inertia(half, m),
            Shape::Cylinder {
                radius,
                half_height,
            } => shape_cylinder::inertia(*radius, *half_height, m),
            Shape::Sphere { radius } => shape_sphere::inertia(*radius, m),
        }
    }

    /// Half the shape's extent along the body-frame unit direction `d`: how far its
    /// center of mass rests above a plane of inward normal `-d` (its support function).
    pub fn half_extent(&self, d: &Vector3<f64>) -> f64 {
        match self {
            Shape::Box { half } => shape_box::half_extent(half, d),
            Shape::Cylinder {
                radius,
                half_height,
            } => shape_cylinder::half_extent(*radius, *half_height, d),
            Shape::Sphere { radius } => *radius,
        }
    }

    /// Radius of the smallest ball about the center of mass that holds the shape, m.
    pub fn bounding_radius(&self) -> f64 {
        self.bounding_radius_squared().sqrt()
    }

    /// The square of [`Shape::bounding_radius`], m^2.
    pub fn bounding_radius_squared(&self) -> f64 {
        match self {
            Shape::Box { half } => half.norm_squared(),
            Shape::Cylinder {
                radius,
                half_height,
            } => radius * radius + half_height * half_height,
            Shape::Sphere { radius } => radius * radius,
        }
    }

    /// Volume, m^3.
    pub fn volume(&self) -> f64 {
        match self {
            Shape::Box { half } => 8.0 * half.x * half.y * half.z,
            Shape::Cylinder {
                radius,
                half_height,
            } => std::f64::consts::PI * radius * radius * 2.0 * half_height,
            Shape::Sphere { radius } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
        }
    }

    /// The largest squared distance from the body axis `axis` of a point of the shape, m^2
    /// (the moment about that axis of a unit mass is at most this).
    pub fn max_axis_distance_squared(&self, axis: usize) -> f64 {
        match self {
            Shape::Box { half } => half.norm_squared() - half[axis] * half[axis],
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                if axis == 2 {
                    radius * radius
                } else {
                    radius * radius + half_height * half_height
                }
            }
            Shape::Sphere { radius } => radius * radius,
        }
    }

    /// The contact points fixed to the body that a plane can touch: a box's 8 corners, a
    /// cylinder's rim points (`shape_cylinder::RIM_POINTS` per rim, so that it stands on a
    /// face), none for a sphere. With [`Shape::deepest_points`], the support geometry of
    /// the shape against a plane.
    pub fn fixed_points(&self) -> FixedPoints {
        let mut points = [Vector3::zeros(); MAX_FIXED_POINTS];
        let len = match self {
            Shape::Box { half } => {
                points[..8].copy_from_slice(&shape_box::corners(half));
                8
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let rims = shape_cylinder::rim_points(*radius, *half_height);
                points[..rims.len()].copy_from_slice(&rims);
                rims.len()
            }
            Shape::Sphere { .. } => 0,
        };
        FixedPoints { points, len }
    }

    /// The points of the shape deepest along the body-frame unit direction `down` (into a
    /// plane of inward normal `down`) that [`Shape::fixed_points`] does not already hold,
    /// each with a depth correction (m, added to its own penetration): none for a box (its
    /// corners), the lowest point for a sphere, the lowest point of each rim for a
    /// cylinder (near level, rounded: see `shape_cylinder`). Written into `out`; returns
    /// how many.
    pub fn deepest_points(&self, down: &Vector3<f64>, out: &mut [(Vector3<f64>, f64); 2]) -> usize {
        match self {
            Shape::Box { .. } => 0,
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                *out = shape_cylinder::deepest(*radius, *half_height, down);
                2
            }
            Shape::Sphere { radius } => {
                out[0] = shape_sphere::deepest(*radius, down);
                1
            }
        }
    }

    /// How the shape rests on a plane, for the step checks: the most contact points that
    /// touch a plane at once (a box's 4 corners of a face; a cylinder's rim points of a cap
    /// and the rim's deepest point; a sphere's one point), and the largest mobility
    /// `1/m + lever^2 / I` of one along its normal, 1/kg, of a body of mass `m` and
    /// principal inertia `inertia` (the bounce, or the rocking about a body axis i with
    /// the lever across it: a box's half edges, a cylinder's radius on a cap and half
    /// height on its side; a sphere's normal passes through its center).
    pub fn resting_contacts(&self, m: f64, inertia: &Vector3<f64>) -> (f64, f64) {
        let mut inv = 1.0 / m;
        match self {
            Shape::Box { half } => {
                for i in 0..3 {
                    for j in (0..3).filter(|&j| j != i) {
                        inv = inv.max(half[j] * half[j] / inertia[i]);
                    }
                }
                (4.0, inv)
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let lever = radius.max(*half_height);
                for i in 0..2 {
                    inv = inv.max(lever * lever / inertia[i]);
                }
                ((shape_cylinder::RIM_POINTS + 1) as f64, inv)
            }
            Shape::Sphere { .. } => (1.0, inv),
        }
    }
}

/// `s ln sum exp(x_i / s)` of up to 3 values and its gradient (the softmax weights), in
/// the overflow-free form.
fn soft_max(x: &[f64], s: f64) -> (f64, [f64; 3]) {
    let m = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut w = [0.0; 3];
    let mut sum = 0.0;
    for (wi, xi) in w.iter_mut().zip(x) {
        *wi = ((xi - m) / s).exp();
        sum += *wi;
    }
    for wi in &mut w {
        *wi /= sum;
    }
    (m + s * sum.ln(), w)
}

/// A rigid body with its shape, its state and the force accumulators of the current step.
#[derive(Debug, Clone)]
pub struct RigidObject {
    /// the shape, body frame
    pub shape: Shape,
    /// the shape's body-fixed contact points (cached from `shape`)
    points: FixedPoints,
    /// mass, kg
    pub mass: f64,
    /// principal inertia about the center of mass, body axes, kg m^2
    pub inertia: Vector3<f64>,
    /// friction coefficient
    pub mu: f64,
    /// center of mass, world, m
    pub x: Vector3<f64>,
    /// orientation, body to world
    pub rot: UnitQuaternion<f64>,
    /// linear velocity of the center of mass, world, m/s
    pub v: Vector3<f64>,
    /// angular momentum about the center of mass, world, kg m^2/s
    pub l: Vector3<f64>,
    /// accumulated force of this step, world, N
    force: Vector3<f64>,
    /// accumulated torque about the center of mass of this step, world, N m
    torque: Vector3<f64>,
}

impl RigidObject {
    /// The object of a scene, at its initial pose, at rest.
    pub fn from_scene(s: &Scene) -> Self {
        let o = &s.object;
        let mut body = Self::new(
            s.object_shape(),
            s.object_mass(),
            Vector3::from(s.object_inertia()),
            o.mu,
        );
        body.x = Vector3::from(o.position);
        body.rot = UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]);
        body
    }

    /// A body of `shape`, mass `mass`, principal inertia `inertia` and friction `mu`, at
    /// rest at the world origin.
    pub fn new(shape: Shape, mass: f64, inertia: Vector3<f64>, mu: f64) -> Self {
        Self {
            shape,
            points: shape.fixed_points(),
            mass,
            inertia,
            mu,
            x: Vector3::zeros(),
            rot: UnitQuaternion::identity(),
            v: Vector3::zeros(),
            l: Vector3::zeros(),
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
        }
    }

    /// The shape's body-fixed contact points, body frame ([`Shape::fixed_points`]).
    pub fn fixed_points(&self) -> &[Vector3<f64>] {
        self.points.as_slice()
    }

    /// World inertia about the center of mass, `R I_b R^T`.
    pub fn world_inertia(&self) -> Matrix3<f64> {
        let r = self.rot.to_rotation_matrix();
        r.matrix() * Matrix3::from_diagonal(&self.inertia) * r.matrix().transpose()
    }

    /// Angular velocity, world, rad/s: `omega = R I_b^-1 R^T L`.
    pub fn omega(&self) -> Vector3<f64> {
        let lb = self.rot.inverse_transform_vector(&self.l);
        self.rot.transform_vector(&lb.component_div(&self.inertia))
    }

    /// Pose as an isometry, body to world.
    pub fn pose(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(Translation3::from(self.x), self.rot)
    }

    /// World position of the body-frame point `sigma` ((2.109), (2.115)).
    pub fn point(&self, sigma: &Vector3<f64>) -> Vector3<f64> {
        self.x + self.rot.transform_vector(sigma)
    }

    /// World velocity of the world point `p` fixed to the body, (2.112).
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.v + self.omega().cross(&(p - self.x))
    }

    /// Applies a world force at the world point `p` (wrench reduction to the center of
    /// mass, one block of (2.8) / (2.119)).
    pub fn apply(&mut self, p: &Vector3<f64>, f: &Vector3<f64>) {
        self.force += f;
        self.torque += (p - self.x).cross(f);
    }

    /// The force accumulated so far in this step, world, N.
    pub fn accumulated_force(&self) -> Vector3<f64> {
        self.force
    }

    /// Kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.mass * self.v.norm_squared() + 0.5 * self.l.dot(&self.omega())
    }

    /// Closest point of the surface to the body-frame point `p`, its outward normal (body
    /// frame) and the signed distance (negative inside), [`Shape::surface_point`].
    pub fn surface_point(&self, p: &Vector3<f64>) -> SurfacePoint {
        self.shape.surface_point(p)
    }

    /// How far the center of mass rests above a surface of world normal `up` (unit):
    /// the shape's half extent along `up` at the current orientation.
    pub fn half_extent_along(&self, up: &Vector3<f64>) -> f64 {
        self.shape
            .half_extent(&self.rot.inverse_transform_vector(up))
    }

    /// One step of (2.9) with the accumulated forces plus gravity; clears the accumulators.
    ///
    /// Kick-drift: the momenta get the impulses of the current forces, then the pose moves
    /// with them. The rotation is the free-rigid-body flow split into exact rotations about
    /// the principal axes (Strang splitting, axes 1-2-3-2-1, Dullweber-Leimkuhler-McLachlan
    /// 1997): each piece keeps `L` and its own part of the kinetic energy exactly, so the
    /// energy error stays bounded instead of drifting as with `R = exp([omega dt]) R`.
    pub fn integrate(&mut self, gravity: &Vector3<f64>, dt: f64) {
        self.v += dt * (self.force / self.mass + gravity);
        self.l += dt * self.torque;
        self.x += dt * self.v;
        // the body-frame momentum, turned along with the frame by each piece (L itself
        // stays: the drift is torque-free)
        let mut pi = self.rot.inverse_transform_vector(&self.l);
        let mut turn = UnitQuaternion::identity();
        for (axis, h) in [(0, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5)] {
            let theta = pi[axis] / self.inertia[axis] * h * dt;
            let (q, sin, cos) = principal_rotation(axis, theta);
            turn *= q;
            // R' = R Rot(e, theta): pi' = Rot(e, -theta) pi
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            (pi[a], pi[b]) = (cos * pi[a] + sin * pi[b], cos * pi[b] - sin * pi[a]);
        }
        self.rot *= turn;
        self.rot.renormalize_fast();
        self.force = Vector3::zeros();
        self.torque = Vector3::zeros();
    }
}

/// The rotation by `theta` about body axis `axis` as a unit quaternion
/// `(cos(theta/2), sin(theta/2) e)`, with `sin theta` and `cos theta`. A step turns the body
/// by far less than 0.1 rad, where the half angle's sine and cosine come from a short
/// series (`fast_tree`'s angle step, exact to round-off there) instead of a libm call.
fn principal_rotation(axis: usize, theta: f64) -> (UnitQuaternion<f64>, f64, f64) {
    let half = 0.5 * theta;
    let (s, c) = if half.abs() <= crate::fast_tree::MAX_STEP {
        crate::fast_tree::advance_sin_cos(0.0, 1.0, half)
    } else {
        half.sin_cos()
    };
    let mut v = Vector3::zeros();
    v[axis] = s;
    let q = UnitQuaternion::new_unchecked(nalgebra::Quaternion::from_parts(c, v));
    (q, 2.0 * s * c, c * c - s * s)
}

#[cfg(test)]
mod tests;
