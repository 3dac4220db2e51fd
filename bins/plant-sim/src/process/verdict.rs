//! The truth's verdict of a run: what the plant's own state says the task achieved, apart
//! from what the controllers believe (their estimate is built from the fingertips, so a grasp
//! whose fingertips slide along the object can look converged to them).
//!
//! - [`LoadedGrasp`] follows the *loaded grasp*, from the first coordinated phase (the grasp
//!   closed and carrying the object) to the phase that opens the hand, after every
//!   integration step: how far each grasp fingertip slides along the object (its position in
//!   the object frame against where it was when the grasp loaded), the longest time a closed
//!   finger's contact was off, the slip events, the least T1-T4 tension, the worst
//!   friction-cone margin, the least normal force, and how far each normal force strays
//!   from the one the MLC commands (`task/state` `normal_force_ref`, the grasp force it
//!   planned from the load; counted while the hand alone carries the object, off the table
//!   and the support), all over that span only.
//! - [`judge`] turns those figures and the final object pose into named checks against the
//!   task file's `[verdict]` bounds ([`VerdictBounds`]); the run is ok only when every check
//!   passes (a NaN fails every check it enters).
//!
//! Both are simulated-time quantities only, so two lockstep runs give the same verdict.

use std::path::Path;

use handarm_dims::FINGERS;
use handarm_msgs::codes::TaskPhase;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::object::RigidObject;
use crate::{Plant, PlantError};

/// The bounds the truth holds a run to: the `[verdict]` table of the task file (every field
/// optional, defaults below). Units: m, rad, s, N.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct VerdictBounds {
    /// how far a grasp fingertip may slide along the object over the loaded grasp, m
    pub max_slide_m: f64,
    /// the longest a closed finger's contact may be off during the loaded grasp, s
    pub max_contact_gap_s: f64,
    /// slip events allowed during the loaded grasp
    pub max_slip_events: u64,
    /// least T1-T4 tension over the loaded grasp, N (tendons stay tense)
    pub min_tension_n: f64,
    /// least friction-cone margin over the loaded grasp, rad (inside the cone)
    pub min_friction_margin_rad: f64,
    /// largest deviation of a contact's normal force from the MLC's ref over the loaded
    /// grasp, as a fraction of the ref
    pub max_normal_force_error: f64,
    /// final object position against the support target, m
    pub final_pos_tol_m: f64,
    /// final object orientation against the support target, rad
    pub final_rot_tol_rad: f64,
    /// whether the task ends with the object on the support, so that the final pose is
    /// judged (false for a task that ends elsewhere)
    pub final_pose: bool,
}

impl Default for VerdictBounds {
    fn default() -> Self {
        Self {
            max_slide_m: 0.005,
            max_contact_gap_s: 0.02,
            max_slip_events: 0,
            min_tension_n: 0.0,
            min_friction_margin_rad: 0.0,
            max_normal_force_error: 0.15,
            final_pos_tol_m: 0.005,
            final_rot_tol_rad: 0.05,
            final_pose: true,
        }
    }
}

/// The ranges a `[verdict]` bound may take: (field, least, greatest, unit).
const BOUND_RANGES: [(&str, f64, f64, &str); 7] = [
    ("max_slide_m", 1e-4, 0.05, "m"),
    ("max_normal_force_error", 0.01, 10.0, ""),
    ("max_contact_gap_s", 0.0, 1.0, "s"),
    ("min_tension_n", 0.0, 10.0, "N"),
    ("min_friction_margin_rad", 0.0, 1.5, "rad"),
    ("final_pos_tol_m", 1e-4, 0.1, "m"),
    ("final_rot_tol_rad", 1e-4, 1.0, "rad"),
];

#[derive(Debug, Deserialize)]
struct TaskVerdict {
    #[serde(default)]
    verdict: VerdictBounds,
}

impl VerdictBounds {
    /// The `[verdict]` table of the task file `path` (the rest of the file is the MLC's and
    /// is not read here), checked against its ranges.
    pub fn from_task_file(path: &Path) -> Result<Self, PlantError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlantError::TaskFile {
            path: path.to_owned(),
            what: format!("cannot read it: {source}"),
        })?;
        let table: toml::Table = toml::from_str(&text).map_err(|e| PlantError::TaskFile {
            path: path.to_owned(),
            what: e.to_string(),
        })?;
        let verdict = table
            .get("verdict")
            .cloned()
            .unwrap_or_else(|| toml::Value::Table(toml::Table::new()));
        let mut only = toml::Table::new();
        only.insert("verdict".into(), verdict);
        let parsed: TaskVerdict =
            toml::Value::Table(only)
                .try_into()
                .map_err(|e: toml::de::Error| PlantError::TaskFile {
                    path: path.to_owned(),
                    what: format!("[verdict]: {e}"),
                })?;
        parsed.verdict.check(path)?;
        Ok(parsed.verdict)
    }

    fn value(&self, field: &str) -> f64 {
        match field {
            "max_slide_m" => self.max_slide_m,
            "max_contact_gap_s" => self.max_contact_gap_s,
            "min_tension_n" => self.min_tension_n,
            "min_friction_margin_rad" => self.min_friction_margin_rad,
            "max_normal_force_error" => self.max_normal_force_error,
            "final_pos_tol_m" => self.final_pos_tol_m,
            _ => self.final_rot_tol_rad,
        }
    }

    /// Every bound within its range (finite).
    pub fn check(&self, path: &Path) -> Result<(), PlantError> {
        for (field, lo, hi, unit) in BOUND_RANGES {
            let v = self.value(field);
            if !(lo..=hi).contains(&v) {
                return Err(PlantError::TaskFile {
                    path: path.to_owned(),
                    what: format!(
                        "verdict.{field} = {v} {unit}: must be within [{lo}, {hi}] {unit}"
                    ),
                });
            }
        }
        if self.max_slip_events > 1_000_000 {
            return Err(PlantError::TaskFile {
                path: path.to_owned(),
                what: format!(
                    "verdict.max_slip_events = {}: must be within [0, 1000000]",
                    self.max_slip_events
                ),
            });
        }
        Ok(())
    }
}

/// What the plant knows of the task: the last `task/state` it read.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TaskView {
    /// `codes::TaskPhase` of the running phase
    pub phase_kind: u32,
    /// commanded closed on the object, per finger
    pub grasp_closed: [bool; FINGERS],
    /// the normal force the MLC commands, per finger, N (0: none)
    pub normal_force_ref: [f64; FINGERS],
}

/// The loaded grasp's figures, as written in `plant-sim.json` (`null` where the grasp never
/// loaded or a figure never had a sample).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadedGraspFigures {
    /// simulated time the grasp loaded (first coordinated phase), s
    pub start_s: Option<f64>,
    /// simulated time the hand opened, s (`null`: still loaded at the end)
    pub end_s: Option<f64>,
    /// per finger, the largest slide of the fingertip along the object, m (0 for fingers
    /// not closed on it)
    pub max_slide_m: [f64; FINGERS],
    /// first time a fingertip had slid `max_slide_m` (the bound) along the object, s
    pub first_slide_over_bound_s: Option<f64>,
    /// the longest a closed finger's contact was off, s
    pub max_contact_gap_s: f64,
    /// first slip event of a closed finger during the loaded grasp, s
    pub first_slip_s: Option<f64>,
    /// slip events per finger during the loaded grasp
    pub slip_events: [u64; FINGERS],
    /// per finger, least T1-T4 tension, N (`null` for a finger not closed on the object)
    pub min_tension_t1_t4_n: [Option<f64>; FINGERS],
    /// least friction-cone margin of the closed fingers' active contacts, rad
    pub min_friction_margin_rad: Option<f64>,
    /// least normal force of a closed finger's active contact, N
    pub min_normal_force_n: Option<f64>,
    /// per finger, the mean normal force over the loaded grasp, N (`null` for a finger not
    /// closed on the object)
    pub mean_normal_force_n: [Option<f64>; FINGERS],
    /// per finger, the MLC's normal force ref when the grasp loaded, N
    pub normal_force_ref_n: [Option<f64>; FINGERS],
    /// the largest |normal force - ref| / ref of a closed finger with a ref over the loaded
    /// grasp while the object touches neither the table nor the support (`null`: no ref was
    /// commanded)
    pub max_normal_force_error: Option<f64>,
}

/// Follows the loaded grasp after every integration step.
#[derive(Debug, Clone)]
pub struct LoadedGrasp {
    slide_bound_m: f64,
    /// fingertips in the object frame when the grasp loaded
    anchors: Option<[Vector3<f64>; FINGERS]>,
    closed: [bool; FINGERS],
    ended: bool,
    start_s: Option<f64>,
    end_s: Option<f64>,
    slips_at_start: [u64; FINGERS],
    max_slide: [f64; FINGERS],
    first_over: Option<f64>,
    first_slip: Option<f64>,
    gap_since: [Option<f64>; FINGERS],
    max_gap: f64,
    slips: [u64; FINGERS],
    min_tension: [f64; FINGERS],
    min_margin: Option<f64>,
    min_normal: Option<f64>,
    normal_sum: [f64; FINGERS],
    normal_n: [u64; FINGERS],
    normal_ref: [Option<f64>; FINGERS],
    max_force_error: Option<f64>,
}

impl LoadedGrasp {
    /// A tracker that notes when a slide first reaches `slide_bound_m`.
    pub fn new(slide_bound_m: f64) -> Self {
        Self {
            slide_bound_m,
            anchors: None,
            closed: [false; FINGERS],
            ended: false,
            start_s: None,
            end_s: None,
            slips_at_start: [0; FINGERS],
            max_slide: [0.0; FINGERS],
            first_over: None,
            first_slip: None,
            gap_since: [None; FINGERS],
            max_gap: 0.0,
            slips: [0; FINGERS],
            min_tension: [f64::INFINITY; FINGERS],
            min_margin: None,
            min_normal: None,
            normal_sum: [0.0; FINGERS],
            normal_n: [0; FINGERS],
            normal_ref: [None; FINGERS],
            max_force_error: None,
        }
    }

    /// Whether the grasp is loaded now.
    pub fn loaded(&self) -> bool {
        self.anchors.is_some() && !self.ended
    }

    /// Takes in the plant's state after a step, under the task state `task`.
    pub fn observe(&mut self, plant: &Plant, task: Option<&TaskView>) {
        let t = plant.time();
        if let Some(task) = task {
            let closed = task.grasp_closed.iter().any(|c| *c);
            if self.anchors.is_none()
                && closed
                && TaskPhase::try_from(task.phase_kind).is_ok_and(TaskPhase::is_coordinated)
            {
                let inv = plant.object().pose().inverse();
                let tips = plant.tip_positions();
                self.anchors = Some(std::array::from_fn(|i| {
                    (inv * Point3::from(Vector3::from(tips[i]))).coords
                }));
                self.closed = task.grasp_closed;
                self.start_s = Some(t);
                self.normal_ref = std::array::from_fn(|i| {
                    (task.grasp_closed[i] && task.normal_force_ref[i] > 0.0)
                        .then_some(task.normal_force_ref[i])
                });
                self.slips_at_start = plant.contacts().map(|c| c.slips);
            } else if self.loaded() && !closed {
                self.ended = true;
                self.end_s = Some(t);
            }
        }
        // nothing to follow before the grasp loads and after the hand opens
        let Some(anchors) = self.anchors.filter(|_| !self.ended) else {
            return;
        };
        let object = plant.object().pose();
        let inv = object.inverse();
        let tips = plant.tip_positions();
        let contacts = plant.contacts();
        for i in 0..FINGERS {
            if !self.closed[i] {
                continue;
            }
            let now = (inv * Point3::from(Vector3::from(tips[i]))).coords;
            let slide = (now - anchors[i]).norm();
            // NaN stays visible: max with NaN would drop it
            if slide.is_nan() || slide > self.max_slide[i] {
                self.max_slide[i] = slide;
            }
            if self.first_over.is_none() && (slide.is_nan() || slide >= self.slide_bound_m) {
                self.first_over = Some(t);
            }
            let c = &contacts[i];
            // a contact that is off presses with 0 N
            let normal = if c.active {
                normal_force(plant.object(), &now, &c.force)
            } else {
                0.0
            };
            self.slips[i] = c.slips - self.slips_at_start[i];
            if self.slips[i] > 0 && self.first_slip.is_none() {
                self.first_slip = Some(t);
            }
            if c.active {
                self.gap_since[i] = None;
                self.min_margin = Some(self.min_margin.map_or(c.margin, |m| m.min(c.margin)));
                let n = normal;
                self.min_normal = Some(self.min_normal.map_or(n, |m| m.min(n)));
                self.normal_sum[i] += n;
                self.normal_n[i] += 1;
            } else {
                let since = *self.gap_since[i].get_or_insert(t);
                self.max_gap = self.max_gap.max(t - since);
            }
            // against the ref the MLC commands now, while the hand alone carries the object:
            // the plan is for the object in the hand, not for one the table or the support
            // still holds up (or holds still)
            let reference = task.map_or(0.0, |v| v.normal_force_ref[i]);
            if reference > 0.0 && !plant.object_on_ground() {
                let e = (normal - reference).abs() / reference;
                if e.is_nan() || self.max_force_error.is_none_or(|m| e > m) {
                    self.max_force_error = Some(e);
                }
            }
            let tension = plant.tendon_tensions(i);
            for f in &tension[..4] {
                self.min_tension[i] = self.min_tension[i].min(*f);
            }
        }
    }

    /// The figures so far.
    pub fn figures(&self) -> LoadedGraspFigures {
        let any = self.anchors.is_some();
        LoadedGraspFigures {
            start_s: self.start_s,
            end_s: self.end_s,
            max_slide_m: self.max_slide,
            first_slide_over_bound_s: self.first_over,
            max_contact_gap_s: self.max_gap,
            first_slip_s: self.first_slip,
            slip_events: self.slips,
            min_tension_t1_t4_n: std::array::from_fn(|i| {
                (any && self.closed[i] && self.min_tension[i].is_finite())
                    .then_some(self.min_tension[i])
            }),
            min_friction_margin_rad: self.min_margin,
            min_normal_force_n: self.min_normal,
            mean_normal_force_n: std::array::from_fn(|i| {
                (self.closed[i] && self.normal_n[i] > 0)
                    .then(|| self.normal_sum[i] / self.normal_n[i] as f64)
            }),
            normal_force_ref_n: self.normal_ref,
            max_normal_force_error: self.max_force_error,
        }
    }
}

/// The normal component of the fingertip's force on the object: along the inward normal of
/// the object's surface at the point nearest the fingertip (`local`: the fingertip in the
/// object frame; the plant's shape), N.
fn normal_force(object: &RigidObject, local: &Vector3<f64>, force: &[f64; 3]) -> f64 {
    let outward = object.surface_point(local).normal;
    let inward = object.rot * -outward;
    inward.dot(&Vector3::from(*force))
}

/// One named check of the verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// what is checked
    pub name: &'static str,
    /// whether it passed
    pub ok: bool,
    /// the measured figure (`null` if there was none)
    pub value: Option<f64>,
    /// the bound it is held to
    pub bound: f64,
    /// unit of value and bound
    pub unit: &'static str,
}

/// The truth's verdict, as written in `plant-sim.json` under `truth`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthVerdict {
    /// "ok" when every check passed, else "failed"
    pub result: &'static str,
    /// one sentence per failed check
    pub failed: Vec<String>,
    /// every check
    pub checks: Vec<Check>,
}

/// Judges the run: the loaded grasp's figures and the final object pose errors (position,
/// m; orientation, rad) against `bounds`.
pub fn judge(
    grasp: &LoadedGraspFigures,
    final_pos_err_m: f64,
    final_rot_err_rad: f64,
    bounds: &VerdictBounds,
) -> TruthVerdict {
    let loaded = grasp.start_s.is_some();
    let at_most = |name, value: Option<f64>, bound: f64, unit| Check {
        name,
        ok: value.is_some_and(|v| v <= bound),
        value,
        bound,
        unit,
    };
    let at_least = |name, value: Option<f64>, bound: f64, unit| Check {
        name,
        ok: value.is_some_and(|v| v >= bound),
        value,
        bound,
        unit,
    };
    let worst_slide = grasp.max_slide_m.iter().copied().fold(0.0, |a: f64, b| {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else {
            a.max(b)
        }
    });
    let slips: u64 = grasp.slip_events.iter().sum();
    let least_tension = grasp
        .min_tension_t1_t4_n
        .iter()
        .flatten()
        .copied()
        .reduce(f64::min);
    let mut checks = vec![
        Check {
            name: "grasp_loaded",
            ok: loaded,
            value: grasp.start_s,
            bound: 0.0,
            unit: "s",
        },
        at_most(
            "slide_along_fingertips",
            loaded.then_some(worst_slide),
            bounds.max_slide_m,
            "m",
        ),
        at_most(
            "contact_gap",
            loaded.then_some(grasp.max_contact_gap_s),
            bounds.max_contact_gap_s,
            "s",
        ),
        at_most(
            "slip_events",
            loaded.then_some(slips as f64),
            bounds.max_slip_events as f64,
            "events",
        ),
        at_least("least_tension", least_tension, bounds.min_tension_n, "N"),
        at_least(
            "friction_margin",
            grasp.min_friction_margin_rad,
            bounds.min_friction_margin_rad,
            "rad",
        ),
    ];
    // a grasp commanded by position only has no ref to be held to
    if grasp.normal_force_ref_n.iter().any(Option::is_some) {
        checks.push(at_most(
            "normal_force",
            grasp.max_normal_force_error,
            bounds.max_normal_force_error,
            "of the ref",
        ));
    }
    if bounds.final_pose {
        checks.push(at_most(
            "final_position",
            Some(final_pos_err_m),
            bounds.final_pos_tol_m,
            "m",
        ));
        checks.push(at_most(
            "final_orientation",
            Some(final_rot_err_rad),
            bounds.final_rot_tol_rad,
            "rad",
        ));
    }
    let failed: Vec<String> = checks
        .iter()
        .filter(|c| !c.ok)
        .map(|c| match c.value {
            Some(v) => format!(
                "{}: {v} {} against the bound {} {}",
                c.name, c.unit, c.bound, c.unit
            ),
            None => format!("{}: no figure (the grasp never loaded)", c.name),
        })
        .collect();
    TruthVerdict {
        result: if failed.is_empty() { "ok" } else { "failed" },
        failed,
        checks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn held() -> LoadedGraspFigures {
        LoadedGraspFigures {
            start_s: Some(6.9),
            end_s: Some(26.6),
            max_slide_m: [3e-4, 1e-4, 1e-4, 0.0],
            first_slide_over_bound_s: None,
            max_contact_gap_s: 0.0,
            first_slip_s: None,
            slip_events: [0; FINGERS],
            min_tension_t1_t4_n: [Some(2.8), Some(4.4), Some(4.3), None],
            min_friction_margin_rad: Some(0.05),
            min_normal_force_n: Some(0.5),
            mean_normal_force_n: [Some(1.5), Some(0.75), Some(0.75), None],
            normal_force_ref_n: [Some(1.48), Some(0.74), Some(0.74), None],
            max_normal_force_error: Some(0.1),
        }
    }

    fn failed_names(v: &TruthVerdict) -> Vec<&'static str> {
        v.checks.iter().filter(|c| !c.ok).map(|c| c.name).collect()
    }

    #[test]
    fn a_held_grasp_placed_within_the_bounds_is_ok() {
        let v = judge(&held(), 1.6e-4, 1.1e-3, &VerdictBounds::default());
        assert_eq!(v.result, "ok", "{:?}", v.failed);
        // 6 of the loaded grasp, the normal force, 2 of the final pose
        assert_eq!(v.checks.len(), 9);
    }

    #[test]
    fn a_slide_along_the_fingertips_fails_even_when_the_object_ends_in_place() {
        let mut g = held();
        g.max_slide_m[1] = 0.03;
        g.first_slide_over_bound_s = Some(7.6);
        let v = judge(&g, 1e-4, 1e-3, &VerdictBounds::default());
        assert_eq!(v.result, "failed");
        assert_eq!(failed_names(&v), ["slide_along_fingertips"]);
        assert!(
            v.failed[0].contains("0.03 m against the bound 0.005 m"),
            "{:?}",
            v.failed
        );
    }

    #[test]
    fn a_grasp_that_never_loaded_is_not_ok() {
        let g = LoadedGrasp::new(0.005).figures();
        let v = judge(&g, 1e-4, 1e-3, &VerdictBounds::default());
        assert_eq!(v.result, "failed");
        let names = failed_names(&v);
        assert!(
            names.contains(&"grasp_loaded") && names.contains(&"least_tension"),
            "{names:?}"
        );
    }

    #[test]
    fn nan_and_a_blown_up_object_fail_every_check_they_enter() {
        let mut g = held();
        g.max_slide_m[0] = f64::NAN;
        g.min_friction_margin_rad = Some(f64::NAN);
        let v = judge(&g, 1.4e13, f64::NAN, &VerdictBounds::default());
        assert_eq!(
            failed_names(&v),
            [
                "slide_along_fingertips",
                "friction_margin",
                "final_position",
                "final_orientation"
            ]
        );
    }

    #[test]
    fn slips_a_gap_slack_tendons_and_the_cone_edge_fail_their_checks() {
        let mut g = held();
        g.slip_events = [0, 3, 0, 0];
        g.max_contact_gap_s = 0.05;
        g.min_tension_t1_t4_n[2] = Some(-0.1);
        g.min_friction_margin_rad = Some(-0.01);
        let v = judge(&g, 1e-4, 1e-3, &VerdictBounds::default());
        assert_eq!(
            failed_names(&v),
            [
                "contact_gap",
                "slip_events",
                "least_tension",
                "friction_margin"
            ]
        );
    }

    #[test]
    fn a_normal_force_off_its_ref_fails_and_a_position_grasp_has_no_force_check() {
        let b = VerdictBounds::default();
        let mut g = held();
        g.max_normal_force_error = Some(0.2);
        let v = judge(&g, 0.001, 0.01, &b);
        assert_eq!(failed_names(&v), vec!["normal_force"]);
        g.normal_force_ref_n = [None; FINGERS];
        g.max_normal_force_error = None;
        let v = judge(&g, 0.001, 0.01, &b);
        assert_eq!(v.result, "ok");
        assert!(v.checks.iter().all(|c| c.name != "normal_force"));
    }

    #[test]
    fn a_task_ending_elsewhere_skips_the_final_pose() {
        let b = VerdictBounds {
            final_pose: false,
            ..VerdictBounds::default()
        };
        let v = judge(&held(), 0.2, 1.0, &b);
        assert_eq!(v.result, "ok");
        assert!(v.checks.iter().all(|c| !c.name.starts_with("final_")));
    }

    #[test]
    fn verdict_bounds_come_from_the_task_file_and_are_range_checked() {
        let dir = std::env::temp_dir().join(format!("verdict-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("task.toml");
        std::fs::write(&f, "[object]\nsize = 1\n[verdict]\nmax_slide_m = 0.003\n").unwrap();
        let b = VerdictBounds::from_task_file(&f).unwrap();
        assert_eq!(b.max_slide_m, 0.003);
        assert_eq!(b.final_pos_tol_m, VerdictBounds::default().final_pos_tol_m);
        std::fs::write(&f, "[verdict]\nfinal_pos_tol_m = 1e9\n").unwrap();
        let e = VerdictBounds::from_task_file(&f).unwrap_err().to_string();
        assert!(
            e.contains("task.toml")
                && e.contains(
                    "verdict.final_pos_tol_m = 1000000000 m: must be within [0.0001, 0.1] m"
                ),
            "{e}"
        );
        std::fs::write(&f, "[verdict]\nmax_slid_m = 0.003\n").unwrap();
        let e = VerdictBounds::from_task_file(&f).unwrap_err().to_string();
        assert!(e.contains("max_slid_m"), "an unknown field is named: {e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
