//! The plausible ranges of every physical figure of a robot description, in one place: what
//! a PUMA 260-sized arm carrying a tendon-driven hand can physically be. A figure outside
//! its range is refused by the loader (so by every process and by `handarm-model check`),
//! the error naming the file, the link, joint or finger, the field, the value and the
//! range. NaN and the infinities are outside every range.

/// The plausible range of one figure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// what the figure is, as errors name it (`mass`, `limit.velocity`, `stiffness`, ...)
    pub field: &'static str,
    /// smallest value allowed
    pub min: f64,
    /// largest value allowed
    pub max: f64,
    /// unit of the figure, of `min` and of `max`
    pub unit: &'static str,
    /// why the range is what it is
    pub why: &'static str,
}

impl Bound {
    /// `None` if `v` is within the range, else the error text `<field> = <v> <unit>: must be
    /// within [<min>, <max>] <unit>` (`field` as the caller names it, e.g. with an index).
    pub fn check(&self, field: &str, v: f64) -> Option<String> {
        if (self.min..=self.max).contains(&v) {
            None
        } else {
            Some(format!(
                "{field} = {} {}: must be within [{}, {}] {}",
                num(v),
                self.unit,
                num(self.min),
                num(self.max),
                self.unit
            ))
        }
    }
}

/// A number as an error writes it, to 7 significant digits: plain in 0.001 .. 1e6 (and 0),
/// else in `e` notation.
pub fn num(v: f64) -> String {
    // 7 significant digits: what a file writes, without the round-off of a computed value
    let v = format!("{v:.6e}").parse::<f64>().unwrap_or(v);
    if v == 0.0 || !v.is_finite() || (1e-3..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

const fn b(
    field: &'static str,
    min: f64,
    max: f64,
    unit: &'static str,
    why: &'static str,
) -> Bound {
    Bound {
        field,
        min,
        max,
        unit,
        why,
    }
}

/// A link's mass.
pub const LINK_MASS: Bound = b(
    "mass",
    0.0,
    50.0,
    "kg",
    "a PUMA 260 link weighs under 2 kg and 50 kg is a large industrial arm's; 0 for a frame link",
);
/// The radius about its centre of mass that every link fits in: no principal moment of a
/// link exceeds its mass at this distance (`I <= m R^2`).
pub const LINK_RADIUS_M: f64 = 1.0;
/// A link's centre of mass, each coordinate in the link frame.
pub const LINK_COM: Bound = b(
    "inertial.origin.xyz",
    -1.0,
    1.0,
    "m",
    "the centre of mass within the 1 m a link of this robot spans",
);
/// A joint's origin, each coordinate in the parent link's frame.
pub const JOINT_OFFSET: Bound = b(
    "origin.xyz",
    -2.0,
    2.0,
    "m",
    "a joint within 2 m of its parent link's frame: the arm spans well under a metre",
);
/// An angle of a pose (roll, pitch, yaw).
pub const ANGLE: Bound = b(
    "rpy",
    -6.3,
    6.3,
    "rad",
    "one turn (2 pi) and a little: a larger angle is degrees written as radians",
);
/// A revolute joint's position limits.
pub const JOINT_POSITION: Bound = b(
    "limit",
    -6.3,
    6.3,
    "rad",
    "one turn and a little either way: no joint of this robot turns further",
);
/// A revolute joint's velocity limit.
pub const JOINT_VELOCITY: Bound = b(
    "limit.velocity",
    1e-3,
    50.0,
    "rad/s",
    "the arm's joints turn at 2-3 rad/s, the fingers' at 4; 50 rad/s is a motor shaft's speed",
);
/// A revolute joint's effort limit.
pub const JOINT_EFFORT: Bound = b(
    "limit.effort",
    1e-3,
    500.0,
    "N m",
    "a finger joint holds 0.15 N m, a PUMA 260 shoulder 40 N m; 500 N m is a large industrial arm's",
);
/// A tendon's stiffness.
pub const TENDON_STIFFNESS: Bound = b(
    "stiffness",
    100.0,
    1e7,
    "N/m",
    "a stretchy cord up to a short steel cable",
);
/// A tendon's pretension.
pub const TENDON_PRETENSION: Bound = b(
    "pretension",
    0.01,
    100.0,
    "N",
    "a motor of 0.25 N m pulls 30 N on an 8 mm pulley: a pretension over 100 N no finger motor holds",
);
/// An entry of the tendon routing matrix A or the motor pulley matrix B.
pub const TENDON_ARM: Bound = b(
    "a/b",
    -0.05,
    0.05,
    "m",
    "routing and pulley radii of a finger: at most 5 cm",
);
/// The motors' supply voltage.
pub const MOTOR_VOLTAGE: Bound = b(
    "motor.supply_voltage",
    1.0,
    48.0,
    "V",
    "hobby servos run on 4.8-7.4 V, industrial drives on 24-48 V",
);
/// The motors' stall torque at the output shaft.
pub const MOTOR_STALL_TORQUE: Bound = b(
    "motor.stall_torque",
    1e-3,
    10.0,
    "N m",
    "a finger-sized gear motor gives 0.1-1 N m; 10 N m would not fit in a hand",
);
/// The motors' no-load speed at the output shaft.
pub const MOTOR_NO_LOAD_SPEED: Bound = b(
    "motor.no_load_speed",
    0.1,
    100.0,
    "rad/s",
    "a geared servo's output turns at 5-20 rad/s",
);
/// The motors' gear ratio.
pub const MOTOR_GEAR_RATIO: Bound = b(
    "motor.gear_ratio",
    1.0,
    10000.0,
    "",
    "direct drive (1) up to a deep planetary gear",
);
/// The rotor inertia at the motor shaft.
pub const MOTOR_ROTOR_INERTIA: Bound = b(
    "motor.rotor_inertia",
    1e-12,
    1e-4,
    "kg m^2",
    "a coreless micro-motor (1e-9) up to a hand-sized DC motor's rotor",
);
/// The gear train and pulley inertia at the output shaft.
pub const MOTOR_GEARBOX_INERTIA: Bound = b(
    "motor.gearbox_inertia",
    0.0,
    1e-2,
    "kg m^2",
    "a small gear train and pulley, up to a 0.1 m steel disc",
);
/// The viscous friction at the output shaft.
pub const MOTOR_VISCOUS: Bound = b(
    "motor.viscous_friction",
    0.0,
    1.0,
    "N m s/rad",
    "1 N m at 1 rad/s is more than the motor's stall torque",
);
/// The Coulomb friction at the output shaft.
pub const MOTOR_COULOMB: Bound = b(
    "motor.coulomb_friction",
    0.0,
    10.0,
    "N m",
    "more than the largest stall torque would hold the motor still",
);

/// Every bound above, for listing and tests.
pub const ROBOT_BOUNDS: &[Bound] = &[
    LINK_MASS,
    LINK_COM,
    JOINT_OFFSET,
    ANGLE,
    JOINT_POSITION,
    JOINT_VELOCITY,
    JOINT_EFFORT,
    TENDON_STIFFNESS,
    TENDON_PRETENSION,
    TENDON_ARM,
    MOTOR_VOLTAGE,
    MOTOR_STALL_TORQUE,
    MOTOR_NO_LOAD_SPEED,
    MOTOR_GEAR_RATIO,
    MOTOR_ROTOR_INERTIA,
    MOTOR_GEARBOX_INERTIA,
    MOTOR_VISCOUS,
    MOTOR_COULOMB,
];
