//! The plausibility bounds of a task file ([`BOUNDS`]), for a tabletop task of this arm and
//! hand: every size, distance, speed, duration and tolerance within a stated range, checked
//! before anything moves. The errors name the field, the value and the range.

use super::{Motion, ObjectTarget, Task};
use crate::MlcMasterError;

/// A closed (or left-open) interval with its unit, for the plausibility bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// least value
    pub lo: f64,
    /// whether `lo` itself is excluded
    pub lo_open: bool,
    /// greatest value
    pub hi: f64,
    /// unit, as printed
    pub unit: &'static str,
}

impl Range {
    const fn closed(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: false,
            hi,
            unit,
        }
    }

    const fn above(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: true,
            hi,
            unit,
        }
    }

    /// Whether `v` is in the interval (NaN never is).
    pub fn contains(&self, v: f64) -> bool {
        let low = if self.lo_open {
            v > self.lo
        } else {
            v >= self.lo
        };
        low && v <= self.hi
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let open = if self.lo_open { "(" } else { "[" };
        write!(f, "{open}{}, {}] {}", self.lo, self.hi, self.unit)
    }
}

/// The plausibility bounds of a task file, for a tabletop task of this arm and hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// box edge, cylinder radius or height, sphere radius: what three fingertips a few
    /// centimetres long can span
    pub object_size: Range,
    /// the object's mass: what a hand of this size could lift at all
    pub object_mass: Range,
    /// the assumed friction coefficient (rubber on plastic is about 1; above 2 is no
    /// physical assumption)
    pub mu: Range,
    /// gamma of (2.105)
    pub safety: Range,
    /// the least normal force of a grasping finger
    pub min_force: Range,
    /// the time to ramp the grasp force in
    pub force_ramp: Range,
    /// the close phase's force tolerance (a fraction)
    pub force_tol: Range,
    /// the open hand's clearance from the contacts
    pub open_clearance: Range,
    /// how far inside the surface the closing fingertips aim
    pub touch_depth: Range,
    /// support block edge
    pub support_size: Range,
    /// distance of an object or support centre from the origin of frame 0 (the PUMA 260
    /// reaches well under 1 m)
    pub reach: Range,
    /// a fingertip or the pre-grasp palm position, from the palm or the object
    pub hand: Range,
    /// any phase timeout
    pub timeout: Range,
    /// a kinematic phase's minimum-jerk duration
    pub duration: Range,
    /// object reference speed of a coordinated phase
    pub speed: Range,
    /// object reference angular speed
    pub angular_speed: Range,
    /// blend time of each end of a coordinated path
    pub blend: Range,
    /// a manipulate phase's translation
    pub translate: Range,
    /// a manipulate phase's rotation angle
    pub rotate: Range,
    /// a place phase's height above the resting pose
    pub above: Range,
    /// palm or object position tolerance
    pub pos_tol: Range,
    /// palm or object orientation tolerance
    pub rot_tol: Range,
    /// fingertip tolerance
    pub tip_tol: Range,
}

/// The bounds every task file is checked against.
pub const BOUNDS: Bounds = Bounds {
    object_size: Range::closed(0.005, 0.5, "m"),
    object_mass: Range::above(0.0, 5.0, "kg"),
    mu: Range::above(0.0, 2.0, ""),
    safety: Range::above(1.0, 10.0, ""),
    min_force: Range::closed(0.0, 20.0, "N"),
    force_ramp: Range::above(0.0, 10.0, "s"),
    force_tol: Range::above(0.0, 0.5, ""),
    open_clearance: Range::closed(0.0, 0.1, "m"),
    touch_depth: Range::closed(0.0, 0.002, "m"),
    support_size: Range::closed(0.005, 2.0, "m"),
    reach: Range::closed(0.0, 2.0, "m"),
    hand: Range::closed(0.0, 0.5, "m"),
    timeout: Range::above(0.0, 3600.0, "s"),
    duration: Range::above(0.0, 600.0, "s"),
    speed: Range::above(0.0, 1.0, "m/s"),
    angular_speed: Range::above(0.0, 5.0, "rad/s"),
    blend: Range::closed(0.0, 60.0, "s"),
    translate: Range::closed(0.0, 2.0, "m"),
    rotate: Range::closed(0.0, std::f64::consts::TAU, "rad"),
    above: Range::closed(0.0, 0.5, "m"),
    pos_tol: Range::above(0.0, 0.1, "m"),
    rot_tol: Range::above(0.0, 1.0, "rad"),
    tip_tol: Range::above(0.0, 0.05, "m"),
};

impl Task {
    /// `value` within `range` (unit `unit`), else an error naming the field, the value and
    /// the range.
    fn within(
        &self,
        context: &str,
        field: &'static str,
        value: f64,
        range: Range,
    ) -> Result<(), MlcMasterError> {
        if range.contains(value) {
            Ok(())
        } else {
            Err(self.invalid(
                context,
                field,
                format!("{value} {}: must be within {range}", range.unit),
            ))
        }
    }

    /// The plausibility bounds of the physical and timing fields ([`BOUNDS`]).
    pub(super) fn check_bounds(&self) -> Result<(), MlcMasterError> {
        let top = "top level";
        let norm = |a: &[f64; 3]| a.iter().map(|x| x * x).sum::<f64>().sqrt();
        for (field, v) in self.shape.dimensions() {
            self.within(top, field, v, BOUNDS.object_size)?;
        }
        self.within(top, "object.mass", self.object.mass, BOUNDS.object_mass)?;
        let g = &self.grasp;
        self.within(top, "grasp.mu", g.mu, BOUNDS.mu)?;
        self.within(top, "grasp.safety", g.safety, BOUNDS.safety)?;
        self.within(top, "grasp.min_force", g.min_force, BOUNDS.min_force)?;
        self.within(top, "grasp.force_ramp", g.force_ramp, BOUNDS.force_ramp)?;
        self.within(top, "grasp.force_tol", g.force_tol, BOUNDS.force_tol)?;
        self.within(top, "grasp.touch_depth", g.touch_depth, BOUNDS.touch_depth)?;
        self.within(
            top,
            "hand.open_clearance",
            self.hand.open_clearance,
            BOUNDS.open_clearance,
        )?;
        self.within(
            top,
            "object.position",
            norm(&self.object.position),
            BOUNDS.reach,
        )?;
        for s in self.support.size {
            self.within(top, "support.size", s, BOUNDS.support_size)?;
        }
        self.within(
            top,
            "support.position",
            norm(&self.support.position),
            BOUNDS.reach,
        )?;
        self.within(top, "hand.rest", norm(&self.hand.rest), BOUNDS.hand)?;
        let palm = &self.hand.palm_in_object.position;
        self.within(top, "hand.palm_in_object.position", norm(palm), BOUNDS.hand)?;
        for (i, p) in self.phases.iter().enumerate() {
            let ctx = format!("phase {i} ({})", p.name());
            self.within(&ctx, "timeout", p.timeout(), BOUNDS.timeout)?;
            let tol = p.tolerances();
            for (field, v, r) in [
                ("pos_tol", tol.pos, BOUNDS.pos_tol),
                ("rot_tol", tol.rot, BOUNDS.rot_tol),
                ("tip_tol", tol.tip, BOUNDS.tip_tol),
            ] {
                if v.is_finite() {
                    self.within(&ctx, field, v, r)?;
                }
            }
            match p.motion() {
                Motion::Kinematic { duration, .. } => {
                    self.within(&ctx, "duration", duration, BOUNDS.duration)?;
                }
                Motion::Coordinated {
                    target,
                    speed,
                    angular_speed,
                    blend,
                    ..
                } => {
                    self.within(&ctx, "speed", speed, BOUNDS.speed)?;
                    self.within(&ctx, "angular_speed", angular_speed, BOUNDS.angular_speed)?;
                    self.within(&ctx, "blend", blend, BOUNDS.blend)?;
                    match target {
                        ObjectTarget::By { translate, rotate } => {
                            self.within(&ctx, "translate", translate.norm(), BOUNDS.translate)?;
                            self.within(&ctx, "rotate", rotate.norm(), BOUNDS.rotate)?;
                        }
                        ObjectTarget::Support { above } => {
                            self.within(&ctx, "above", above, BOUNDS.above)?;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
