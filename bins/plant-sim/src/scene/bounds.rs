//! The plausible values of a scene and the range checks of [`Scene::validate`].
//!
//! Every physical field has a range in [`SCENE_BOUNDS`], each with the reason for it: what a
//! tabletop cell with the PUMA 260 and the DIST-Hand can physically hold (an object of 1 g
//! to 5 kg, 5 mm to 0.5 m, friction 0 to 2, gravity of norm 0 to 20 m/s^2, ...). A range
//! excludes NaN and the infinities (TOML writes `nan` and `inf`). The ranges are one table,
//! not checks spread over the code, so that each states why it is what it is, its error text
//! comes from the same literals, and a test sees that validation uses every entry. The
//! [`Checker`] looks the bounds up and names the first failure; the validation ends with the
//! object's contacts against the step (`stability`).

use handarm_dims::FINGERS;
use nalgebra::Vector3;

use super::stability::Spring;
use super::{FrictionConfig, ObjectConfig, Scene, ShapeKind};
use crate::PlantError;

/// The plausible range of one scene field: what a tabletop cell with a PUMA 260 carrying
/// the DIST-Hand (an arm payload of 2-3 kg) can physically hold. NaN and the infinities are
/// outside every range, so a range check is also the finiteness check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// dotted path of the field; the entries of a list share their list's bound
    pub field: &'static str,
    /// smallest value allowed
    pub min: f64,
    /// largest value allowed
    pub max: f64,
    /// unit of the field, of `min` and of `max`
    pub unit: &'static str,
    /// the range as an error states it, e.g. `must be within [0.001, 5] kg`
    pub reason: &'static str,
    /// why the range is what it is
    pub why: &'static str,
}

/// One [`Bound`], its error text written from the same literals so the two cannot differ.
macro_rules! bound {
    ($field:literal, [$min:literal, $max:literal] $unit:literal, $why:literal) => {
        Bound {
            field: $field,
            min: $min as f64,
            max: $max as f64,
            unit: $unit,
            reason: concat!("must be within [", $min, ", ", $max, "] ", $unit),
            why: $why,
        }
    };
    ($field:literal, norm [$min:literal, $max:literal] $unit:literal, $why:literal) => {
        Bound {
            field: $field,
            min: $min as f64,
            max: $max as f64,
            unit: $unit,
            reason: concat!("its norm must be within [", $min, ", ", $max, "] ", $unit),
            why: $why,
        }
    };
}

/// Every physical field of a scene and its plausible range, in one place.
pub const SCENE_BOUNDS: &[Bound] = &[
    bound!("sim.rate_hz", [1000, 100000] "Hz",
        "the robot's tendon and contact modes ring at krad/s: a slower step does not resolve them; a faster one is past the step's cost budget"),
    bound!("sim.tick_hz", [100, 10000] "Hz",
        "the sensor stream of the controllers (100 Hz MLC .. 1 kHz VLLC): every process rate must divide it"),
    bound!("sim.gravity", norm [0, 20] "m/s^2",
        "zero-g allowed; twice the Earth's 9.81 and more is no tabletop"),
    bound!("arm.base_position", [-5, 5] "m",
        "a tabletop cell: everything within 5 m of the world origin"),
    bound!("arm.base_rpy", [-6.3, 6.3] "rad",
        "one turn (2 pi) and a little: a larger angle is degrees written as radians"),
    bound!("arm.q0", [-6.3, 6.3] "rad",
        "one turn and a little (the plant then checks the URDF limits)"),
    bound!("arm.servo.kp", [0, 100] "N m s/rad",
        "a PUMA 260 joint gives about 1-12 N m: 100 N m s/rad saturates at 0.1 rad/s of velocity error"),
    bound!("arm.servo.ki", [0, 10000] "N m/rad",
        "integral action up to 100 times the largest kp per second"),
    bound!("arm.servo.torque_limit", [0.001, 100] "N m",
        "the PUMA 260's joints give about 1-12 N m; 100 N m is an arm ten times its size"),
    bound!("arm.servo.rate_hz", [100, 100000] "Hz",
        "an amplifier loop of 100 Hz up to the integration rate (which it must divide)"),
    bound!("arm.friction.viscous", [0, 10] "N m s/rad",
        "10 N m at 1 rad/s already takes a PUMA 260 joint's whole torque"),
    bound!("arm.friction.coulomb", [0, 10] "N m",
        "more than a PUMA 260 joint's torque would hold the arm still"),
    bound!("arm.friction.coulomb_velocity", [1e-5, 1] "rad/s",
        "the smoothing of Coulomb's sign: above 1 rad/s it is viscous friction"),
    bound!("arm.stops.stiffness", [0, 1e6] "N m/rad",
        "no stop (0) up to a steel end stop; the step's own limit is checked against the robot's inertia"),
    bound!("arm.stops.damping", [0, 1e4] "N m s/rad",
        "implicit in the step (stable at any value); more would glue a joint to its stop"),
    bound!("hand.q0", [-6.3, 6.3] "rad",
        "one turn and a little (the plant then checks the URDF limits)"),
    bound!("hand.friction.viscous", [0, 0.1] "N m s/rad",
        "the tendons turn a finger joint with about 0.1 N m (20 N on a 6 mm radius)"),
    bound!("hand.friction.coulomb", [0, 0.1] "N m",
        "the tendons turn a finger joint with about 0.1 N m: more would hold the finger still"),
    bound!("hand.friction.coulomb_velocity", [1e-5, 1] "rad/s",
        "the smoothing of Coulomb's sign: above 1 rad/s it is viscous friction"),
    bound!("hand.stops.stiffness", [0, 1000] "N m/rad",
        "no stop (0) up to a rigid one for joints driven by 0.1 N m; the step's own limit is checked against the phalanges' inertia"),
    bound!("hand.stops.damping", [0, 10] "N m s/rad",
        "implicit in the step (stable at any value); more would glue a phalanx to its stop"),
    bound!("object.size", [0.005, 0.5] "m",
        "a box the hand can grasp: 5 mm between two fingertips up to 0.5 m, twice the hand's span"),
    bound!("object.radius", [0.005, 0.3] "m",
        "a cylinder or ball the hand can grasp: 5 mm up to a 0.6 m diameter, past twice the hand's span"),
    bound!("object.height", [0.005, 0.5] "m",
        "a cylinder the hand can grasp: like a box's edge, 5 mm up to 0.5 m"),
    bound!("object.mass", [0.001, 5] "kg",
        "1 g up to 5 kg, twice the arm's 2-3 kg payload: beyond it no grasp lifts it"),
    bound!("object.density", [10, 25000] "kg/m^3",
        "expanded foam (about 10) up to osmium (22600); the mass it gives must fit object.mass's range"),
    bound!("object.inertia", [1e-10, 1] "kg m^2",
        "the moments of 1 g in a 5 mm box up to 5 kg at the corners of a 0.5 m box; each also at most the object's mass at the points of its shape farthest from the axis"),
    bound!("object.mu", [0, 2] "",
        "ice (about 0) up to rubber on rubber (1-2)"),
    bound!("object.position", [-5, 5] "m",
        "a tabletop cell: everything within 5 m of the world origin"),
    bound!("object.rpy", [-6.3, 6.3] "rad",
        "one turn (2 pi) and a little: a larger angle is degrees written as radians"),
    bound!("table.height", [-2, 2] "m",
        "the table top within 2 m of the world origin"),
    bound!("support.position", [-5, 5] "m",
        "a tabletop cell: everything within 5 m of the world origin"),
    bound!("support.yaw", [-6.3, 6.3] "rad",
        "one turn (2 pi) and a little: a larger angle is degrees written as radians"),
    bound!("support.size", [0.005, 2] "m",
        "a block lying on the table: 5 mm up to 2 m"),
    bound!("contact.ground_stiffness", [100, 1e8] "N/m",
        "a corner on soft foam up to steel on steel; the step's own limit is checked against the object"),
    bound!("contact.ground_damping", [0, 1e5] "N s/m",
        "undamped up to far past critical for any allowed object; the step's own limit is checked against the object"),
    bound!("contact.slip_velocity", [1e-6, 0.1] "m/s",
        "the smoothing of Coulomb's sign: from creep of 1 um/s up to 0.1 m/s, past which friction is a viscous drag on every tabletop motion"),
    bound!("contact.fingertip_stiffness", [10, 1e6] "N/m",
        "a soft pad up to a rigid fingertip; the step's own limit is checked against the object and the fingertips"),
    bound!("contact.fingertip_damping", [0, 1000] "N s/m",
        "undamped up to far past critical; the step's own limit is checked against the object and the fingertips"),
    bound!("contact.capture_distance", [0, 0.01] "m",
        "a capture gap anchors the spring ahead of the fingertip and pulls it in with k x gap: 1 cm is already a jump"),
    bound!("sensors.joint_angle_quantum", [0, 0.1] "rad",
        "exact (0) up to 0.1 rad, coarser than any joint sensor worth reading"),
    bound!("sensors.joint_angle_noise", [0, 0.1] "rad",
        "exact (0) up to 0.1 rad of standard deviation, a sensor that no longer tells the joint's posture"),
    bound!("sensors.motor_angle_quantum", [0, 0.1] "rad",
        "exact (0) up to 0.1 rad, coarser than any servo's encoder"),
    bound!("sensors.motor_velocity_noise", [0, 10] "rad/s",
        "exact (0) up to the motors' no-load speed (9.5 rad/s)"),
];

/// A number as an error message writes it, to 7 significant digits: plain in 0.001 .. 1e6
/// (and 0), else in `e` notation.
pub(super) fn num(v: f64) -> String {
    // 7 significant digits: what a file writes, without the round-off of a computed value
    let v = format!("{v:.6e}").parse::<f64>().unwrap_or(v);
    if v == 0.0 || !v.is_finite() || (1e-3..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Range checks against [`SCENE_BOUNDS`], naming the first failure.
pub(super) struct Checker<'a> {
    origin: &'a str,
    /// the bounds looked up so far (a test checks that validation uses every one)
    used: std::cell::RefCell<Vec<&'static str>>,
}

impl<'a> Checker<'a> {
    pub(super) fn new(origin: &'a str) -> Self {
        Self {
            origin,
            used: std::cell::RefCell::new(Vec::new()),
        }
    }

    pub(super) fn fail(&self, field: &str, value: String, reason: &'static str) -> PlantError {
        PlantError::SceneValue {
            origin: self.origin.to_owned(),
            field: field.to_owned(),
            value,
            reason,
        }
    }

    /// The bound of `key`; every key validation uses is in the table.
    fn bound(&self, key: &'static str) -> &'static Bound {
        self.used.borrow_mut().push(key);
        SCENE_BOUNDS
            .iter()
            .find(|b| b.field == key)
            .unwrap_or_else(|| panic!("scene field `{key}` has no entry in SCENE_BOUNDS"))
    }

    /// `value` (the field `field`) within the bound of `key`.
    fn within(&self, key: &'static str, field: &str, value: f64) -> Result<(), PlantError> {
        let b = self.bound(key);
        if (b.min..=b.max).contains(&value) {
            Ok(())
        } else {
            Err(self.fail(field, format!("{} {}", num(value), b.unit), b.reason))
        }
    }

    /// Every entry of a list within the bound of `key`; the error names the entry,
    /// `key[i]`.
    fn each(&self, key: &'static str, values: &[f64]) -> Result<(), PlantError> {
        for (i, &v) in values.iter().enumerate() {
            self.within(key, &format!("{key}[{i}]"), v)?;
        }
        Ok(())
    }

    /// A single field within its bound.
    fn one(&self, key: &'static str, value: f64) -> Result<(), PlantError> {
        self.within(key, key, value)
    }
}

impl Scene {
    pub(super) fn validate_with(&self, c: &Checker<'_>) -> Result<(), PlantError> {
        let s = &self.sim;
        c.one("sim.rate_hz", f64::from(s.rate_hz))?;
        c.one("sim.tick_hz", f64::from(s.tick_hz))?;
        if !s.rate_hz.is_multiple_of(s.tick_hz) {
            return Err(c.fail(
                "sim.rate_hz",
                format!("{} Hz", s.rate_hz),
                "must be a multiple of sim.tick_hz",
            ));
        }
        let g = Vector3::from(s.gravity);
        let gb = c.bound("sim.gravity");
        if !(gb.min..=gb.max).contains(&g.norm()) {
            return Err(c.fail(
                "sim.gravity",
                format!(
                    "[{}, {}, {}] {} (norm {})",
                    num(g.x),
                    num(g.y),
                    num(g.z),
                    gb.unit,
                    num(g.norm())
                ),
                gb.reason,
            ));
        }

        let a = &self.arm;
        c.each("arm.base_position", &a.base_position)?;
        c.each("arm.base_rpy", &a.base_rpy)?;
        c.each("arm.q0", &a.q0)?;
        c.each("arm.servo.kp", &a.servo.kp)?;
        c.each("arm.servo.ki", &a.servo.ki)?;
        c.each("arm.servo.torque_limit", &a.servo.torque_limit)?;
        c.one("arm.servo.rate_hz", f64::from(a.servo.rate_hz))?;
        if !s.rate_hz.is_multiple_of(a.servo.rate_hz) {
            return Err(c.fail(
                "arm.servo.rate_hz",
                format!("{} Hz", a.servo.rate_hz),
                "must divide sim.rate_hz",
            ));
        }
        check_friction(
            c,
            FrictionKeys {
                viscous: "arm.friction.viscous",
                coulomb: "arm.friction.coulomb",
                velocity: "arm.friction.coulomb_velocity",
            },
            &a.friction,
            6,
        )?;
        c.one("arm.stops.stiffness", a.stops.stiffness)?;
        c.one("arm.stops.damping", a.stops.damping)?;

        let h = &self.hand;
        for (i, q) in h.q0.iter().enumerate() {
            for (j, &v) in q.iter().enumerate() {
                c.within("hand.q0", &format!("hand.q0[{i}][{j}]"), v)?;
            }
        }
        check_friction(
            c,
            FrictionKeys {
                viscous: "hand.friction.viscous",
                coulomb: "hand.friction.coulomb",
                velocity: "hand.friction.coulomb_velocity",
            },
            &h.friction,
            4,
        )?;
        c.one("hand.stops.stiffness", h.stops.stiffness)?;
        c.one("hand.stops.damping", h.stops.damping)?;

        let o = &self.object;
        check_shape(c, o)?;
        match (o.mass, o.density) {
            (Some(m), None) => c.one("object.mass", m)?,
            (None, Some(d)) => {
                c.one("object.density", d)?;
                let m = self.object_mass();
                let mb = c.bound("object.mass");
                if !(mb.min..=mb.max).contains(&m) {
                    return Err(c.fail(
                        "object.density",
                        format!("{} kg/m^3 (a {} kg object)", num(d), num(m)),
                        concat!(
                            "the mass it gives (density x the size's volume) must be within ",
                            "object.mass's range"
                        ),
                    ));
                }
            }
            (Some(m), Some(_)) => {
                return Err(c.fail(
                    "object.mass",
                    format!("{} kg", num(m)),
                    "give either mass or density, not both",
                ));
            }
            (None, None) => {
                return Err(c.fail(
                    "object.mass",
                    "missing".into(),
                    "give either mass or density",
                ));
            }
        }
        if let Some(i) = o.inertia {
            c.each("object.inertia", &i)?;
            if i[0] + i[1] < i[2] || i[1] + i[2] < i[0] || i[0] + i[2] < i[1] {
                return Err(c.fail(
                    "object.inertia",
                    format!("{i:?} kg m^2"),
                    "violates the triangle inequality of a rigid body",
                ));
            }
            // no body inside the shape has more inertia than its mass at the shape's
            // points farthest from the axis
            let m = self.object_mass();
            let shape = self.object_shape();
            for k in 0..3 {
                let most = m * shape.max_axis_distance_squared(k);
                if i[k] > most {
                    return Err(c.fail(
                        &format!("object.inertia[{k}]"),
                        format!(
                            "{} kg m^2 (at most {} kg m^2 for {} kg in this {})",
                            num(i[k]),
                            num(most),
                            num(m),
                            o.shape.name()
                        ),
                        "must be at most the moment of the object's mass at the points of its \
                         shape farthest from the axis",
                    ));
                }
            }
        }
        c.one("object.mu", o.mu)?;
        c.each("object.position", &o.position)?;
        c.each("object.rpy", &o.rpy)?;

        c.one("table.height", self.table.height)?;
        let sp = &self.support;
        c.each("support.position", &sp.position)?;
        c.one("support.yaw", sp.yaw)?;
        c.each("support.size", &sp.size)?;

        let k = &self.contact;
        c.one("contact.ground_stiffness", k.ground_stiffness)?;
        c.one("contact.ground_damping", k.ground_damping)?;
        c.one("contact.slip_velocity", k.slip_velocity)?;
        c.one("contact.fingertip_stiffness", k.fingertip_stiffness)?;
        c.one("contact.fingertip_damping", k.fingertip_damping)?;
        c.one("contact.capture_distance", k.capture_distance)?;

        let n = &self.sensors;
        c.one("sensors.joint_angle_quantum", n.joint_angle_quantum)?;
        c.one("sensors.joint_angle_noise", n.joint_angle_noise)?;
        c.one("sensors.motor_angle_quantum", n.motor_angle_quantum)?;
        c.one("sensors.motor_velocity_noise", n.motor_velocity_noise)?;

        let what = format!("the {} kg object", num(self.object_mass()));
        let resting = match self.object.shape {
            ShapeKind::Box => "resting on a face",
            ShapeKind::Cylinder => "standing on a cap",
            ShapeKind::Sphere => "resting on a point",
        };
        c.step(
            &Spring::contact(
                "contact.ground_stiffness",
                "contact.ground_damping",
                k.ground_stiffness,
                k.ground_damping,
            ),
            &self.ground_step_load(),
            &format!("{what} {resting}"),
            s.rate_hz,
        )?;
        c.step(
            &self.fingertip_spring(),
            &self.fingertip_step_load(0.0),
            &format!("{what} held by {FINGERS} fingertips"),
            s.rate_hz,
        )
    }
}

/// The object's dimensions: those of its shape, each within its bound, and no other.
fn check_shape(c: &Checker<'_>, o: &ObjectConfig) -> Result<(), PlantError> {
    let missing = |field: &str, reason: &'static str| c.fail(field, "missing".into(), reason);
    let foreign = |field: &str, value: String, reason: &'static str| c.fail(field, value, reason);
    match o.shape {
        ShapeKind::Box => {
            if let Some(r) = o.radius {
                return Err(foreign(
                    "object.radius",
                    format!("{} m", num(r)),
                    "does not belong to shape = \"box\": a box takes size = [x, y, z]",
                ));
            }
            if let Some(h) = o.height {
                return Err(foreign(
                    "object.height",
                    format!("{} m", num(h)),
                    "does not belong to shape = \"box\": a box takes size = [x, y, z]",
                ));
            }
            let size = o.size.ok_or_else(|| {
                missing(
                    "object.size",
                    "shape = \"box\" needs size = [x, y, z] (m); radius and height are for \
                     shape = \"cylinder\" or \"sphere\"",
                )
            })?;
            c.each("object.size", &size)
        }
        ShapeKind::Cylinder => {
            if let Some(s) = o.size {
                return Err(foreign(
                    "object.size",
                    format!("{s:?} m"),
                    "does not belong to shape = \"cylinder\": a cylinder takes radius and \
                     height",
                ));
            }
            let r = o.radius.ok_or_else(|| {
                missing(
                    "object.radius",
                    "shape = \"cylinder\" needs radius and height (m)",
                )
            })?;
            let h = o.height.ok_or_else(|| {
                missing(
                    "object.height",
                    "shape = \"cylinder\" needs radius and height (m)",
                )
            })?;
            c.one("object.radius", r)?;
            c.one("object.height", h)
        }
        ShapeKind::Sphere => {
            if let Some(s) = o.size {
                return Err(foreign(
                    "object.size",
                    format!("{s:?} m"),
                    "does not belong to shape = \"sphere\": a sphere takes radius only",
                ));
            }
            if let Some(h) = o.height {
                return Err(foreign(
                    "object.height",
                    format!("{} m", num(h)),
                    "does not belong to shape = \"sphere\": a sphere takes radius only",
                ));
            }
            let r = o
                .radius
                .ok_or_else(|| missing("object.radius", "shape = \"sphere\" needs radius (m)"))?;
            c.one("object.radius", r)
        }
    }
}

/// The bound names of one joint-friction table.
struct FrictionKeys {
    viscous: &'static str,
    coulomb: &'static str,
    velocity: &'static str,
}

fn check_friction(
    c: &Checker<'_>,
    keys: FrictionKeys,
    f: &FrictionConfig,
    n: usize,
) -> Result<(), PlantError> {
    for (key, v) in [(keys.viscous, &f.viscous), (keys.coulomb, &f.coulomb)] {
        if !v.is_empty() && v.len() != n {
            return Err(c.fail(
                key,
                format!("{} entries", v.len()),
                "needs one value per joint (or none)",
            ));
        }
        c.each(key, v)?;
    }
    c.one(keys.velocity, f.coulomb_velocity)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tests::{mass_line, thesis_text};

    fn replace_err(from: &str, to: &str) -> PlantError {
        let text = thesis_text();
        assert!(text.contains(from), "thesis.toml lacks `{from}`");
        Scene::from_toml_str(&text.replacen(from, to, 1), "t").expect_err("must be refused")
    }

    fn field_of(e: &PlantError) -> &str {
        match e {
            PlantError::SceneValue { field, .. } => field,
            other => panic!("expected a value error, got {other}"),
        }
    }

    #[test]
    fn bad_values_name_their_field() {
        let mass = mass_line();
        let e = replace_err(&mass, "mass = -0.3");
        assert_eq!(field_of(&e), "object.mass");
        let e = replace_err("size = [0.06, 0.06, 0.06]", "size = [0.06, 0.0, 0.06]");
        assert_eq!(field_of(&e), "object.size[1]");
        let e = replace_err("tick_hz = 1000", "tick_hz = 3000");
        assert_eq!(field_of(&e), "sim.rate_hz");
        let e = replace_err("mu = 0.6", "mu = nan");
        assert_eq!(field_of(&e), "object.mu");
        assert!(e.to_string().contains("object.mu"), "{e}");
        let e = replace_err(&mass, &format!("density = 1000.0\n{mass}"));
        assert_eq!(field_of(&e), "object.mass");
    }

    #[test]
    fn a_dimension_of_another_shape_or_a_missing_one_is_refused_naming_it() {
        let size = "size = [0.06, 0.06, 0.06]";
        let cases = [
            // (replacement of the box's size line, field, words of the reason)
            (
                "size = [0.06, 0.06, 0.06]\nradius = 0.03",
                "object.radius",
                "shape = \"box\"",
            ),
            ("height = 0.06", "object.height", "shape = \"box\""),
            ("", "object.size", "needs size"),
            (
                "shape = \"sphere\"\nradius = 0.03\nheight = 0.06",
                "object.height",
                "radius only",
            ),
            (
                "shape = \"sphere\"\nradius = 0.03\nsize = [0.06, 0.06, 0.06]",
                "object.size",
                "radius only",
            ),
            ("shape = \"sphere\"", "object.radius", "needs radius"),
            (
                "shape = \"cylinder\"\nradius = 0.03",
                "object.height",
                "radius and height",
            ),
            (
                "shape = \"cylinder\"\nradius = 0.5\nheight = 0.06",
                "object.radius",
                "[0.005, 0.3] m",
            ),
            (
                "shape = \"cylinder\"\nradius = 0.03\nheight = 0.001",
                "object.height",
                "[0.005, 0.5] m",
            ),
        ];
        for (to, field, words) in cases {
            let e = replace_err(size, to);
            assert_eq!(field_of(&e), field, "{to}: {e}");
            let text = e.to_string();
            assert!(
                text.contains("scene t") && text.contains(words),
                "{to}: {text}"
            );
        }
        // an unknown shape is a parse error naming the shape field
        let text = thesis_text().replacen(size, "shape = \"cone\"", 1);
        match Scene::from_toml_str(&text, "t") {
            Err(PlantError::SceneParse { message, .. }) => {
                assert!(
                    message.contains("cone") && message.contains("sphere"),
                    "{message}"
                )
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn validation_checks_every_bound_of_the_table_and_only_those() {
        // the thesis scene, once with an explicit inertia and a density instead of the mass
        let text = thesis_text().replacen(
            &mass_line(),
            "density = 400.0\ninertia = [6.0e-5, 6.0e-5, 6.0e-5]",
            1,
        );
        let cylinder = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cylinder.toml"),
        )
        .expect("scenes/cylinder.toml");
        let mut used = Vec::new();
        for t in [thesis_text(), text, cylinder] {
            let s = Scene::from_toml_str(&t, "t").expect("valid");
            let c = Checker::new("t");
            s.validate_with(&c).expect("valid");
            used.extend(c.used.into_inner());
        }
        for (i, b) in SCENE_BOUNDS.iter().enumerate() {
            assert!(used.contains(&b.field), "`{}` is never checked", b.field);
            assert!(
                SCENE_BOUNDS[..i].iter().all(|o| o.field != b.field),
                "`{}` is in the table twice",
                b.field
            );
            assert!(b.min <= b.max && !b.why.is_empty(), "`{}`", b.field);
        }
    }
}
