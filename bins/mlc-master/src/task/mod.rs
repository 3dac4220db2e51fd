//! The task file (TOML): the measured object, the support block, the grasp, the MLC
//! configuration and the phases of thesis Section 5.2.
//!
//! Every table refuses unknown fields. Phases are `[[phase]]` tables whose `kind` selects
//! the schema (`approach`, `close`, `manipulate`, `place`, `release`, `home`); an unknown kind
//! fails at once, naming the phase and the kind. Errors name the file, the phase (index and
//! name) and the field. [`Task::load`] parses and validates, including the phase order (a
//! coordinated phase needs a closed grasp).
//!
//! Modules: `phase` (each phase kind whole: schema, parsing, its place in the phase order
//! and what the sequencer does with it; a new kind is its wire code in
//! `handarm_msgs::codes::TaskPhase` plus its arms there), `bounds` (the plausibility bounds
//! of every size, speed, duration and tolerance, [`BOUNDS`]). The `[verdict]` table is
//! plant-sim's (the truth's bounds) and `[grasp_watch]` the MLC's grasp watch
//! ([`crate::grasp_watch`]).
//!
//! Frames: the object and support poses are in frame 0 (world, z up); the fingertip
//! positions of the open hand are in the palm frame p; the contact points sigma_i are in
//! the object frame b (on the surface of the box).

use std::path::{Path, PathBuf};

use handarm_control::mlc::{MlcConfig, MlcGains};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use serde::de::DeserializeOwned;

use crate::MlcMasterError;
use crate::grasp_watch::GraspWatchConfig;

mod bounds;
mod object;
mod phase;

pub use bounds::{BOUNDS, Bounds, Range};
pub use object::{GraspPoint, Shape, ShapeKind, Side};
use phase::PhaseOrder;
pub use phase::{
    ApproachSpec, GraspChange, HandMoveSpec, HomeSpec, ManipulateSpec, Motion, ObjectTarget,
    PalmTarget, Phase, PlaceSpec, TipTarget, Tolerances, phase_kinds,
};

/// Fingers that grasp (h = 3): thumb, index, middle. Finger 3 (ring) stays open.
pub const GRASP_FINGERS: usize = 3;

/// A pose given as position + roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// position, m
    pub position: [f64; 3],
    /// roll, pitch, yaw, rad
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl PoseSpec {
    /// As an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [r, p, y] = self.rpy;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.position)),
            UnitQuaternion::from_euler_angles(r, p, y),
        )
    }
}

/// The object "in a previously measured position" (Section 5.2): its pose, shape, size and
/// mass as the controller knows them (a prior, not the plant's truth).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// measured centre, frame 0, m
    pub position: [f64; 3],
    /// measured orientation, roll-pitch-yaw, rad
    #[serde(default)]
    pub rpy: [f64; 3],
    /// `"box"` (default), `"cylinder"` (axis = object z) or `"sphere"`
    #[serde(default)]
    pub shape: ShapeKind,
    /// edge lengths of a box, m
    pub size: Option<[f64; 3]>,
    /// radius of a cylinder or a sphere, m
    pub radius: Option<f64>,
    /// height of a cylinder, m
    pub height: Option<f64>,
    /// mass, kg: what the grasp force is planned for
    pub mass: f64,
}

/// The support block the object is placed on.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportSpec {
    /// block centre, frame 0, m
    pub position: [f64; 3],
    /// rotation about world z, rad
    #[serde(default)]
    pub yaw: f64,
    /// edge lengths, m
    pub size: [f64; 3],
}

/// A contact point: on a named side of the object ([`GraspPoint`]), or given as a point
/// of the object frame that lies on the surface.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum ContactSpec {
    /// `{ side = "+x", at = [y, z] }`
    Named(GraspPoint),
    /// `[x, y, z]`, object frame, m, on the surface
    Point([f64; 3]),
}

/// The hand: pre-grasp palm pose, contact points, open posture.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// pre-grasp pose of the palm relative to the object frame b
    pub palm_in_object: PoseSpec,
    /// where fingers 0-2 touch the object (object frame)
    pub contacts: [ContactSpec; GRASP_FINGERS],
    /// the open hand holds fingers 0-2 this far out from their contacts along the surface
    /// normals, m
    #[serde(default = "default_open_clearance")]
    pub open_clearance: f64,
    /// the fingertip of the finger that does not grasp (3, the ring finger), palm frame, m
    pub rest: [f64; 3],
}

fn default_open_clearance() -> f64 {
    0.02
}

/// The grasp force: what the controller assumes of the contact and how much margin it
/// keeps ((2.96)-(2.107), [`crate::grasp_force`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspSpec {
    /// the friction coefficient the controller assumes (at most the true one)
    pub mu: f64,
    /// gamma of (2.105), > 1: every contact force stays `(gamma - 1) g(F_m)` inside its
    /// friction cone
    pub safety: f64,
    /// the least normal force of a grasping finger, N (default 0.6): a light object is
    /// still held firmly, and a force the loop regulates to a few hundredths of a newton is
    /// a small fraction of its ref
    #[serde(default = "default_min_force")]
    pub min_force: f64,
    /// time to ramp the normal force in once the fingertips are on the surface, s
    #[serde(default = "default_force_ramp")]
    pub force_ramp: f64,
    /// the close phase ends when every normal force is within this fraction of its ref
    #[serde(default = "default_force_tol")]
    pub force_tol: f64,
    /// how far inside the surface the closing fingertips aim before the force takes over, m
    #[serde(default = "default_touch_depth")]
    pub touch_depth: f64,
}

fn default_touch_depth() -> f64 {
    3e-4
}

fn default_min_force() -> f64 {
    0.6
}

fn default_force_ramp() -> f64 {
    1.0
}

fn default_force_tol() -> f64 {
    0.05
}

/// New gains for a coordinated phase.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsSpec {
    /// gamma_H, 1/s
    pub gamma_h: f64,
    /// gamma_A, 1/s
    pub gamma_a: f64,
    /// gamma_d, 1/s (unchanged if absent)
    pub gamma_d: Option<f64>,
    /// transition time, s (C1 smoothstep of the `GainScheduler`)
    #[serde(default = "default_transition")]
    pub transition: f64,
}

pub(super) fn default_transition() -> f64 {
    0.5
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTask {
    object: ObjectSpec,
    support: SupportSpec,
    hand: HandSpec,
    grasp: GraspSpec,
    #[serde(default)]
    mlc: MlcConfig,
    phase: Vec<toml::Table>,
    #[serde(default)]
    grasp_watch: GraspWatchConfig,
    /// the bounds the truth holds the run to: plant-sim's, which reads and checks them
    #[serde(default)]
    #[allow(dead_code)]
    verdict: Option<toml::Table>,
}

/// A validated task.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// the file it came from (for messages)
    pub file: PathBuf,
    /// the measured object
    pub object: ObjectSpec,
    /// the support block
    pub support: SupportSpec,
    /// the hand
    pub hand: HandSpec,
    /// the grasp force's assumptions and margins
    pub grasp: GraspSpec,
    /// the object's shape (from `object`)
    pub shape: Shape,
    /// MLC gains, feed-forward, pose method
    pub mlc: MlcConfig,
    /// the phases, in order
    pub phases: Vec<Phase>,
    /// the MLC's own watch over the loaded grasp
    pub grasp_watch: GraspWatchConfig,
}

impl Task {
    /// Reads, parses and validates a task file.
    pub fn load(path: &Path) -> Result<Self, MlcMasterError> {
        let text = std::fs::read_to_string(path).map_err(|source| MlcMasterError::Io {
            file: path.to_owned(),
            action: "reading the task file",
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates `text`; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Self, MlcMasterError> {
        let raw: RawTask = toml::from_str(text).map_err(|source| MlcMasterError::Parse {
            file: file.to_owned(),
            context: "top level".into(),
            source: Box::new(source),
        })?;
        let mut phases = Vec::with_capacity(raw.phase.len());
        for (index, mut table) in raw.phase.into_iter().enumerate() {
            let name = table
                .get("name")
                .and_then(|v| v.as_str())
                .map(str::to_owned);
            let kind = match table.remove("kind") {
                Some(toml::Value::String(k)) => k,
                _ => {
                    return Err(MlcMasterError::Invalid {
                        file: file.to_owned(),
                        context: format!("phase {index} ({})", name.as_deref().unwrap_or("?")),
                        field: "kind",
                        reason: format!("missing or not a string (one of {})", phase_kinds()),
                    });
                }
            };
            let label = name.clone().unwrap_or_else(|| kind.clone());
            let phase = Phase::parse(&kind, table, file, index, &label)?;
            phases.push(phase);
        }
        let shape = object_shape(&raw.object, file)?;
        let task = Task {
            file: file.to_owned(),
            object: raw.object,
            support: raw.support,
            hand: raw.hand,
            grasp: raw.grasp,
            shape,
            mlc: raw.mlc,
            phases,
            grasp_watch: raw.grasp_watch,
        };
        task.validate()?;
        Ok(task)
    }

    pub(super) fn invalid(
        &self,
        context: &str,
        field: &'static str,
        reason: impl Into<String>,
    ) -> MlcMasterError {
        MlcMasterError::Invalid {
            file: self.file.clone(),
            context: context.to_owned(),
            field,
            reason: reason.into(),
        }
    }

    fn validate(&self) -> Result<(), MlcMasterError> {
        self.check_bounds()?;
        self.grasp_watch
            .validate()
            .map_err(|why| self.invalid("top level", "grasp_watch", why))?;
        let top = "top level";
        let finite = |a: &[f64]| a.iter().all(|x| x.is_finite());
        if !finite(&self.object.position) || !finite(&self.object.rpy) {
            return Err(self.invalid(top, "object.position", "must be finite"));
        }
        if !(self.object.mass.is_finite() && self.object.mass > 0.0) {
            return Err(self.invalid(top, "object.mass", "must be finite and > 0"));
        }
        if !finite(&self.support.position)
            || !self.support.yaw.is_finite()
            || !self.support.size.iter().all(|s| s.is_finite() && *s > 0.0)
        {
            return Err(self.invalid(top, "support", "position, yaw finite; size > 0"));
        }
        if !finite(&self.hand.rest) {
            return Err(self.invalid(top, "hand.rest", "must be finite"));
        }
        if !finite(&self.hand.palm_in_object.position) || !finite(&self.hand.palm_in_object.rpy) {
            return Err(self.invalid(top, "hand.palm_in_object", "must be finite"));
        }
        for i in 0..GRASP_FINGERS {
            if let Err(why) = self.contact(i) {
                return Err(self.invalid(top, "hand.contacts", format!("finger {i}: {why}")));
            }
        }
        let sigma = self.sigma_nominal();
        handarm_control::pose::GraspGeometry::new(sigma)
            .map_err(|e| self.invalid(top, "hand.contacts", e.to_string()))?;
        self.mlc
            .validate()
            .map_err(|e| self.invalid(top, "mlc", e.to_string()))?;
        if self.phases.is_empty() {
            return Err(self.invalid(top, "phase", "no phases"));
        }
        let mut order = PhaseOrder::default();
        for (i, p) in self.phases.iter().enumerate() {
            let ctx = format!("phase {i} ({})", p.name());
            p.check(self, &ctx, &mut order)?;
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn check_motion(
        &self,
        ctx: &str,
        speed: f64,
        angular_speed: f64,
        blend: f64,
        pos_tol: f64,
        rot_tol: f64,
        gains: Option<GainsSpec>,
    ) -> Result<(), MlcMasterError> {
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !pos(speed) {
            return Err(self.invalid(ctx, "speed", "must be finite and > 0"));
        }
        if !pos(angular_speed) {
            return Err(self.invalid(ctx, "angular_speed", "must be finite and > 0"));
        }
        if !(blend.is_finite() && blend >= 0.0) {
            return Err(self.invalid(ctx, "blend", "must be finite and >= 0"));
        }
        if !pos(pos_tol) || !pos(rot_tol) {
            return Err(self.invalid(ctx, "pos_tol/rot_tol", "must be finite and > 0"));
        }
        if let Some(g) = gains {
            let mg = self.gains_of(&g, &self.mlc.gains);
            mg.validate()
                .map_err(|e| self.invalid(ctx, "gains", e.to_string()))?;
            if !(g.transition.is_finite() && g.transition >= 0.0) {
                return Err(self.invalid(ctx, "gains.transition", "must be finite and >= 0"));
            }
        }
        Ok(())
    }

    /// The gains of a spec, gamma_d kept from `current` when absent.
    pub fn gains_of(&self, g: &GainsSpec, current: &MlcGains) -> MlcGains {
        MlcGains {
            gamma_h: g.gamma_h,
            gamma_a: g.gamma_a,
            gamma_d: g.gamma_d.unwrap_or(current.gamma_d),
        }
    }

    /// Contact point `i` on the object's surface and the outward unit normal there, object
    /// frame.
    pub fn contact(&self, i: usize) -> Result<(Vector3<f64>, Vector3<f64>), String> {
        match self.hand.contacts[i] {
            ContactSpec::Named(p) => self.shape.surface_point(&p).ok_or_else(|| {
                format!(
                    "the line through {:?} from side {:?} misses the {:?}",
                    p.at, p.side, self.object.shape
                )
            }),
            ContactSpec::Point(c) => {
                let c = Vector3::from(c);
                if !c.iter().all(|x| x.is_finite()) {
                    return Err("not finite".into());
                }
                self.shape
                    .surface_at(&c)
                    .ok_or_else(|| format!("{c:?} is not on the surface of the {:?}", self.shape))
            }
        }
    }

    /// The contact points sigma_i on the surface, object frame.
    pub fn sigma_nominal(&self) -> [Vector3<f64>; GRASP_FINGERS] {
        std::array::from_fn(|i| {
            self.contact(i)
                .map(|c| c.0)
                .unwrap_or_else(|_| Vector3::zeros())
        })
    }

    /// The inward unit normals at the contact points, object frame.
    pub fn inward_normals(&self) -> [Vector3<f64>; GRASP_FINGERS] {
        std::array::from_fn(|i| {
            self.contact(i)
                .map(|c| -c.1)
                .unwrap_or_else(|_| Vector3::zeros())
        })
    }

    /// The measured object pose, frame 0.
    pub fn object_pose(&self) -> Isometry3<f64> {
        PoseSpec {
            position: self.object.position,
            rpy: self.object.rpy,
        }
        .isometry()
    }

    /// The pre-grasp palm pose, frame 0.
    pub fn pregrasp_palm(&self) -> Isometry3<f64> {
        self.object_pose() * self.hand.palm_in_object.isometry()
    }

    /// The object resting centred on the support (its initial orientation turned by the
    /// support's yaw), `above` m higher, frame 0.
    pub fn support_target(&self, above: f64) -> Isometry3<f64> {
        let s = &self.support;
        let z = s.position[2] + 0.5 * s.size[2] + self.shape.half_height() + above;
        let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, s.yaw) * self.object_pose().rotation;
        Isometry3::from_parts(Translation3::new(s.position[0], s.position[1], z), rot)
    }

    /// Open fingertip positions, palm frame: fingers 0-2 `open_clearance` out from their
    /// contacts along the normals, with the palm at its pre-grasp pose; finger 3 at `rest`.
    pub fn open_tips(&self) -> [Vector3<f64>; 4] {
        let b_to_p = self.hand.palm_in_object.isometry().inverse();
        std::array::from_fn(|i| {
            if i < GRASP_FINGERS {
                let (c, n) = self
                    .contact(i)
                    .unwrap_or((Vector3::zeros(), Vector3::zeros()));
                (b_to_p * nalgebra::Point3::from(c + n * self.hand.open_clearance)).coords
            } else {
                Vector3::from(self.hand.rest)
            }
        })
    }
}

/// The shape of `o`, refusing a size field that does not belong to it or a missing one.
fn object_shape(o: &ObjectSpec, file: &Path) -> Result<Shape, MlcMasterError> {
    let bad = |field: &'static str, reason: String| MlcMasterError::Invalid {
        file: file.to_owned(),
        context: "top level".into(),
        field,
        reason,
    };
    let positive = |field: &'static str, v: Option<f64>| match v {
        Some(x) if x.is_finite() && x > 0.0 => Ok(x),
        Some(x) => Err(bad(field, format!("{x} must be finite and > 0 m"))),
        None => Err(bad(field, format!("missing: a {:?} needs it", o.shape))),
    };
    let absent = |field: &'static str, present: bool| {
        if present {
            Err(bad(
                field,
                format!(
                    "does not belong to a {:?} (box: size; cylinder: radius, height; sphere: radius)",
                    o.shape
                ),
            ))
        } else {
            Ok(())
        }
    };
    Ok(match o.shape {
        ShapeKind::Box => {
            absent("object.radius", o.radius.is_some())?;
            absent("object.height", o.height.is_some())?;
            let size = o
                .size
                .ok_or_else(|| bad("object.size", "missing: a box needs it".into()))?;
            for x in size {
                positive("object.size", Some(x))?;
            }
            Shape::Box {
                half: Vector3::from(size) * 0.5,
            }
        }
        ShapeKind::Cylinder => {
            absent("object.size", o.size.is_some())?;
            Shape::Cylinder {
                radius: positive("object.radius", o.radius)?,
                half_height: 0.5 * positive("object.height", o.height)?,
            }
        }
        ShapeKind::Sphere => {
            absent("object.size", o.size.is_some())?;
            absent("object.height", o.height.is_some())?;
            Shape::Sphere {
                radius: positive("object.radius", o.radius)?,
            }
        }
    })
}

pub(super) fn parse<T: DeserializeOwned>(
    table: toml::Table,
    file: &Path,
    context: &str,
) -> Result<T, MlcMasterError> {
    toml::Value::Table(table)
        .try_into()
        .map_err(|source| MlcMasterError::Parse {
            file: file.to_owned(),
            context: context.to_owned(),
            source: Box::new(source),
        })
}
