//! The object's world: the table top (a plane) and the support block (a solid box lying on
//! it, turned about world z), and the object's penalty contacts with them.
//!
//! Contact points, each a spring-damper along its normal (clamped so it never pulls) with
//! regularized Coulomb friction `f_t = -mu N v_t / sqrt(|v_t|^2 + v_s^2)` in the tangent
//! plane of that normal, its slope held within what the explicit step keeps stable (see
//! [`Ground::apply_contacts`]):
//! * the shape's body-fixed points ([`Shape::fixed_points`]: a box's corners, a cylinder's
//!   rim points) and its deepest points along `-z` ([`Shape::deepest_points`]: a sphere's
//!   lowest point, the lowest point of each of a cylinder's rims, rounded where the rim is
//!   level), against the table and the block;
//! * the shape's deepest points towards each side face of the block, against the block;
//! * the block's top edges against the object: per edge, the point of the edge deepest
//!   inside the object (by the object's signed distance with its edges rounded,
//!   [`Shape::rounded_distance`], convex along the edge, minimized by golden section),
//!   pushed out along that distance's gradient (the object's surface normal away from its
//!   edges), so an object lying over the block's edge does not sink into it.
//!
//! A point inside the block is pushed out through the face of least penetration (that
//! face's normal; the top face wins a tie, the bottom face counts only when the block does
//! not stand on the table), so the depth grows from zero wherever a point enters. Each
//! spring's force is the gradient of its energy `k d^2 / 2` for the fixed points, the
//! deepest points on the face they are deepest for, and the edge points (their depth is a
//! minimum over the free point, so its drift does not count); [`Ground::elastic_energy`]
//! sums those energies. Where a potential has a crease (a block edge across an object's
//! edge, a level cylinder rim), it is rounded: a force that flipped direction from step to
//! step across the crease would pump energy into the explicit step.

use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3};

use super::{MAX_FIXED_POINTS, RigidObject, Shape};
use crate::scene::Scene;

/// Golden-section iterations along a block edge: the bracket shrinks to `0.618^n` of the
/// edge.
const EDGE_ITERATIONS: usize = 40;

/// Width of the soft maximum that rounds the object's edges against the block's edges
/// ([`Shape::rounded_distance`]), m: small against any allowed object, wide against what
/// a point travels in one step once the impact is over.
const EDGE_ROUNDING: f64 = 5e-4;

/// Weight of the squared distance from the object's center added to the rounded distance
/// while searching an edge, 1/m: where an object's face lies flat on the edge, the depth is
/// the same all along it, and this picks the point nearest the center of mass (a shift of
/// the depth of at most this times the squared bounding radius).
const EDGE_CENTERING: f64 = 1e-3;

/// Most contact points at one step: the fixed points, two deepest points towards the
/// table and towards each of the 4 side faces, one point per top edge.
const MAX_CONTACTS: usize = MAX_FIXED_POINTS + 2 + 4 * 2 + 4;

/// Table and support block with the contact constants.
#[derive(Debug, Clone)]
pub struct Ground {
    /// table top height, world z, m
    pub table_z: f64,
    /// support block center, world, m
    pub support_center: Point3<f64>,
    /// support block rotation about world z
    pub support_rot: UnitQuaternion<f64>,
    /// support half edge lengths, m
    pub support_half: Vector3<f64>,
    /// contact normal stiffness, N/m
    pub k: f64,
    /// contact normal damping, N s/m
    pub b: f64,
    /// Coulomb regularization velocity, m/s
    pub v_slip: f64,
    /// integration step, s (the friction's slope is held stable for it)
    pub dt: f64,
    /// world to support-block rotation
    to_support: Matrix3<f64>,
    /// world outward normals of the block's side faces, `+x, -x, +y, -y` of the block
    sides: [Vector3<f64>; 4],
    /// the block's bottom is above the table: its bottom face is a contact face too
    bottom_free: bool,
    /// the corners of the block's top face, world, in order around it
    top_corners: [Vector3<f64>; 4],
}

/// Which surface a contact point touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// the table top
    Table,
    /// a face of the support block
    Support,
    /// a top edge of the support block, inside the object
    SupportEdge,
}

/// One penetrating contact point of the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundContact {
    /// the point where the force acts, world, m
    pub point: Vector3<f64>,
    /// penetration depth, m (> 0): the spring pushes with `k depth`
    pub depth: f64,
    /// unit direction in which the contact pushes the object, world
    pub normal: Vector3<f64>,
    /// elastic energy of the spring, J (`k d^2 / 2`, with `d` the depth; for a block edge
    /// `depth` is `d` times the rounded distance's gradient norm, so the force is that
    /// energy's gradient)
    pub energy: f64,
    /// the surface touched
    pub surface: Surface,
}

/// The contact points of one step, in a fixed-size array.
#[derive(Debug, Clone)]
pub struct GroundContacts {
    list: [GroundContact; MAX_CONTACTS],
    len: usize,
}

impl GroundContacts {
    fn new() -> Self {
        Self {
            list: [GroundContact {
                point: Vector3::zeros(),
                depth: 0.0,
                normal: Vector3::z(),
                energy: 0.0,
                surface: Surface::Table,
            }; MAX_CONTACTS],
            len: 0,
        }
    }

    fn push(
        &mut self,
        point: Vector3<f64>,
        depth: f64,
        normal: Vector3<f64>,
        energy: f64,
        surface: Surface,
    ) {
        if self.len < MAX_CONTACTS {
            self.list[self.len] = GroundContact {
                point,
                depth,
                normal,
                energy,
                surface,
            };
            self.len += 1;
        }
    }

    /// The contacts, in the order they were found.
    pub fn as_slice(&self) -> &[GroundContact] {
        &self.list[..self.len]
    }
}

impl Ground {
    /// The ground of a scene.
    pub fn from_scene(s: &Scene) -> Self {
        let support_rot = UnitQuaternion::from_euler_angles(0.0, 0.0, s.support.yaw);
        let support_center = Point3::from(s.support.position);
        let support_half = Vector3::from(s.support.size) * 0.5;
        let rot = *support_rot.to_rotation_matrix().matrix();
        let (ex, ey) = (rot.column(0).into_owned(), rot.column(1).into_owned());
        let h = support_half;
        let top_corners = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .map(|(sx, sy)| support_center.coords + rot * Vector3::new(sx * h.x, sy * h.y, h.z));
        Self {
            table_z: s.table.height,
            support_center,
            support_rot,
            support_half,
            k: s.contact.ground_stiffness,
            b: s.contact.ground_damping,
            v_slip: s.contact.slip_velocity,
            dt: s.dt(),
            to_support: rot.transpose(),
            sides: [ex, -ex, ey, -ey],
            bottom_free: support_center.z - h.z > s.table.height,
            top_corners,
        }
    }

    /// Depth (> 0) and outward normal (world) of the world point `p` inside the support
    /// block, by its face of least penetration.
    fn in_support(&self, p: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let local = self.to_support * (p - self.support_center.coords);
        let h = self.support_half;
        if !(local.x.abs() <= h.x && local.y.abs() <= h.y && local.z.abs() <= h.z) {
            return None;
        }
        let mut depth = h.z - local.z;
        let mut normal = Vector3::z();
        let sides = [h.x - local.x, h.x + local.x, h.y - local.y, h.y + local.y];
        for (d, n) in sides.into_iter().zip(&self.sides) {
            if d < depth {
                depth = d;
                normal = *n;
            }
        }
        if self.bottom_free && h.z + local.z < depth {
            depth = h.z + local.z;
            normal = -Vector3::z();
        }
        Some((depth, normal))
    }

    /// Penetration depth (> 0 in contact) of the world point `p`, the outward normal of
    /// the surface there (world) and the surface: the support block if inside it, else the
    /// table if below it.
    pub fn penetration(&self, p: &Vector3<f64>) -> Option<(f64, Vector3<f64>, Surface)> {
        if let Some((d, n)) = self.in_support(p) {
            return Some((d, n, Surface::Support));
        }
        let d = self.table_z - p.z;
        (d > 0.0).then_some((d, Vector3::z(), Surface::Table))
    }

    /// Whether a ball of radius `radius` about the world point `c` reaches the block.
    fn near_support(&self, c: &Vector3<f64>, radius: f64) -> bool {
        let local = self.to_support * (c - self.support_center.coords);
        let h = self.support_half;
        let out = Vector3::new(
            (local.x.abs() - h.x).max(0.0),
            (local.y.abs() - h.y).max(0.0),
            (local.z.abs() - h.z).max(0.0),
        );
        out.norm_squared() <= radius * radius
    }

    /// Every penetrating contact point of `body` (see the module docs), in a fixed order:
    /// the fixed points, the deepest points towards the table, towards each side face,
    /// then the top edges.
    pub fn contacts(&self, body: &RigidObject) -> GroundContacts {
        let mut out = GroundContacts::new();
        let r = *body.rot.to_rotation_matrix().matrix();
        for s in body.fixed_points() {
            let p = body.x + r * s;
            if let Some((depth, n, surface)) = self.penetration(&p) {
                out.push(p, depth, n, 0.5 * self.k * depth * depth, surface);
            }
        }
        let shape = &body.shape;
        let mut deepest = [(Vector3::zeros(), 0.0); 2];
        // the body frame's view of world -z: minus the third row of R
        let down = -r.row(2).transpose();
        let n = shape.deepest_points(&down, &mut deepest);
        for (s, correction) in &deepest[..n] {
            let p = body.x + r * s;
            if let Some((depth, normal, surface)) = self.penetration(&p) {
                let depth = depth + correction;
                if depth > 0.0 {
                    out.push(p, depth, normal, 0.5 * self.k * depth * depth, surface);
                }
            }
        }
        let reach = shape.bounding_radius();
        if !self.near_support(&body.x, reach) {
            return out;
        }
        if n > 0 {
            for side in &self.sides {
                let down = -(r.transpose() * side);
                let n = shape.deepest_points(&down, &mut deepest);
                for (s, correction) in &deepest[..n] {
                    let p = body.x + r * s;
                    if let Some((depth, normal)) = self.in_support(&p) {
                        let depth = depth + correction;
                        if depth > 0.0 {
                            let energy = 0.5 * self.k * depth * depth;
                            out.push(p, depth, normal, energy, Surface::Support);
                        }
                    }
                }
            }
        }
        for e in 0..4 {
            let (a, b) = (self.top_corners[e], self.top_corners[(e + 1) % 4]);
            if let Some((p, d, grad)) = edge_contact(shape, &body.x, &r, &a, &b, reach) {
                let g = grad.norm();
                let energy = 0.5 * self.k * d * d;
                out.push(p, d * g, -grad / g, energy, Surface::SupportEdge);
            }
        }
        out
    }

    /// Elastic energy of the contact springs, `sum k d^2 / 2` over [`Ground::contacts`], J.
    pub fn elastic_energy(&self, body: &RigidObject) -> f64 {
        self.contacts(body)
            .as_slice()
            .iter()
            .map(|c| c.energy)
            .sum()
    }

    /// Power of the contact springs on `body`, `sum k d n . v_p` over [`Ground::contacts`]
    /// (`v_p` the velocity of the body's point there), W. Half a step of it corrects the
    /// energy to what the semi-implicit Euler step conserves (see the tests).
    pub fn spring_power(&self, body: &RigidObject) -> f64 {
        let w = body.omega();
        self.contacts(body)
            .as_slice()
            .iter()
            .map(|c| self.k * c.depth * c.normal.dot(&(body.v + w.cross(&(c.point - body.x)))))
            .sum()
    }

    /// Applies the contact forces of [`Ground::contacts`] to `body`; returns how many
    /// contact points push.
    ///
    /// The regularized Coulomb friction acts at low slip speed as a damper of slope
    /// `c = mu N / sqrt(|v_t|^2 + v_s^2)`; explicit in the step, that damper is stable only
    /// while `c dt w < 2` on the stiffest tangential mode (`w` the object's mobility there,
    /// added over the `n` points that push at once). Each point's slope is held at
    /// `1 / (n dt w_i)`, with `w_i = 1/m + |r_i|^2 / I_min` its mobility bound (`r_i` its
    /// lever about the center of mass), so the friction slows the slip within a step
    /// without reversing it: it never pumps energy into a resting object.
    pub fn apply_contacts(&self, body: &mut RigidObject) -> usize {
        let contacts = self.contacts(body);
        let w = body.omega();
        let mut normals = [0.0; MAX_CONTACTS];
        let mut velocities = [Vector3::zeros(); MAX_CONTACTS];
        let mut touching = 0;
        for (i, c) in contacts.as_slice().iter().enumerate() {
            let (p, n) = (&c.point, &c.normal);
            let vp = body.v + w.cross(&(p - body.x));
            let vn = vp.dot(n);
            normals[i] = (self.k * c.depth - self.b * vn).max(0.0);
            velocities[i] = vp;
            if normals[i] > 0.0 {
                touching += 1;
            }
        }
        let i_min = body.inertia.min();
        for (i, c) in contacts.as_slice().iter().enumerate() {
            let normal = normals[i];
            if normal == 0.0 {
                continue;
            }
            let (p, n, vp) = (&c.point, &c.normal, &velocities[i]);
            let vn = vp.dot(n);
            let vt = vp - vn * n;
            let mobility = 1.0 / body.mass + (p - body.x).norm_squared() / i_min;
            let stable = 1.0 / (touching as f64 * self.dt * mobility);
            let slope = (body.mu * normal / (vt.norm_squared() + self.v_slip * self.v_slip).sqrt())
                .min(stable);
            let ft = -slope * vt;
            body.apply(p, &(normal * n + ft));
        }
        touching
    }
}

/// The point of the edge `a`-`b` (world) deepest inside the object of shape `shape` at
/// `x`, `r` (body to world) by its rounded distance, if it is inside: the point, its depth
/// and the rounded distance's gradient there (world; the spring pushes the object along
/// minus it). `reach` is the shape's bounding radius (an edge farther from `x` cannot
/// touch).
fn edge_contact(
    shape: &Shape,
    x: &Vector3<f64>,
    r: &Matrix3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    reach: f64,
) -> Option<(Vector3<f64>, f64, Vector3<f64>)> {
    let ab = b - a;
    let t0 = ((x - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    if (a + t0 * ab - x).norm_squared() > reach * reach {
        return None;
    }
    let rt = r.transpose();
    let depth_at = |t: f64| {
        let q = a + t * ab - x;
        shape.rounded_distance(&(rt * q), EDGE_ROUNDING).0 + EDGE_CENTERING * q.norm_squared()
    };
    // golden section on the convex rounded distance (plus the centering) along the edge
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0, 1.0);
    let (mut c, mut d) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut fc, mut fd) = (depth_at(c), depth_at(d));
    for _ in 0..EDGE_ITERATIONS {
        if fc <= fd {
            hi = d;
            (d, fd) = (c, fc);
            c = hi - g * (hi - lo);
            fc = depth_at(c);
        } else {
            lo = c;
            (c, fc) = (d, fd);
            d = lo + g * (hi - lo);
            fd = depth_at(d);
        }
    }
    // the ends are candidates too (the minimum may sit on a corner of the block)
    let mut best = 0.5 * (lo + hi);
    let mut f = depth_at(best);
    for t in [0.0, 1.0] {
        let ft = depth_at(t);
        if ft < f {
            (best, f) = (t, ft);
        }
    }
    let p = a + best * ab;
    let (value, grad) = shape.rounded_distance(&(rt * (p - x)), EDGE_ROUNDING);
    (value < 0.0).then(|| (p, -value, r * grad))
}
