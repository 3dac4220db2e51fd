//! The phase kinds of a task file, each described here whole: its schema (a `*Spec`), its
//! [`Phase`] variant, how it is parsed and checked in the phase order, and what the sequencer
//! does with it, as data: the [`Motion`] it runs (kinematic or coordinated, with its
//! targets), its [`GraspChange`] and its [`Tolerances`]. The sequencer only runs the two
//! motions, so a new kind is its wire code and name in `handarm_msgs::codes::TaskPhase` plus
//! its arms in this file.

use std::path::Path;

use handarm_msgs::FINGERS;
use nalgebra::Vector3;
use serde::Deserialize;

use super::{GRASP_FINGERS, GainsSpec, Task, parse};
use crate::MlcMasterError;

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
    /// to its open position ([`Task::open_tips`])
    Open,
    /// to its contact point ([`Task::contact`]), `grasp.touch_depth` inside the surface,
    /// from the palm as it is at the phase start; then it presses with the planned force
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

/// Where the phase order stands while a task is checked.
#[derive(Debug, Default)]
pub(super) struct PhaseOrder {
    /// the grasp is closed
    closed: bool,
    /// an approach came since the last release
    approached: bool,
}

impl Phase {
    /// The phase of `kind` from its table (`kind` removed); `index` and `label` name it in
    /// errors.
    pub(super) fn parse(
        kind: &str,
        table: toml::Table,
        file: &Path,
        index: usize,
        label: &str,
    ) -> Result<Phase, MlcMasterError> {
        let context = format!("phase {index} ({label})");
        Ok(match kind {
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
                    name: label.to_owned(),
                    kind: kind.to_owned(),
                    expected: phase_kinds(),
                });
            }
        })
    }

    /// Checks the phase's own fields and its place in the phase order (`order`, updated).
    pub(super) fn check(
        &self,
        task: &Task,
        ctx: &str,
        order: &mut PhaseOrder,
    ) -> Result<(), MlcMasterError> {
        let finite = |a: &[f64]| a.iter().all(|x| x.is_finite());
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !pos(self.timeout()) {
            return Err(task.invalid(ctx, "timeout", "must be finite and > 0"));
        }
        match self {
            Phase::Approach(s) | Phase::Home(s) => {
                if !pos(s.duration) || !pos(s.pos_tol) || !pos(s.rot_tol) || !pos(s.tip_tol) {
                    return Err(task.invalid(
                        ctx,
                        "duration/pos_tol/rot_tol/tip_tol",
                        "must be > 0",
                    ));
                }
                if order.closed {
                    return Err(task.invalid(ctx, "kind", "the grasp is closed: release first"));
                }
                order.approached |= matches!(self, Phase::Approach(_));
            }
            Phase::Close(s) | Phase::Release(s) => {
                if !pos(s.duration) || !pos(s.tip_tol) {
                    return Err(task.invalid(ctx, "duration/tip_tol", "must be > 0"));
                }
                if matches!(self, Phase::Close(_)) {
                    if !order.approached {
                        return Err(task.invalid(ctx, "kind", "close needs an approach before it"));
                    }
                    if order.closed {
                        return Err(task.invalid(ctx, "kind", "the grasp is already closed"));
                    }
                    order.closed = true;
                } else {
                    if !order.closed {
                        return Err(task.invalid(ctx, "kind", "release needs a closed grasp"));
                    }
                    order.closed = false;
                    order.approached = false;
                }
            }
            Phase::Manipulate(s) => {
                task.check_motion(
                    ctx,
                    s.speed,
                    s.angular_speed,
                    s.blend,
                    s.pos_tol,
                    s.rot_tol,
                    s.gains,
                )?;
                if !finite(&s.translate) || !finite(&s.rotate) {
                    return Err(task.invalid(ctx, "translate/rotate", "must be finite"));
                }
                if !order.closed {
                    return Err(task.invalid(
                        ctx,
                        "kind",
                        "manipulate needs a closed grasp (a close phase before it)",
                    ));
                }
            }
            Phase::Place(s) => {
                task.check_motion(
                    ctx,
                    s.speed,
                    s.angular_speed,
                    s.blend,
                    s.pos_tol,
                    s.rot_tol,
                    s.gains,
                )?;
                if !(s.above.is_finite() && s.above >= 0.0) {
                    return Err(task.invalid(ctx, "above", "must be finite and >= 0"));
                }
                if !order.closed {
                    return Err(task.invalid(
                        ctx,
                        "kind",
                        "place needs a closed grasp (a close phase before it)",
                    ));
                }
            }
        }
        Ok(())
    }
}
