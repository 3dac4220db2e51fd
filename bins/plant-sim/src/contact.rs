//! Fingertip-object contacts: the quasi-rigid spring-damper point contact of Section 2.5.1,
//! (2.108)-(2.119), with engagement, release, friction-cone monitoring and slip.
//!
//! While engaged, a contact ties the fingertip contact point `P_f` to a point `P_o` fixed on
//! the object (body-frame `sigma`, chosen at engagement as the point of the object's surface
//! closest to the fingertip, through its shape (`object::Shape::surface_point`), and then
//! kept, as the thesis requires). The force on the finger
//! is (2.108) `F = k (P_o - P_f) + b v_{P_o/p_f}` with the relative velocity of (2.113); the
//! finger feels it through `m_c = J_L^T F` (2.117), the object gets `-F` (2.118) at `P_o`,
//! i.e. the wrench `J_b^T F^(o)` of (2.119).
//!
//! Contact life cycle (what the thesis leaves to the simulation):
//! * **engage** when not commanded open and the fingertip is within the capture distance of
//!   the object surface (signed distance `<= capture`), or touches it (`<= 0`) after a loss;
//! * **release** when commanded open (no slip counted);
//! * **monitor**: the friction-cone margin is `atan(mu) - angle(F^(o), -n)` with `n` the
//!   outward surface normal at `P_o`; once the contact has pushed inside the cone
//!   (it is *armed*), entering a state with negative margin counts one slip event;
//! * **slip** (force outside the cone while pushing): the anchor `sigma` slides to the
//!   surface point under the fingertip, dropping the tangential stretch;
//! * **loss** (force pulls): a fingertip cannot pull, so the contact is released; it
//!   re-engages only once the fingertip has left the capture zone or presses on the surface.

use nalgebra::Vector3;

use crate::object::RigidObject;

/// Constants of the fingertip contact model.
#[derive(Debug, Clone, PartialEq)]
pub struct TipContactParams {
    /// spring constant k of (2.108), N/m
    pub k: f64,
    /// damper constant b of (2.108), N s/m
    pub b: f64,
    /// capture distance, m
    pub capture: f64,
    /// forces below this do not arm the contact nor count as pulling, N
    pub force_floor: f64,
}

/// Kinematic state of a fingertip contact point, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipState {
    /// position of P_f, m, (2.109)
    pub p: Vector3<f64>,
    /// velocity of P_f, m/s, (2.114)
    pub v: Vector3<f64>,
    /// angular velocity of the fingertip frame, rad/s, (2.116)
    pub w: Vector3<f64>,
}

/// One fingertip contact.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TipContact {
    /// engaged (the spring-damper acts)
    pub engaged: bool,
    /// the object point P_o, body frame, m
    pub sigma: Vector3<f64>,
    /// outward surface normal at P_o, body frame
    pub normal: Vector3<f64>,
    /// the contact has pushed inside its cone since it engaged
    pub armed: bool,
    /// the force is outside the cone (or pulls) in the current step
    pub violating: bool,
    /// after a loss: the fingertip must leave the capture zone or press before re-engaging
    pub must_leave: bool,
    /// slip events counted so far
    pub slips: u64,
    /// force on the finger F_c^(f), world, N (zero when not engaged)
    pub force: Vector3<f64>,
    /// friction-cone margin `atan(mu) - angle(F^(o), -n)`, rad (`atan(mu)` when not engaged)
    pub margin: f64,
    /// `(mu, atan mu)` of the last update (saves a libm call per step)
    cone: (f64, f64),
}

/// (2.113): velocity of P_o relative to the fingertip frame, all in world.
pub fn relative_velocity(body: &RigidObject, p_o: &Vector3<f64>, tip: &TipState) -> Vector3<f64> {
    let r_o_b = p_o - body.x; // (2.115): R sigma
    let r_o_f = p_o - tip.p;
    body.v - tip.v + body.omega().cross(&r_o_b) - tip.w.cross(&r_o_f)
}

/// (2.108): the contact force on the finger.
pub fn contact_force(
    params: &TipContactParams,
    body: &RigidObject,
    p_o: &Vector3<f64>,
    tip: &TipState,
) -> Vector3<f64> {
    params.k * (p_o - tip.p) + params.b * relative_velocity(body, p_o, tip)
}

/// Friction-cone margin of a force `f_obj` on the object at a surface of outward normal `n`
/// (world): `atan(mu)` minus the angle between the force and the inward normal, rad.
/// Negative when outside the cone or pulling.
pub fn cone_margin(f_obj: &Vector3<f64>, n: &Vector3<f64>, mu: f64) -> f64 {
    margin_in_cone(f_obj, n, mu.atan())
}

/// [`cone_margin`] for the cone of half angle `half` (`atan(mu)`), rad.
fn margin_in_cone(f_obj: &Vector3<f64>, n: &Vector3<f64>, half: f64) -> f64 {
    let norm = f_obj.norm();
    if norm == 0.0 {
        return half;
    }
    let c = (-f_obj.dot(n) / norm).clamp(-1.0, 1.0);
    half - c.acos()
}

impl TipContact {
    /// The friction cone's half angle `atan(mu)`, rad.
    fn cone_half_angle(&mut self, mu: f64) -> f64 {
        if self.cone.0 != mu {
            self.cone = (mu, mu.atan());
        }
        self.cone.1
    }

    /// Updates engagement and computes the force of this step; applies `-F` to the body
    /// (2.118)-(2.119) and returns `F` on the finger (world; to be mapped by (2.117)).
    pub fn update(
        &mut self,
        params: &TipContactParams,
        open: bool,
        body: &mut RigidObject,
        tip: &TipState,
    ) -> Vector3<f64> {
        let local = body.rot.inverse_transform_vector(&(tip.p - body.x));
        let sp = body.surface_point(&local);
        let (closest, normal, dist) = (sp.point, sp.normal, sp.distance);
        if dist > params.capture {
            self.must_leave = false;
        }
        if open {
            self.engaged = false;
        } else if !self.engaged && (dist <= 0.0 || (!self.must_leave && dist <= params.capture)) {
            self.engaged = true;
            self.armed = false;
            self.violating = false;
            self.sigma = closest;
            self.normal = normal;
        }
        if !self.engaged {
            self.force = Vector3::zeros();
            self.margin = self.cone_half_angle(body.mu);
            self.violating = false;
            return self.force;
        }
        let mut p_o = body.point(&self.sigma);
        let mut f = contact_force(params, body, &p_o, tip);
        let n = body.rot.transform_vector(&self.normal);
        let half = self.cone_half_angle(body.mu);
        let margin = margin_in_cone(&(-f), &n, half);
        let pushing = f.dot(&n) > 0.0; // on the finger, along the outward normal
        let big = f.norm() > params.force_floor;
        if margin >= 0.0 && big {
            self.armed = true;
        }
        let violating = self.armed && big && margin < 0.0;
        if violating && !self.violating {
            self.slips += 1;
        }
        self.violating = violating;
        if violating && !pushing {
            // loss: a fingertip cannot pull
            self.engaged = false;
            self.must_leave = true;
            self.force = Vector3::zeros();
            self.margin = margin;
            return self.force;
        }
        if violating {
            // slip: the anchor slides under the fingertip
            self.sigma = closest;
            self.normal = normal;
            p_o = body.point(&self.sigma);
            f = contact_force(params, body, &p_o, tip);
        }
        body.apply(&p_o, &(-f));
        self.force = f;
        self.margin = margin;
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn body() -> RigidObject {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
        let s = crate::scene::Scene::load(&path).expect("scene");
        let mut b = RigidObject::from_scene(&s);
        b.x = Vector3::zeros();
        b.rot = UnitQuaternion::identity();
        b
    }

    /// The thesis box's half edge along x.
    fn half_x(b: &RigidObject) -> f64 {
        b.shape.half_extent(&Vector3::x())
    }

    fn params() -> TipContactParams {
        TipContactParams {
            k: 2000.0,
            b: 2.0,
            capture: 1e-3,
            force_floor: 1e-3,
        }
    }

    fn at(p: Vector3<f64>) -> TipState {
        TipState {
            p,
            v: Vector3::zeros(),
            w: Vector3::zeros(),
        }
    }

    #[test]
    fn relative_velocity_of_a_rigidly_attached_point_is_zero() {
        // (2.113): if the fingertip frame moves with the body, P_o does not move relative to it
        let mut b = body();
        b.v = Vector3::new(0.1, -0.2, 0.3);
        b.l = Vector3::new(1e-3, 2e-4, -5e-4);
        let w = b.omega();
        let p_o = b.point(&Vector3::new(half_x(&b), 0.01, -0.02));
        let p_f = p_o + Vector3::new(0.003, 0.0, 0.001);
        let tip = TipState {
            p: p_f,
            v: b.point_velocity(&p_f),
            w,
        };
        assert!(relative_velocity(&b, &p_o, &tip).norm() < 1e-15);
    }

    #[test]
    fn pressing_engages_pushes_and_stays_in_the_cone() {
        let mut b = body();
        let mut c = TipContact::default();
        let h = half_x(&b);
        // far away: nothing
        assert_eq!(
            c.update(
                &params(),
                false,
                &mut b,
                &at(Vector3::new(h + 0.01, 0.0, 0.0))
            ),
            Vector3::zeros()
        );
        assert!(!c.engaged);
        // 1 mm inside the +x face, pressing along -x: engages at the surface point and pushes
        let f = c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h - 1e-3, 0.0, 0.0)),
        );
        assert!(c.engaged);
        assert!((f - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12, "{f}");
        assert!((c.margin - 0.6f64.atan()).abs() < 1e-12);
        assert!(c.armed && c.slips == 0);
        assert!(
            (b.accumulated_force() + f).norm() < 1e-15,
            "object gets -F (2.118)"
        );
        // commanded open releases without a slip
        c.update(
            &params(),
            true,
            &mut b,
            &at(Vector3::new(h - 1e-3, 0.0, 0.0)),
        );
        assert!(!c.engaged && c.slips == 0 && c.force == Vector3::zeros());
    }

    #[test]
    fn tangential_force_beyond_the_cone_is_a_slip() {
        let mut b = body();
        let mut c = TipContact::default();
        let h = half_x(&b);
        c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h - 1e-3, 0.0, 0.0)),
        );
        // drag the tip along y by 2 mm: tangential 4 N against normal 2 N, mu = 0.6
        let f = c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h - 1e-3, 2e-3, 0.0)),
        );
        assert_eq!(c.slips, 1);
        assert!(c.margin < 0.0);
        assert!(c.engaged, "a pushing contact slides, it is not lost");
        assert!(f.y.abs() < 1e-12, "the anchor slid under the tip: {f}");
        // staying violated is the same event; coming back inside and out again is a new one
        c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h - 1e-3, 2e-3, 0.0)),
        );
        assert_eq!(c.slips, 1);
    }

    #[test]
    fn pulling_loses_the_contact_and_counts_a_slip() {
        let mut b = body();
        let mut c = TipContact::default();
        let h = half_x(&b);
        c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h - 1e-3, 0.0, 0.0)),
        );
        // retract 0.5 mm outside the surface: the spring would pull
        let f = c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h + 5e-4, 0.0, 0.0)),
        );
        assert_eq!(c.slips, 1);
        assert!(!c.engaged && f == Vector3::zeros());
        // still within capture distance: no re-engagement until it leaves or presses
        c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h + 5e-4, 0.0, 0.0)),
        );
        assert!(!c.engaged);
        c.update(
            &params(),
            false,
            &mut b,
            &at(Vector3::new(h - 1e-4, 0.0, 0.0)),
        );
        assert!(c.engaged);
    }

    #[test]
    fn cone_margin_angles() {
        let n = Vector3::z();
        let mu: f64 = 0.5;
        assert!((cone_margin(&Vector3::new(0.0, 0.0, -1.0), &n, mu) - mu.atan()).abs() < 1e-15);
        let m = cone_margin(&Vector3::new(1.0, 0.0, -1.0), &n, mu);
        assert!((m - (mu.atan() - std::f64::consts::FRAC_PI_4)).abs() < 1e-12);
        assert!(cone_margin(&Vector3::new(0.0, 0.0, 1.0), &n, mu) < -1.0);
    }
}
