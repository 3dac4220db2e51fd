//! The manipulated box and its world: rigid-body dynamics (2.9) and the unilateral contacts
//! of its 8 corners with the table top and the top face of the support block.
//!
//! The body state is position `x`, orientation `R` (a unit quaternion), linear velocity `v`
//! and the *angular momentum* `L` about the center of mass, all in world <0>. (2.9) at the
//! center of mass is `m vdot = f + m g`, `Ldot = tau` with `omega = R I_b^-1 R^T L`, so the
//! gyroscopic term `omega x I omega` of the velocity form is carried exactly by the
//! momentum form. Integration is semi-implicit Euler: momenta from the forces at the
//! current pose, then `x += dt v` and the strapdown equation (2.3) integrated on the
//! rotation group by a symplectic splitting (see [`RigidBox::integrate`]).
//!
//! Corner contacts are penalty spring-dampers along the surface normal (clamped so they
//! never pull) with regularized Coulomb friction `f_t = -mu N v_t / sqrt(|v_t|^2 + v_s^2)`.

use nalgebra::{Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::scene::Scene;

/// A rigid box with its state and the force accumulators of the current step.
#[derive(Debug, Clone)]
pub struct RigidBox {
    /// half edge lengths, body axes, m
    pub half: Vector3<f64>,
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

impl RigidBox {
    /// The box of a scene, at its initial pose, at rest.
    pub fn from_scene(s: &Scene) -> Self {
        let o = &s.object;
        Self {
            half: Vector3::from(o.size) * 0.5,
            mass: s.object_mass(),
            inertia: Vector3::from(s.object_inertia()),
            mu: o.mu,
            x: Vector3::from(o.position),
            rot: UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
            v: Vector3::zeros(),
            l: Vector3::zeros(),
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
        }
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

    /// Closest point of the box surface to the body-frame point `p`, its outward face
    /// normal (body frame) and the signed distance (negative inside).
    pub fn surface_point(&self, p: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, f64) {
        let h = self.half;
        let out = Vector3::new(p.x.abs() - h.x, p.y.abs() - h.y, p.z.abs() - h.z);
        let axis = out.imax();
        let sign = if p[axis] >= 0.0 { 1.0 } else { -1.0 };
        let mut n = Vector3::zeros();
        n[axis] = sign;
        if out.max() > 0.0 {
            let c = Vector3::new(
                p.x.clamp(-h.x, h.x),
                p.y.clamp(-h.y, h.y),
                p.z.clamp(-h.z, h.z),
            );
            (c, n, (p - c).norm())
        } else {
            let mut c = *p;
            c[axis] = sign * h[axis];
            (c, n, out[axis])
        }
    }
}

/// The rotation by `theta` about body axis `axis` as a unit quaternion
/// `(cos(theta/2), sin(theta/2) e)`, with `sin theta` and `cos theta`. A step turns the box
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

/// Table and support block with the corner contact constants.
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
    /// corner normal stiffness, N/m
    pub k: f64,
    /// corner normal damping, N s/m
    pub b: f64,
    /// Coulomb regularization velocity, m/s
    pub v_slip: f64,
}

/// Which surface a corner touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// the table top
    Table,
    /// the top face of the support block
    Support,
}

impl Ground {
    /// The ground of a scene.
    pub fn from_scene(s: &Scene) -> Self {
        Self {
            table_z: s.table.height,
            support_center: Point3::from(s.support.position),
            support_rot: UnitQuaternion::from_euler_angles(0.0, 0.0, s.support.yaw),
            support_half: Vector3::from(s.support.size) * 0.5,
            k: s.contact.ground_stiffness,
            b: s.contact.ground_damping,
            v_slip: s.contact.slip_velocity,
        }
    }

    /// Penetration depth (> 0 in contact) of the world point `p` and the surface it is in.
    pub fn penetration(&self, p: &Vector3<f64>) -> Option<(f64, Surface)> {
        let to_support = self.support_rot.to_rotation_matrix().matrix().transpose();
        self.penetration_in(&to_support, p)
    }

    /// [`Ground::penetration`] with the world-to-support rotation given (computed once for
    /// the eight corners).
    fn penetration_in(
        &self,
        to_support: &Matrix3<f64>,
        p: &Vector3<f64>,
    ) -> Option<(f64, Surface)> {
        let local = to_support * (p - self.support_center.coords);
        let h = self.support_half;
        if local.x.abs() <= h.x && local.y.abs() <= h.y && local.z.abs() <= h.z {
            return Some((h.z - local.z, Surface::Support));
        }
        let d = self.table_z - p.z;
        (d > 0.0).then_some((d, Surface::Table))
    }

    /// Applies the 8 corner contact forces to `body`; returns how many corners touch.
    pub fn apply_contacts(&self, body: &mut RigidBox) -> usize {
        let n = Vector3::z();
        let w = body.omega();
        let r = *body.rot.to_rotation_matrix().matrix();
        let to_support = self.support_rot.to_rotation_matrix().matrix().transpose();
        let mut touching = 0;
        for c in 0..8 {
            let s = Vector3::new(
                if c & 1 == 0 { -1.0 } else { 1.0 },
                if c & 2 == 0 { -1.0 } else { 1.0 },
                if c & 4 == 0 { -1.0 } else { 1.0 },
            )
            .component_mul(&body.half);
            let p = body.x + r * s;
            let Some((depth, _)) = self.penetration_in(&to_support, &p) else {
                continue;
            };
            let vp = body.v + w.cross(&(p - body.x));
            let vn = vp.dot(&n);
            let normal = (self.k * depth - self.b * vn).max(0.0);
            if normal == 0.0 {
                continue;
            }
            touching += 1;
            let vt = vp - vn * n;
            let ft =
                -body.mu * normal / (vt.norm_squared() + self.v_slip * self.v_slip).sqrt() * vt;
            body.apply(&p, &(normal * n + ft));
        }
        touching
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn principal_rotations_are_those_of_axis_and_angle() {
        for axis in 0..3 {
            let mut e = Vector3::zeros();
            e[axis] = 1.0;
            let e = nalgebra::Unit::new_unchecked(e);
            for theta in [0.0, 1e-6, -3e-4, 0.02, -0.099, 0.1, 0.5, -2.0] {
                let (a, sin, cos) = principal_rotation(axis, theta);
                let b = UnitQuaternion::from_axis_angle(&e, theta);
                assert!((a.coords - b.coords).amax() < 1e-16, "{axis} {theta}");
                assert!((sin - theta.sin()).abs() < 1e-15 && (cos - theta.cos()).abs() < 1e-15);
            }
        }
    }

    fn scene() -> Scene {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
        Scene::load(&path).expect("thesis scene")
    }

    fn run(
        body: &mut RigidBox,
        ground: Option<&Ground>,
        g: Vector3<f64>,
        dt: f64,
        steps: usize,
        mut f: impl FnMut(&RigidBox),
    ) {
        for _ in 0..steps {
            if let Some(gr) = ground {
                gr.apply_contacts(body);
            }
            body.integrate(&g, dt);
            f(body);
        }
    }

    #[test]
    fn object_left_on_the_table_stays_at_rest() {
        let s = scene();
        let mut body = RigidBox::from_scene(&s);
        body.x.z = s.table.height + body.half.z;
        body.rot = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3);
        let (x0, r0) = (body.x, body.rot);
        let ground = Ground::from_scene(&s);
        let g = Vector3::from(s.sim.gravity);
        let (mut dx, mut dr) = (0.0f64, 0.0f64);
        run(&mut body, Some(&ground), g, s.dt(), 100_000, |b| {
            dx = dx.max((b.x - x0).norm());
            dr = dr.max(b.rot.angle_to(&r0));
        });
        assert!(dx < 1e-4, "moved {dx} m");
        assert!(dr < 1e-3, "turned {dr} rad");
        // and it is really held by the table: it sank by about m g / (4 k)
        let sink = x0.z - body.x.z;
        let expect = body.mass * 9.81 / (4.0 * ground.k);
        assert!(
            (sink - expect).abs() < 0.05 * expect,
            "sink {sink} vs {expect}"
        );
    }

    #[test]
    fn dropped_object_falls_with_g() {
        let s = scene();
        let mut body = RigidBox::from_scene(&s);
        body.x.z = s.table.height + 0.5;
        body.l = Vector3::new(0.001, -0.002, 0.003);
        let z0 = body.x.z;
        let ground = Ground::from_scene(&s);
        let g = Vector3::from(s.sim.gravity);
        let dt = s.dt();
        let steps = 2000; // 0.2 s, still in the air
        run(&mut body, Some(&ground), g, dt, steps, |_| {});
        let t = steps as f64 * dt;
        let fall = z0 - body.x.z;
        assert!(
            (fall - 0.5 * 9.81 * t * t).abs() < 1e-3 * fall + 1e-4 * t,
            "fell {fall}"
        );
        assert!((body.v.z + 9.81 * t).abs() < 1e-9, "vz {}", body.v.z);
        // then it lands and comes to rest on the table
        run(&mut body, Some(&ground), g, dt, 30_000, |_| {});
        assert!(body.v.norm() < 1e-3, "still moving {}", body.v.norm());
        assert!(
            (body.x.z - (s.table.height + body.half.z)).abs() < 1e-3 || body.x.z > s.table.height,
            "z {}",
            body.x.z
        );
    }

    #[test]
    fn object_on_the_support_rests_on_its_top() {
        let s = scene();
        let mut body = RigidBox::from_scene(&s);
        let top = s.support.position[2] + s.support.size[2] / 2.0;
        body.x = Vector3::new(
            s.support.position[0],
            s.support.position[1],
            top + body.half.z + 0.01,
        );
        let ground = Ground::from_scene(&s);
        run(
            &mut body,
            Some(&ground),
            Vector3::from(s.sim.gravity),
            s.dt(),
            20_000,
            |_| {},
        );
        assert!(
            (body.x.z - body.half.z - top).abs() < 1e-4,
            "z {} top {top}",
            body.x.z
        );
    }

    #[test]
    fn free_tumbling_conserves_energy_and_momentum() {
        let s = scene();
        let mut body = RigidBox::from_scene(&s);
        body.inertia = Vector3::new(1e-4, 2e-4, 2.5e-4);
        body.l = Vector3::new(1e-3, 2e-3, -5e-4); // near the unstable middle axis
        body.v = Vector3::new(0.1, 0.0, 0.0);
        let (e0, l0) = (body.kinetic_energy(), body.l);
        let mut worst = 0.0f64;
        run(&mut body, None, Vector3::zeros(), s.dt(), 100_000, |b| {
            worst = worst.max((b.kinetic_energy() - e0).abs() / e0);
        });
        assert!(worst < 1e-3, "energy drift {worst}");
        assert!((body.l - l0).norm() < 1e-15);
    }

    #[test]
    fn surface_point_inside_and_outside() {
        let s = scene();
        let body = RigidBox::from_scene(&s);
        let h = body.half;
        let (c, n, d) = body.surface_point(&Vector3::new(h.x + 0.01, 0.0, 0.0));
        assert!(
            (c - Vector3::new(h.x, 0.0, 0.0)).norm() < 1e-15
                && n == Vector3::x()
                && (d - 0.01).abs() < 1e-15
        );
        let (c, n, d) = body.surface_point(&Vector3::new(0.0, 0.0, -h.z + 0.002));
        assert!((c.z + h.z).abs() < 1e-15 && n == -Vector3::z() && (d + 0.002).abs() < 1e-15);
    }
}
