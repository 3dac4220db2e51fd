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

/// Reads the per-process summary files of `run_dir` and builds the summary document: `clock`,
/// `outcome` (the supervisor's words), `ended` (how the run ended: "completed",
/// "task_failed", "process_died", "timed_out", "stopped_by_signal"), `result` (the
/// [`verdict`]) and one section per part. A part always has its section: a missing or
/// unreadable file becomes `{"missing": file, "why": ...}`.
pub fn collect(run_dir: &Path, clock: &str, outcome: &str, ended: &str) -> Value {
    let mut doc = Map::new();
    doc.insert("clock".into(), json!(clock));
    doc.insert("outcome".into(), json!(outcome));
    doc.insert("ended".into(), json!(ended));
    for (key, file) in PARTS {
        let path = run_dir.join(file);
        let v = match std::fs::read_to_string(&path) {
            Ok(text) => match serde_json::from_str::<Value>(&text) {
                Ok(v) if v.is_object() => v,
                Ok(_) => json!({ "missing": file, "why": "not a JSON object" }),
                Err(e) => json!({ "missing": file, "why": format!("not valid JSON: {e}") }),
            },
            Err(_) => json!({
                "missing": file,
                "why": format!(
                    "{} wrote no summary (it writes one at an orderly exit; the run ended: {ended})",
                    file.trim_end_matches(".json")
                )
            }),
        };
        doc.insert(key.into(), v);
    }
    let (ok, _) = verdict(&Value::Object(doc.clone()));
    doc.insert("result".into(), json!(if ok { "ok" } else { "failed" }));
    Value::Object(doc)
}

/// Adds what a host of a split run knows to its summary: a `host` section (the host, its
/// peer, the topics its bridge carried, the last task phase it saw, how its bridge lost the
/// peer if it did) and, for the task or the
/// plant running on the other host, `{"on_host": ...}` in place of their sections; the
/// result is judged again ([`verdict`]).
pub fn add_host(
    doc: &mut Value,
    part: &crate::hosts::HostPart,
    last_phase: Option<&str>,
    peer_lost: Option<&str>,
) {
    for (key, here, bin) in [
        ("task", part.task_here, "mlc-master"),
        ("plant", part.plant_here, "plant-sim"),
    ] {
        if !here {
            doc[key] = json!({
                "on_host": part.peer,
                "why": format!("{bin} runs on host {:?}: its summary is there", part.peer),
            });
        }
    }
    doc["host"] = json!({
        "name": part.host,
        "peer": part.peer,
        "exports": part.exports,
        "imports": part.imports,
        "exchanged": part.exchanged,
        "last_task_phase": last_phase,
        "peer_lost": peer_lost,
    });
    let (ok, _) = verdict(doc);
    doc["result"] = json!(if ok { "ok" } else { "failed" });
}

/// Whether `run_dir`'s task summary says the task failed (an ending process that exited
/// non-zero after writing it failed its task; without it, it died).
pub fn task_says_failed(run_dir: &Path) -> bool {
    std::fs::read_to_string(run_dir.join(PARTS[0].1))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .is_some_and(|v| v["result"] == "failed")
}

/// The run's verdict: ok only if the task says ok (`task.result`) and the plant's truth
/// checks say ok (`plant.truth.result`; a missing truth section is not ok). Returns it
/// with the reasons when not ok.
pub fn verdict(summary: &Value) -> (bool, Vec<String>) {
    let mut why = Vec::new();
    // a split run: a part on the other host is judged there; the task by what this host
    // last saw of it on task/state
    let elsewhere = |key: &str| summary[key]["on_host"].as_str();
    if let Some(h) = elsewhere("task") {
        match summary["host"]["last_task_phase"].as_str() {
            Some("done") => {}
            p => why.push(format!(
                "task: runs on host {h:?}, and its last task/state here said {}",
                p.map(|p| format!("phase {p}"))
                    .unwrap_or_else(|| "nothing".into())
            )),
        }
    } else {
        match summary["task"]["result"].as_str() {
            Some("ok") => {}
            Some(r) => why.push(format!("task: {r}")),
            None => why.push("task: no result (mlc-master wrote no summary)".to_owned()),
        }
    }
    let truth = &summary["plant"]["truth"];
    if elsewhere("plant").is_some() {
        return (why.is_empty(), why);
    }
    match truth["result"].as_str() {
        Some("ok") => {}
        Some(r) => why.push(format!("truth: {r}")),
        None => why.push("truth: no verdict (plant-sim wrote no truth section)".to_owned()),
    }
    (why.is_empty(), why)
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
    let (ok, why) = verdict(summary);
    let _ = writeln!(
        out,
        "result: {} (ended: {})",
        if ok {
            "ok".to_owned()
        } else {
            format!("FAILED ({})", why.join("; "))
        },
        summary["ended"].as_str().unwrap_or("?")
    );
    if let Some(failed) = summary["plant"]["truth"]["failed"].as_array() {
        for f in failed {
            let _ = writeln!(out, "  truth check failed: {}", f.as_str().unwrap_or("?"));
        }
    }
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
    let list = |v: &Value, scale: f64, digits: usize| -> String {
        let items: Vec<String> = v
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|x| match x.as_f64() {
                        Some(x) => format!("{:.*}", digits, x * scale),
                        None => "-".to_owned(),
                    })
                    .collect()
            })
            .unwrap_or_default();
        format!("[{}]", items.join(", "))
    };
    let g = &plant["loaded_grasp"];
    match num(g, &["start_s"]) {
        Some(start) => {
            let end = num(g, &["end_s"]).map_or("end".to_owned(), |e| format!("{e:.2} s"));
            let _ = writeln!(out, "loaded grasp {start:.2} s - {end}:");
            let _ = writeln!(
                out,
                "  slide along the fingertips max {} mm, longest contact gap {:.1} ms, slip events {}",
                list(&g["max_slide_m"], 1e3, 2),
                num(g, &["max_contact_gap_s"]).unwrap_or(f64::NAN) * 1e3,
                g["slip_events"]
            );
            let _ = writeln!(
                out,
                "  least T1-T4 tension per finger {} N, worst friction-cone margin {:.3} rad, least normal force {:.2} N",
                list(&g["min_tension_t1_t4_n"], 1.0, 2),
                num(g, &["min_friction_margin_rad"]).unwrap_or(f64::NAN),
                num(g, &["min_normal_force_n"]).unwrap_or(f64::NAN)
            );
        }
        None if g.is_object() => {
            let _ = writeln!(
                out,
                "loaded grasp: never (the task did not reach a coordinated phase)"
            );
        }
        None => {}
    }
    if plant["min_tension_t1_t4_n"].is_array() {
        let _ = writeln!(
            out,
            "whole run (start-up and close included): least T1-T4 tension {} N, worst friction-cone margin {:.3} rad, slip events {}",
            list(&plant["min_tension_t1_t4_n"], 1.0, 2),
            num(plant, &["min_friction_margin_rad"]).unwrap_or(f64::NAN),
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
        let s = collect(&d, "lockstep", "failed: x", "process_died");
        assert_eq!(s["task"]["missing"], "mlc-master.json");
        assert!(
            s["task"]["why"].as_str().unwrap().contains("process_died"),
            "{s:#}"
        );
        assert_eq!(s["ended"], "process_died");
        assert_eq!(s["result"], "failed");
        assert_eq!(s["plant"]["final_pos_err_m"], 0.001);
        let table = render(&s, &BTreeMap::new(), 1.0);
        assert!(table.contains("position error 1.00 mm"), "{table}");
        std::fs::write(d.join("mlc-master.json"), "{not json").unwrap();
        let s = collect(&d, "lockstep", "completed", "completed");
        assert_eq!(s["task"]["missing"], "mlc-master.json");
        assert!(
            s["task"]["why"]
                .as_str()
                .unwrap()
                .contains("not valid JSON"),
            "{s:#}"
        );
        std::fs::remove_dir_all(d).unwrap();
    }

    fn with_parts(task: Value, plant: Value) -> Value {
        let d = std::env::temp_dir().join(format!(
            "handarm-verdict-{}-{}",
            std::process::id(),
            std::thread::current()
                .name()
                .unwrap_or("t")
                .replace("::", "-")
        ));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("mlc-master.json"), task.to_string()).unwrap();
        std::fs::write(d.join("plant-sim.json"), plant.to_string()).unwrap();
        let s = collect(&d, "lockstep", "completed", "completed");
        std::fs::remove_dir_all(d).unwrap();
        s
    }

    fn truth(result: &str, failed: &[&str]) -> Value {
        json!({
            "truth": {
                "result": result,
                "failed": failed,
                "checks": [
                    {"name": "object_on_support", "ok": failed.is_empty(), "value": 0.004, "bound": 0.002, "unit": "m"}
                ]
            }
        })
    }

    #[test]
    fn the_result_is_ok_only_when_task_and_truth_both_say_ok() {
        let ok = with_parts(json!({"result": "ok"}), truth("ok", &[]));
        assert_eq!(ok["result"], "ok");
        assert!(verdict(&ok).0);
        assert!(render(&ok, &BTreeMap::new(), 1.0).contains("result: ok (ended: completed)"));

        let sentence = "object_on_support: the object ended 4.0 mm from its place (bound 2.0 mm)";
        let bad_truth = with_parts(json!({"result": "ok"}), truth("failed", &[sentence]));
        assert_eq!(bad_truth["result"], "failed");
        let table = render(&bad_truth, &BTreeMap::new(), 1.0);
        assert!(table.contains("result: FAILED (truth: failed)"), "{table}");
        assert!(
            table.contains(&format!("truth check failed: {sentence}")),
            "{table}"
        );

        let no_truth = with_parts(json!({"result": "ok"}), json!({"final_pos_err_m": 0.001}));
        assert_eq!(no_truth["result"], "failed");
        assert!(verdict(&no_truth).1[0].contains("no truth section"));

        let bad_task = with_parts(json!({"result": "failed"}), truth("ok", &[]));
        assert_eq!(bad_task["result"], "failed");
        assert_eq!(verdict(&bad_task).1, ["task: failed"]);
    }

    #[test]
    fn the_loaded_grasp_is_shown_apart_from_the_whole_run() {
        let mut plant = truth("ok", &[]);
        plant["min_tension_t1_t4_n"] = json!([0.01, 1.74, 1.82, 2.4]);
        plant["min_friction_margin_rad"] = json!(0.042);
        plant["slip_events"] = json!([0, 0, 0, 0]);
        plant["loaded_grasp"] = json!({
            "start_s": 6.91, "end_s": 26.64,
            "max_slide_m": [0.0003, 0.0001, 0.0001, 0.0],
            "first_slide_over_bound_s": null, "max_contact_gap_s": 0.0, "first_slip_s": null,
            "slip_events": [0, 0, 0, 0],
            "min_tension_t1_t4_n": [2.84, 4.46, 4.35, null],
            "min_friction_margin_rad": 0.0497, "min_normal_force_n": 0.5
        });
        let table = render(
            &with_parts(json!({"result": "ok"}), plant),
            &BTreeMap::new(),
            1.0,
        );
        assert!(table.contains("loaded grasp 6.91 s - 26.64 s:"), "{table}");
        assert!(
            table.contains("least T1-T4 tension per finger [2.84, 4.46, 4.35, -] N, worst friction-cone margin 0.050 rad"),
            "{table}"
        );
        assert!(
            table.contains("slide along the fingertips max [0.30, 0.10, 0.10, 0.00] mm"),
            "{table}"
        );
        assert!(
            table.contains("whole run (start-up and close included): least T1-T4 tension [0.01, 1.74, 1.82, 2.40] N, worst friction-cone margin 0.042 rad"),
            "{table}"
        );
        let mut never = truth("failed", &["grasp_loaded: no figure"]);
        never["loaded_grasp"] = json!({"start_s": null});
        let table = render(
            &with_parts(json!({"result": "failed"}), never),
            &BTreeMap::new(),
            1.0,
        );
        assert!(table.contains("loaded grasp: never"), "{table}");
    }
}
