//! The run summary `plant-sim.json` (docs/DESIGN.md, "Run summaries and verdicts"): the
//! run-long extremes observed after every integration step ([`RunExtremes`]), the final
//! object pose measured against where the task should leave it ([`support_target`]), the
//! loaded grasp's figures and the truth's verdict (`verdict`), and the file itself
//! ([`write_summary`]). Only simulated-time quantities, so that two
//! lockstep runs give the same bytes.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::verdict::{LoadedGrasp, LoadedGraspFigures, TruthVerdict, VerdictBounds, judge};
use crate::{Plant, PlantError, Scene};

/// Name of the run summary in `--run-dir`.
pub const SUMMARY_FILE: &str = "plant-sim.json";

/// A pose as written in `plant-sim.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseJson {
    /// position, world, m
    pub position: [f64; 3],
    /// unit quaternion [x, y, z, w], body to world
    pub orientation: [f64; 4],
}

impl From<&Isometry3<f64>> for PoseJson {
    fn from(p: &Isometry3<f64>) -> Self {
        let q = p.rotation.quaternion();
        Self {
            position: p.translation.vector.into(),
            orientation: [q.i, q.j, q.k, q.w],
        }
    }
}

/// `plant-sim.json` (docs/DESIGN.md, "Run summaries and verdicts"): simulated-time,
/// deterministic quantities only.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// simulated time at the end, s
    pub sim_time_s: f64,
    /// ticks integrated
    pub ticks: u64,
    /// object pose at the end, world
    pub final_object_pose: PoseJson,
    /// the object resting centred on the support block ([`support_target`])
    pub support_target: PoseJson,
    /// distance of the final object position from the target, m
    pub final_pos_err_m: f64,
    /// rotation angle between the final object orientation and the target, rad
    pub final_rot_err_rad: f64,
    /// per finger, least T1-T4 tension over every integration step of the run, N
    pub min_tension_t1_t4_n: [f64; 4],
    /// least friction-cone margin over every active fingertip contact and step, rad
    /// (`null` if no contact was ever active)
    pub min_friction_margin_rad: Option<f64>,
    /// slip events per finger
    pub slip_events: [u64; 4],
    /// max over steps and arm joints of |qdot| / URDF velocity limit
    pub max_arm_qdot_ratio: f64,
    /// the figures over the loaded grasp only (first coordinated phase to the hand opening),
    /// apart from the whole-run figures above
    pub loaded_grasp: LoadedGraspFigures,
    /// the truth's verdict: the loaded grasp and the final pose against the task's bounds
    pub truth: TruthVerdict,
}

/// Where the task should leave the object: resting centred on the top face of the support
/// block, its initial orientation (scene `object.rpy`) turned by the support's yaw, its
/// center of mass the shape's half extent along world z above the face.
pub fn support_target(scene: &Scene) -> Isometry3<f64> {
    let s = &scene.support;
    let o = &scene.object;
    let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, s.yaw);
    let rest = UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]);
    let up = rest.inverse_transform_vector(&Vector3::z());
    let z = s.position[2] + 0.5 * s.size[2] + scene.object_shape().half_extent(&up);
    Isometry3::from_parts(
        Translation3::new(s.position[0], s.position[1], z),
        yaw * rest,
    )
}

/// The run-long extremes the summary reports, updated after every integration step.
#[derive(Debug, Clone)]
pub struct RunExtremes {
    velocity_limit: [f64; 6],
    min_tension: [f64; 4],
    min_margin: Option<f64>,
    max_qdot_ratio: f64,
}

impl RunExtremes {
    /// Extremes for an arm with these joint velocity limits, rad/s.
    pub fn new(velocity_limit: [f64; 6]) -> Self {
        Self {
            velocity_limit,
            min_tension: [f64::INFINITY; 4],
            min_margin: None,
            max_qdot_ratio: 0.0,
        }
    }

    /// Takes in the plant's current state.
    pub fn observe(&mut self, plant: &Plant) {
        for i in 0..4 {
            let t = plant.tendon_tensions(i);
            for f in &t[..4] {
                self.min_tension[i] = self.min_tension[i].min(*f);
            }
        }
        let (_, qd) = plant.arm_state();
        for j in 0..6 {
            self.max_qdot_ratio = self
                .max_qdot_ratio
                .max(qd[j].abs() / self.velocity_limit[j]);
        }
        for c in plant.contacts().iter().filter(|c| c.active) {
            self.min_margin = Some(self.min_margin.map_or(c.margin, |m| m.min(c.margin)));
        }
    }

    /// The summary of the run so far, with the plant's final state.
    pub fn summary(
        &self,
        plant: &Plant,
        ticks: u64,
        target: &Isometry3<f64>,
        grasp: &LoadedGrasp,
        bounds: &VerdictBounds,
    ) -> RunSummary {
        let pose = plant.object().pose();
        let slips = plant.truth().contacts.map(|c| c.slips);
        let final_pos_err_m = (pose.translation.vector - target.translation.vector).norm();
        let final_rot_err_rad = pose.rotation.angle_to(&target.rotation);
        let loaded_grasp = grasp.figures();
        let truth = judge(&loaded_grasp, final_pos_err_m, final_rot_err_rad, bounds);
        RunSummary {
            sim_time_s: plant.time(),
            ticks,
            final_object_pose: PoseJson::from(&pose),
            support_target: PoseJson::from(target),
            final_pos_err_m,
            final_rot_err_rad,
            min_tension_t1_t4_n: self.min_tension,
            min_friction_margin_rad: self.min_margin,
            slip_events: slips,
            max_arm_qdot_ratio: self.max_qdot_ratio,
            loaded_grasp,
            truth,
        }
    }
}

/// Writes `summary` as `<dir>/plant-sim.json` (pretty serde_json, trailing newline).
pub fn write_summary(dir: &Path, summary: &RunSummary) -> Result<PathBuf, PlantError> {
    let path = dir.join(SUMMARY_FILE);
    let mut text = serde_json::to_string_pretty(summary).map_err(|e| PlantError::SummaryWrite {
        path: path.clone(),
        source: std::io::Error::other(e),
    })?;
    text.push('\n');
    std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(&path, text))
        .map_err(|source| PlantError::SummaryWrite {
            path: path.clone(),
            source,
        })?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use handarm_model::HandArm;

    use super::*;
    use crate::PlantInputs;

    #[test]
    fn support_target_rests_on_the_block_top() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
        let mut scene = Scene::load(&path).unwrap();
        scene.support.yaw = 0.5;
        let t = support_target(&scene);
        let s = &scene.support;
        assert_eq!(t.translation.x, s.position[0]);
        assert_eq!(t.translation.y, s.position[1]);
        let bottom = t.translation.z - 0.5 * scene.object.size.expect("a box")[2];
        assert!((bottom - (s.position[2] + 0.5 * s.size[2])).abs() < 1e-15);
        assert!((t.rotation.angle() - 0.5).abs() < 1e-12);
        assert!((t.rotation.axis().unwrap().z - 1.0).abs() < 1e-12);
        // a cylinder lying on its side rests on its radius
        scene.object.shape = crate::scene::ShapeKind::Cylinder;
        scene.object.size = None;
        (scene.object.radius, scene.object.height) = (Some(0.02), Some(0.1));
        scene.object.rpy = [std::f64::consts::FRAC_PI_2, 0.0, 0.0];
        let t = support_target(&scene);
        let bottom = t.translation.z - 0.02;
        assert!((bottom - (scene.support.position[2] + 0.5 * scene.support.size[2])).abs() < 1e-15);
    }

    #[test]
    fn record_tracks_extremes_and_summary_measures_against_target() {
        let model = HandArm::load_shipped().unwrap();
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
        let scene = Scene::load(&path).unwrap();
        let mut plant = Plant::new(&model, &scene).unwrap();
        let limits = model.arm.limits();
        let vmax: [f64; 6] = std::array::from_fn(|j| limits[j].velocity);
        let mut rec = RunExtremes::new(vmax);
        rec.observe(&plant);
        let t0 = plant.tendon_tensions(2);
        let inputs = PlantInputs {
            arm_qd_ref: [0.3, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let mut want_ratio: f64 = 0.0;
        let mut want_t: f64 = t0[..4].iter().copied().fold(f64::INFINITY, f64::min);
        for _ in 0..200 {
            plant.step(&inputs).unwrap();
            rec.observe(&plant);
            want_ratio = want_ratio.max(plant.arm_state().1[0].abs() / vmax[0]);
            let t = plant.tendon_tensions(2);
            want_t = t[..4].iter().copied().fold(want_t, f64::min);
        }
        assert!(want_ratio > 0.0);
        let target = support_target(&scene);
        let s = rec.summary(
            &plant,
            20,
            &target,
            &LoadedGrasp::new(0.005),
            &VerdictBounds::default(),
        );
        assert_eq!(s.ticks, 20);
        assert_eq!(s.sim_time_s, plant.time());
        assert!(s.max_arm_qdot_ratio >= want_ratio - 1e-15);
        assert_eq!(s.min_tension_t1_t4_n[2], want_t);
        let obj = plant.object().pose();
        let d = (obj.translation.vector - target.translation.vector).norm();
        assert_eq!(s.final_pos_err_m, d);
        assert!(
            s.final_pos_err_m > 0.1,
            "the box starts on the table, not the support"
        );
        assert_eq!(
            s.min_friction_margin_rad, None,
            "no fingertip contact in 20 ms"
        );
        let json = serde_json::to_value(&s).unwrap();
        for key in [
            "sim_time_s",
            "ticks",
            "final_object_pose",
            "support_target",
            "final_pos_err_m",
            "final_rot_err_rad",
            "min_tension_t1_t4_n",
            "min_friction_margin_rad",
            "slip_events",
            "max_arm_qdot_ratio",
            "loaded_grasp",
            "truth",
        ] {
            assert!(json.get(key).is_some(), "summary lacks {key}");
        }
        assert_eq!(json.as_object().unwrap().len(), 12);
        assert_eq!(json["truth"]["result"], "failed", "no grasp: not ok");
    }
}
