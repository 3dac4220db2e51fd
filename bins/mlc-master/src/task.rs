//! The task file (TOML): the measured object, the support block, the grasp, the MLC
//! configuration and the phases of thesis Section 5.2.
//!
//! Every table refuses unknown fields. Phases are `[[phase]]` tables whose `kind` selects
//! the schema (`approach`, `close`, `manipulate`, `place`, `release`, `home`); an unknown kind
//! fails at once, naming the phase and the kind. Errors name the file, the phase (index and
//! name) and the field. [`Task::load`] parses and validates, including the phase order (a
//! coordinated phase needs a closed grasp).
//!
//! A phase kind is described here whole: its schema (a `*Spec`), its [`Phase`] variant, and
//! what the sequencer does with it, as data: the [`Motion`] it runs (kinematic or
//! coordinated, with its targets), its [`GraspChange`] and its [`Tolerances`]. The sequencer
//! only runs the two motions, so a new kind is its wire code and name in
//! `handarm_msgs::codes::TaskPhase` plus its arms in this file.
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
use handarm_msgs::FINGERS;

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

fn default_transition() -> f64 {
    0.5
}
fn default_pos_tol() -> f64 {
    0.002
}
fn default_rot_tol() -> f64 {
    0.02
}
fn default_tip_tol() -> f64 {
    0.002
}
fn default_blend() -> f64 {
    0.5
}
fn default_angular_speed() -> f64 {
    0.2
}

/// Approach: the arm alone brings the palm to the pre-grasp pose; the hand opens.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApproachSpec {
    /// phase name (default: the kind)
    pub name: Option<String>,
    /// minimum-jerk duration of the palm move, s
    pub duration: f64,
    /// timeout, s from the phase start
    pub timeout: f64,
    /// palm position tolerance, m
    #[serde(default = "default_pos_tol")]
    pub pos_tol: f64,
    /// palm orientation tolerance, rad
    #[serde(default = "default_rot_tol")]
    pub rot_tol: f64,
    /// fingertip tolerance, m
    #[serde(default = "default_tip_tol")]
    pub tip_tol: f64,
}

/// Close, release: the arm holds; fingertips move (min-jerk) to the contacts / open.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandMoveSpec {
    /// phase name (default: the kind)
    pub name: Option<String>,
    /// minimum-jerk duration of the fingertip moves, s
    pub duration: f64,
    /// timeout, s
    pub timeout: f64,
    /// fingertip tolerance, m
    #[serde(default = "default_tip_tol")]
    pub tip_tol: f64,
}

/// Manipulate: the object reference moves by a translation and a rotation about its origin,
/// at constant speed with blended ends; hand and arm together (4.32).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManipulateSpec {
    /// phase name (default: the kind)
    pub name: Option<String>,
    /// object translation, frame 0, m
    #[serde(default)]
    pub translate: [f64; 3],
    /// object rotation about its origin, scaled axis in frame 0, rad
    #[serde(default)]
    pub rotate: [f64; 3],
    /// constant linear speed, m/s
    pub speed: f64,
    /// constant angular speed, rad/s
    #[serde(default = "default_angular_speed")]
    pub angular_speed: f64,
    /// blend time of each end, s
    #[serde(default = "default_blend")]
    pub blend: f64,
    /// new gains from the phase start
    pub gains: Option<GainsSpec>,
    /// timeout, s
    pub timeout: f64,
    /// object position tolerance at the end, m
    #[serde(default = "default_pos_tol")]
    pub pos_tol: f64,
    /// object orientation tolerance at the end, rad
    #[serde(default = "default_rot_tol")]
    pub rot_tol: f64,
}

/// Place: the object reference moves to the pose resting centred on the support, `above`
/// higher, at constant speed with blended ends.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaceSpec {
    /// phase name (default: the kind)
    pub name: Option<String>,
    /// height above the resting pose, m
    #[serde(default)]
    pub above: f64,
    /// constant linear speed, m/s
    pub speed: f64,
    /// constant angular speed, rad/s
    #[serde(default = "default_angular_speed")]
    pub angular_speed: f64,
    /// blend time of each end, s
    #[serde(default = "default_blend")]
    pub blend: f64,
    /// new gains from the phase start
    pub gains: Option<GainsSpec>,
    /// timeout, s
    pub timeout: f64,
    /// object position tolerance at the end, m
    #[serde(default = "default_pos_tol")]
    pub pos_tol: f64,
    /// object orientation tolerance at the end, rad
    #[serde(default = "default_rot_tol")]
    pub rot_tol: f64,
}

/// Home: the arm brings the palm back to its initial pose, hand open.
pub type HomeSpec = ApproachSpec;

/// One phase of the task.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Section 5.2, first item
    Approach(ApproachSpec),
    /// second item
    Close(HandMoveSpec),
    /// third item (lift, rotate in the air)
    Manipulate(ManipulateSpec),
    /// fourth item
    Place(PlaceSpec),
    /// fifth item
    Release(HandMoveSpec),
    /// last item
    Home(HomeSpec),
}

/// The phase kinds a task file may name, as written in the file.
pub fn phase_kinds() -> String {
    use handarm_msgs::codes::TaskPhase;
    let kinds: Vec<&str> = TaskPhase::ALL
        .iter()
        .filter(|k| !k.is_end())
        .map(|k| k.name())
        .collect();
    kinds.join(", ")
}

/// Where the palm goal p' goes in a kinematic phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PalmTarget {
    /// stays where it is
    Hold,
    /// to the pre-grasp pose relative to the measured object ([`Task::pregrasp_palm`])
    PreGrasp,
    /// back to the palm pose measured at the start of the task
    Initial,
}

/// Where a fingertip goes in a kinematic phase (palm frame, minimum jerk).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TipTarget {
    /// stays where it is
    Hold,
    /// to its open position (`hand.open`)
    Open,
    /// to its contact point moved `squeeze` inside the surface ([`Task::squeezed_contacts`]),
    /// from the palm as it is at the phase start
    Contact,
}

/// What a phase does to the grasp when it starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspChange {
    /// nothing
    Keep,
    /// the grasp fingers are commanded closed on the object
    Close,
    /// every finger is commanded open; the grasp geometry and the MLC are dropped
    Open,
}

/// Where the object reference goes in a coordinated phase, from where it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectTarget {
    /// by a translation (frame 0, m) and a rotation about the object origin (scaled axis,
    /// frame 0, rad)
    By {
        /// translation, m
        translate: Vector3<f64>,
        /// rotation, rad
        rotate: Vector3<f64>,
    },
    /// to the pose resting centred on the support, `above` m higher ([`Task::support_target`])
    Support {
        /// height above the resting pose, m
        above: f64,
    },
}

/// What the sequencer does during a phase: every kind is one of these two motions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// The arm and the fingertips on their own minimum-jerk paths, no object model.
    Kinematic {
        /// the palm goal's end
        palm: PalmTarget,
        /// each fingertip's end
        tips: [TipTarget; FINGERS],
        /// minimum-jerk duration, s
        duration: f64,
        /// whether convergence also needs the palm at its end (within `pos`/`rot`)
        check_palm: bool,
    },
    /// The object reference on a constant-velocity path with blended ends, hand and arm
    /// together through the MLC law (4.32).
    Coordinated {
        /// the path's end
        target: ObjectTarget,
        /// linear speed, m/s
        speed: f64,
        /// angular speed, rad/s
        angular_speed: f64,
        /// blend time of each end, s
        blend: f64,
        /// new gains from the phase start
        gains: Option<GainsSpec>,
    },
}

/// The convergence tolerances of a phase (infinite: not checked).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// palm (kinematic) or object (coordinated) position, m
    pub pos: f64,
    /// palm or object orientation, rad
    pub rot: f64,
    /// fingertips against their ends, m
    pub tip: f64,
}

impl Phase {
    /// The kind as written in the file (the wire code's name).
    pub fn kind(&self) -> &'static str {
        self.code().name()
    }

    /// The name (the kind if unnamed).
    pub fn name(&self) -> &str {
        let n = match self {
            Phase::Approach(s) | Phase::Home(s) => &s.name,
            Phase::Close(s) | Phase::Release(s) => &s.name,
            Phase::Manipulate(s) => &s.name,
            Phase::Place(s) => &s.name,
        };
        n.as_deref().unwrap_or(self.kind())
    }

    /// The timeout, s.
    pub fn timeout(&self) -> f64 {
        match self {
            Phase::Approach(s) | Phase::Home(s) => s.timeout,
            Phase::Close(s) | Phase::Release(s) => s.timeout,
            Phase::Manipulate(s) => s.timeout,
            Phase::Place(s) => s.timeout,
        }
    }

    /// The wire code of `task/state`.
    pub fn code(&self) -> handarm_msgs::codes::TaskPhase {
        use handarm_msgs::codes::TaskPhase as P;
        match self {
            Phase::Approach(_) => P::Approach,
            Phase::Close(_) => P::Close,
            Phase::Manipulate(_) => P::Manipulate,
            Phase::Place(_) => P::Place,
            Phase::Release(_) => P::Release,
            Phase::Home(_) => P::Home,
        }
    }

    /// Whether hand and arm move the grasped object together (manipulate, place).
    pub fn coordinated(&self) -> bool {
        self.code().is_coordinated()
    }

    /// What the phase does to the grasp when it starts.
    pub fn grasp_change(&self) -> GraspChange {
        match self {
            Phase::Close(_) => GraspChange::Close,
            Phase::Approach(_) | Phase::Home(_) | Phase::Release(_) => GraspChange::Open,
            Phase::Manipulate(_) | Phase::Place(_) => GraspChange::Keep,
        }
    }

    /// The motion the sequencer runs.
    pub fn motion(&self) -> Motion {
        let grasp_tips: [TipTarget; FINGERS] = std::array::from_fn(|i| {
            if i < GRASP_FINGERS {
                TipTarget::Contact
            } else {
                TipTarget::Hold
            }
        });
        let kinematic = |palm, tips, duration, check_palm| Motion::Kinematic {
            palm,
            tips,
            duration,
            check_palm,
        };
        match self {
            Phase::Approach(s) => kinematic(
                PalmTarget::PreGrasp,
                [TipTarget::Open; FINGERS],
                s.duration,
                true,
            ),
            Phase::Home(s) => kinematic(
                PalmTarget::Initial,
                [TipTarget::Open; FINGERS],
                s.duration,
                true,
            ),
            Phase::Close(s) => kinematic(PalmTarget::Hold, grasp_tips, s.duration, false),
            Phase::Release(s) => kinematic(
                PalmTarget::Hold,
                [TipTarget::Open; FINGERS],
                s.duration,
                false,
            ),
            Phase::Manipulate(m) => Motion::Coordinated {
                target: ObjectTarget::By {
                    translate: Vector3::from(m.translate),
                    rotate: Vector3::from(m.rotate),
                },
                speed: m.speed,
                angular_speed: m.angular_speed,
                blend: m.blend,
                gains: m.gains,
            },
            Phase::Place(p) => Motion::Coordinated {
                target: ObjectTarget::Support { above: p.above },
                speed: p.speed,
                angular_speed: p.angular_speed,
                blend: p.blend,
                gains: p.gains,
            },
        }
    }

    /// The convergence tolerances.
    pub fn tolerances(&self) -> Tolerances {
        let t = |pos, rot, tip| Tolerances { pos, rot, tip };
        let inf = f64::INFINITY;
        match self {
            Phase::Approach(s) | Phase::Home(s) => t(s.pos_tol, s.rot_tol, s.tip_tol),
            Phase::Close(s) | Phase::Release(s) => t(inf, inf, s.tip_tol),
            Phase::Manipulate(s) => t(s.pos_tol, s.rot_tol, inf),
            Phase::Place(s) => t(s.pos_tol, s.rot_tol, inf),
        }
    }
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
            let context = format!("phase {index} ({label})");
            let phase = match kind.as_str() {
                "approach" => Phase::Approach(parse(table, file, &context)?),
                "close" => Phase::Close(parse(table, file, &context)?),
                "manipulate" => Phase::Manipulate(parse(table, file, &context)?),
                "place" => Phase::Place(parse(table, file, &context)?),
                "release" => Phase::Release(parse(table, file, &context)?),
                "home" => Phase::Home(parse(table, file, &context)?),
                _ => {
                    return Err(MlcMasterError::UnknownPhaseKind {
                        file: file.to_owned(),
                        index,
                        name: label,
                        kind,
                        expected: phase_kinds(),
                    });
                }
            };
            phases.push(phase);
        }
        let task = Task {
            file: file.to_owned(),
            object: raw.object,
            support: raw.support,
            hand: raw.hand,
            mlc: raw.mlc,
            phases,
        };
        task.validate()?;
        Ok(task)
    }

    fn invalid(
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
        let mut closed = false;
        let mut approached = false;
        for (i, p) in self.phases.iter().enumerate() {
            let ctx = format!("phase {i} ({})", p.name());
            let pos = |x: f64| x.is_finite() && x > 0.0;
            if !pos(p.timeout()) {
                return Err(self.invalid(&ctx, "timeout", "must be finite and > 0"));
            }
            match p {
                Phase::Approach(s) | Phase::Home(s) => {
                    if !pos(s.duration) || !pos(s.pos_tol) || !pos(s.rot_tol) || !pos(s.tip_tol) {
                        return Err(self.invalid(
                            &ctx,
                            "duration/pos_tol/rot_tol/tip_tol",
                            "must be > 0",
                        ));
                    }
                    if closed {
                        return Err(self.invalid(
                            &ctx,
                            "kind",
                            "the grasp is closed: release first",
                        ));
                    }
                    approached |= matches!(p, Phase::Approach(_));
                }
                Phase::Close(s) | Phase::Release(s) => {
                    if !pos(s.duration) || !pos(s.tip_tol) {
                        return Err(self.invalid(&ctx, "duration/tip_tol", "must be > 0"));
                    }
                    if matches!(p, Phase::Close(_)) {
                        if !approached {
                            return Err(self.invalid(
                                &ctx,
                                "kind",
                                "close needs an approach before it",
                            ));
                        }
                        if closed {
                            return Err(self.invalid(&ctx, "kind", "the grasp is already closed"));
                        }
                        closed = true;
                    } else {
                        if !closed {
                            return Err(self.invalid(&ctx, "kind", "release needs a closed grasp"));
                        }
                        closed = false;
                        approached = false;
                    }
                }
                Phase::Manipulate(s) => {
                    self.check_motion(
                        &ctx,
                        s.speed,
                        s.angular_speed,
                        s.blend,
                        s.pos_tol,
                        s.rot_tol,
                        s.gains,
                    )?;
                    if !finite(&s.translate) || !finite(&s.rotate) {
                        return Err(self.invalid(&ctx, "translate/rotate", "must be finite"));
                    }
                    if !closed {
                        return Err(self.invalid(
                            &ctx,
                            "kind",
                            "manipulate needs a closed grasp (a close phase before it)",
                        ));
                    }
                }
                Phase::Place(s) => {
                    self.check_motion(
                        &ctx,
                        s.speed,
                        s.angular_speed,
                        s.blend,
                        s.pos_tol,
                        s.rot_tol,
                        s.gains,
                    )?;
                    if !(s.above.is_finite() && s.above >= 0.0) {
                        return Err(self.invalid(&ctx, "above", "must be finite and >= 0"));
                    }
                    if !closed {
                        return Err(self.invalid(
                            &ctx,
                            "kind",
                            "place needs a closed grasp (a close phase before it)",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn check_motion(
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

fn parse<T: DeserializeOwned>(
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
