//! `<run-dir>/mlc-master.json`: the task's outcome in simulated-time, deterministic numbers
//! only (format in docs/DESIGN.md, "Run summaries and verdicts"): phase timeline, per
//! coordinated segment the tracking errors, and the fingertip mutual-distance error
//! (4.4)-(4.9) during manipulation.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::MlcMasterError;

/// The whole summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// "ok" or "failed"
    pub result: &'static str,
    /// what failed, if anything
    pub failure: Option<Failure>,
    /// the phases entered, in order
    pub phases: Vec<PhaseRecord>,
    /// one per coordinated phase
    pub segments: Vec<SegmentRecord>,
    /// RMS over manipulate/place cycles and fingertip pairs of | |x_j - x_i| - d_ij |, m
    pub distance_rms_m: Option<f64>,
    /// max of the same, m
    pub distance_max_m: Option<f64>,
}

/// A failed phase.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    /// phase name
    pub phase: String,
    /// "timeout", "safe" (a process latched SAFE: the task ends at once), "grasp_lost" (the
    /// MLC's grasp watch saw a slip or a lost contact) or "law" (the MLC refused its input)
    pub reason: String,
    /// in words: which process latched SAFE and why, or what the grasp watch saw
    pub detail: Option<String>,
    /// the numbers that missed, with their tolerances
    pub numbers: BTreeMap<&'static str, f64>,
}

/// One phase of the timeline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseRecord {
    /// name from the task file
    pub name: String,
    /// kind
    pub kind: &'static str,
    /// simulated time of the phase start, s since the first cycle
    pub start_s: f64,
    /// end, s
    pub end_s: f64,
    /// ended on its convergence condition (false: timeout or SAFE)
    pub converged: bool,
}

/// Tracking of one coordinated segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentRecord {
    /// phase name
    pub phase: String,
    /// feed-forward of q_a_dot on
    pub feed_forward: bool,
    /// linear speed of the constant-velocity part, m/s
    pub speed_mps: f64,
    /// angular speed of the constant-velocity part, rad/s
    pub speed_radps: f64,
    /// max |d| after the first 0.5 s of the segment, m
    pub max_pos_err_m: f64,
    /// max |rho| after the first 0.5 s, rad
    pub max_rot_err_rad: f64,
    /// mean |d| over the last half of the constant-velocity part, m
    pub steady_pos_err_m: f64,
    /// mean |rho| over the same window, rad
    pub steady_rot_err_rad: f64,
    /// gamma_A + gamma_H in that window, 1/s
    pub gamma_sum: f64,
    /// gamma_A there, 1/s
    pub gamma_a: f64,
    /// gamma_H there, 1/s
    pub gamma_h: f64,
}

impl Summary {
    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> Result<String, MlcMasterError> {
        let mut s = serde_json::to_string_pretty(self)?;
        s.push('\n');
        Ok(s)
    }

    /// Writes `dir/mlc-master.json` (creating `dir`).
    pub fn write(&self, dir: &Path) -> Result<(), MlcMasterError> {
        let file = dir.join("mlc-master.json");
        std::fs::create_dir_all(dir).map_err(|source| MlcMasterError::Io {
            file: dir.to_owned(),
            action: "creating the run directory",
            source,
        })?;
        std::fs::write(&file, self.to_json()?).map_err(|source| MlcMasterError::Io {
            file,
            action: "writing the summary",
            source,
        })
    }
}
