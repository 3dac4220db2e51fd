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
mod phase;

pub use bounds::{BOUNDS, Bounds, Range};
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

/// The object "in a previously measured position" (Section 5.2): a box.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// measured centre, frame 0, m
    pub position: [f64; 3],
    /// measured orientation, roll-pitch-yaw, rad
    #[serde(default)]
    pub rpy: [f64; 3],
    /// edge lengths, m
    pub size: [f64; 3],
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

/// The hand: open posture, pre-grasp palm pose, contact points and squeeze.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// open fingertip positions, palm frame, m, fingers 0-3
    pub open: [[f64; 3]; 4],
    /// pre-grasp pose of the palm relative to the object frame b
    pub palm_in_object: PoseSpec,
    /// contact points sigma_i on the box surface, object frame, m, fingers 0-2
    pub contacts: [[f64; 3]; GRASP_FINGERS],
    /// how far inside the surface each contact point is commanded (along the inward face
    /// normal), m: the grasp force k * squeeze of the plant's spring-damper contact (2.108)
    pub squeeze: [f64; GRASP_FINGERS],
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
        let task = Task {
            file: file.to_owned(),
            object: raw.object,
            support: raw.support,
            hand: raw.hand,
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
        if !self.object.size.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(self.invalid(top, "object.size", "edges must be finite and > 0"));
        }
        if !finite(&self.support.position)
            || !self.support.yaw.is_finite()
            || !self.support.size.iter().all(|s| s.is_finite() && *s > 0.0)
        {
            return Err(self.invalid(top, "support", "position, yaw finite; size > 0"));
        }
        if !self.hand.open.iter().all(|p| finite(p)) {
            return Err(self.invalid(top, "hand.open", "must be finite"));
        }
        if !finite(&self.hand.palm_in_object.position) || !finite(&self.hand.palm_in_object.rpy) {
            return Err(self.invalid(top, "hand.palm_in_object", "must be finite"));
        }
        for (i, s) in self.hand.squeeze.iter().enumerate() {
            if !(s.is_finite() && (0.0..0.01).contains(s)) {
                return Err(self.invalid(
                    top,
                    "hand.squeeze",
                    format!("finger {i}: {s} m not in [0, 0.01)"),
                ));
            }
        }
        for i in 0..GRASP_FINGERS {
            if let Err(why) = self.face_normal(i) {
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

    /// Outward normal (object frame) of the box face contact `i` lies on.
    pub fn face_normal(&self, i: usize) -> Result<Vector3<f64>, String> {
        let c = Vector3::from(self.hand.contacts[i]);
        let h = Vector3::from(self.object.size) * 0.5;
        if !c.iter().all(|x| x.is_finite()) {
            return Err("not finite".into());
        }
        let mut best = 0;
        for a in 1..3 {
            if c[a].abs() / h[a] > c[best].abs() / h[best] {
                best = a;
            }
        }
        if (c[best].abs() - h[best]).abs() > 1e-4 {
            return Err(format!(
                "{c:?} is not on the box surface (half sizes {:?})",
                [h.x, h.y, h.z]
            ));
        }
        let mut n = Vector3::zeros();
        n[best] = c[best].signum();
        Ok(n)
    }

    /// The contact points sigma_i on the surface, object frame.
    pub fn sigma_nominal(&self) -> [Vector3<f64>; GRASP_FINGERS] {
        std::array::from_fn(|i| Vector3::from(self.hand.contacts[i]))
    }

    /// The commanded contact points: sigma_i moved `squeeze_i` inside along the face
    /// normal, object frame.
    pub fn squeezed_contacts(&self) -> [Vector3<f64>; GRASP_FINGERS] {
        std::array::from_fn(|i| {
            let n = self.face_normal(i).unwrap_or_else(|_| Vector3::zeros());
            Vector3::from(self.hand.contacts[i]) - n * self.hand.squeeze[i]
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
        let z = s.position[2] + 0.5 * s.size[2] + 0.5 * self.object.size[2] + above;
        let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, s.yaw) * self.object_pose().rotation;
        Isometry3::from_parts(Translation3::new(s.position[0], s.position[1], z), rot)
    }

    /// Open fingertip positions, palm frame.
    pub fn open_tips(&self) -> [Vector3<f64>; 4] {
        std::array::from_fn(|i| Vector3::from(self.hand.open[i]))
    }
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
