//! The end-of-run summary: what the task achieved, how the loops ran.
//!
//! mlc-master and plant-sim each write a JSON file of simulated-time quantities into the
//! run folder at an orderly exit (`mlc-master.json`, `plant-sim.json`; see their crates).
//! The launcher merges them into `summary.json`, which is therefore byte-identical between
//! two lockstep runs of the same files, and writes the wall-clock loop statistics apart, to
//! `loops.json`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Map, Value, json};

use crate::LaunchError;
use crate::monitor::LoopStats;

/// Files of the run folder merged into the summary, by key.
pub const PARTS: [(&str, &str); 2] = [("task", "mlc-master.json"), ("plant", "plant-sim.json")];

/// Reads the per-process summary files of `run_dir` (missing ones are reported as such)
/// and builds the summary document.
pub fn collect(run_dir: &Path, clock: &str, outcome: &str) -> Result<Value, LaunchError> {
    let mut doc = Map::new();
    doc.insert("clock".into(), json!(clock));
    doc.insert("outcome".into(), json!(outcome));
    for (key, file) in PARTS {
        let path = run_dir.join(file);
        let v = match std::fs::read_to_string(&path) {
            Ok(text) => serde_json::from_str(&text).map_err(|e| LaunchError::Summary {
                path: path.clone(),
                what: e.to_string(),
            })?,
            Err(_) => json!({ "missing": file }),
        };
        doc.insert(key.into(), v);
    }
    Ok(Value::Object(doc))
}

/// Writes `summary.json` and `loops.json` into `run_dir`.
pub fn write(
    run_dir: &Path,
    summary: &Value,
    loops: &BTreeMap<String, LoopStats>,
) -> Result<(), LaunchError> {
    let put = |name: &str, text: String| {
        let path = run_dir.join(name);
        std::fs::write(&path, text + "\n").map_err(|source| LaunchError::Io {
            what: format!("writing {}", path.display()),
            source,
        })
    };
    // serde_json prints floats in their shortest round-trip form: deterministic bytes.
    put("summary.json", pretty(summary))?;
    put("loops.json", pretty(&json!(loops)))
}

fn pretty(v: &Value) -> String {
    serde_json::to_string_pretty(v).unwrap_or_else(|_| v.to_string())
}

fn num(v: &Value, path: &[&str]) -> Option<f64> {
    let mut cur = v;
    for p in path {
        cur = cur.get(p)?;
    }
    cur.as_f64()
}

/// The summary as a table for a person.
pub fn render(summary: &Value, loops: &BTreeMap<String, LoopStats>, wall_s: f64) -> String {
    let mut out = String::new();
    let clock = summary["clock"].as_str().unwrap_or("?");
    let _ = writeln!(out, "== handarm run summary ({clock}) ==");
    let task = &summary["task"];
    let _ = writeln!(
        out,
        "task: {}",
        task["result"]
            .as_str()
            .unwrap_or("no result (mlc-master wrote no summary)")
    );
    if let Some(f) = task.get("failure").filter(|f| !f.is_null()) {
        let _ = writeln!(out, "failure: {f}");
    }
    if let Some(phases) = task["phases"].as_array() {
        let _ = writeln!(out, "phases:");
        for p in phases {
            let _ = writeln!(
                out,
                "  {:<14} {:>8.2} - {:>8.2} s  {}",
                p["name"].as_str().unwrap_or("?"),
                p["start_s"].as_f64().unwrap_or(f64::NAN),
                p["end_s"].as_f64().unwrap_or(f64::NAN),
                if p["converged"].as_bool() == Some(true) {
                    "converged"
                } else {
                    "NOT converged"
                }
            );
        }
    }
    if let Some(segs) = task["segments"].as_array() {
        for s in segs {
            let _ = writeln!(
                out,
                "  tracking {:<10} pos err max {:.2} mm, rot err max {:.4} rad (after 0.5 s)",
                s["phase"].as_str().unwrap_or("?"),
                s["max_pos_err_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                s["max_rot_err_rad"].as_f64().unwrap_or(f64::NAN),
            );
        }
    }
    if let Some(rms) = num(task, &["distance_rms_m"]) {
        let _ = writeln!(
            out,
            "fingertip distance error: RMS {:.3} mm, max {:.3} mm",
            rms * 1e3,
            num(task, &["distance_max_m"]).unwrap_or(f64::NAN) * 1e3
        );
    }
    let plant = &summary["plant"];
    if let Some(e) = num(plant, &["final_pos_err_m"]) {
        let _ = writeln!(
            out,
            "object on support: position error {:.2} mm, orientation error {:.4} rad",
            e * 1e3,
            num(plant, &["final_rot_err_rad"]).unwrap_or(f64::NAN)
        );
    }
    if let Some(t) = plant["min_tension_t1_t4_n"].as_array() {
        let v: Vec<String> = t
            .iter()
            .map(|x| format!("{:.2}", x.as_f64().unwrap_or(f64::NAN)))
            .collect();
        let _ = writeln!(out, "least T1-T4 tension per finger: [{}] N", v.join(", "));
    }
    if let Some(m) = num(plant, &["min_friction_margin_rad"]) {
        let _ = writeln!(
            out,
            "worst friction-cone margin: {m:.3} rad; slip events: {}",
            plant["slip_events"]
        );
    }
    if let Some(r) = num(plant, &["max_arm_qdot_ratio"]) {
        let _ = writeln!(out, "arm joint speed, max fraction of limit: {r:.2}");
    }
    if let Some(t) = num(plant, &["sim_time_s"]) {
        let _ = writeln!(
            out,
            "simulated {t:.2} s in {wall_s:.1} s wall: real-time factor {:.2}x",
            t / wall_s.max(1e-9)
        );
    }
    let _ = writeln!(
        out,
        "{:<16} {:>10} {:>10} {:>14} {:>14} {:>9} {:>7}  state",
        "process", "cycles", "rate Hz", "lateness p99", "compute p99", "overruns", "clamps"
    );
    for (name, l) in loops {
        let _ = writeln!(
            out,
            "{:<16} {:>10} {:>10.1} {:>11.1} us {:>11.1} us {:>9} {:>7}  {}{}",
            name,
            l.cycles,
            l.achieved_hz,
            l.lateness_p99_us,
            l.compute_p99_us,
            l.overruns,
            l.clamps,
            l.state,
            l.safe_reason
                .as_ref()
                .map(|r| format!(" ({r})"))
                .unwrap_or_default()
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_parts_are_named_and_present_ones_merged() {
        let d = std::env::temp_dir().join(format!("handarm-summary-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("plant-sim.json"), r#"{"final_pos_err_m": 0.001}"#).unwrap();
        let s = collect(&d, "lockstep", "completed").unwrap();
        assert_eq!(s["task"]["missing"], "mlc-master.json");
        assert_eq!(s["plant"]["final_pos_err_m"], 0.001);
        let table = render(&s, &BTreeMap::new(), 1.0);
        assert!(table.contains("position error 1.00 mm"), "{table}");
        std::fs::write(d.join("mlc-master.json"), "{not json").unwrap();
        let err = collect(&d, "lockstep", "completed")
            .unwrap_err()
            .to_string();
        assert!(err.contains("mlc-master.json"), "{err}");
        std::fs::remove_dir_all(d).unwrap();
    }
}
