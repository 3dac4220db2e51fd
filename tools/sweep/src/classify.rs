//! A finished run's verdict, from the launcher's exit code, its output and the run's
//! `summary.json` (docs/DESIGN.md, "Run summaries and verdicts"), and the figures the
//! sweep tabulates.
//!
//! - **ok**: exit 0 and `result` "ok".
//! - **refused**: exit 2 (bad input) and the output says "cannot hold" or "cannot reach":
//!   mlc-master's `--check` preflight refuses a task whose object the hand cannot hold or
//!   whose palm poses the arm cannot reach.
//! - **failed**: exit 1, the task or the truth verdict failed.
//! - **error**: anything else (another preflight error, a process died, a timeout, a
//!   signal); the text keeps the tail of the launcher's output.

use serde::Serialize;
use serde_json::Value;

/// What a run came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// the task succeeded
    Ok,
    /// refused in the preflight: the hand cannot hold the object, or the arm cannot reach it
    Refused,
    /// the task or the truth verdict failed
    Failed,
    /// anything else
    Error,
}

impl Verdict {
    /// Every verdict, in the order counts are shown.
    pub const ALL: [Verdict; 4] = [
        Verdict::Ok,
        Verdict::Refused,
        Verdict::Failed,
        Verdict::Error,
    ];

    /// The word.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Refused => "refused",
            Verdict::Failed => "failed",
            Verdict::Error => "error",
        }
    }
}

/// The figures of a run's summary the sweep tabulates (`None` where the summary has none).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Figures {
    /// how the run ended (`summary.json` `ended`)
    pub ended: Option<String>,
    /// simulated time at the end, s
    pub sim_time_s: Option<f64>,
    /// final object position error against the support target, m
    pub final_pos_err_m: Option<f64>,
    /// final object orientation error, rad
    pub final_rot_err_rad: Option<f64>,
    /// worst friction-cone margin over the loaded grasp, rad
    pub min_friction_margin_rad: Option<f64>,
    /// largest slide of a fingertip along the object over the loaded grasp, m
    pub max_slide_m: Option<f64>,
    /// slip events over the loaded grasp, all fingers
    pub slip_events: Option<u64>,
    /// least T1-T4 tension of a closed finger over the loaded grasp, N
    pub min_tension_n: Option<f64>,
}

/// A classified run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    /// the verdict
    pub verdict: Verdict,
    /// the launcher's exit code (`None`: killed by a signal)
    pub exit_code: Option<i32>,
    /// the refusal, the failure, or the error with the tail of the output
    pub text: String,
    /// the summary's figures
    pub figures: Figures,
}

/// The phrases of mlc-master's refusals: an object the hand cannot hold, palm poses the arm
/// cannot reach.
pub const REFUSALS: [&str; 2] = ["cannot hold", "cannot reach"];

fn is_refusal(line: &str) -> bool {
    REFUSALS.iter().any(|r| line.contains(r))
}
/// Lines of the launcher's output kept for an error.
pub const TAIL_LINES: usize = 12;
/// Characters of the launcher's output kept for an error.
pub const TAIL_CHARS: usize = 1500;

/// The last lines of `output`, at most [`TAIL_CHARS`] characters.
pub fn tail(output: &str) -> String {
    let lines: Vec<&str> = output.lines().filter(|l| !l.trim().is_empty()).collect();
    let t = lines[lines.len().saturating_sub(TAIL_LINES)..].join("\n");
    let n = t.chars().count();
    if n > TAIL_CHARS {
        t.chars().skip(n - TAIL_CHARS).collect()
    } else {
        t
    }
}

/// The summary's figures.
pub fn figures(summary: &Value) -> Figures {
    let plant = &summary["plant"];
    let g = &plant["loaded_grasp"];
    let nums = |v: &Value| -> Vec<f64> {
        v.as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default()
    };
    let slide = nums(&g["max_slide_m"]);
    let tension = nums(&g["min_tension_t1_t4_n"]);
    Figures {
        ended: summary["ended"].as_str().map(str::to_owned),
        sim_time_s: plant["sim_time_s"].as_f64(),
        final_pos_err_m: plant["final_pos_err_m"].as_f64(),
        final_rot_err_rad: plant["final_rot_err_rad"].as_f64(),
        min_friction_margin_rad: g["min_friction_margin_rad"].as_f64(),
        max_slide_m: slide.iter().copied().reduce(f64::max),
        slip_events: g["slip_events"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_u64).sum()),
        min_tension_n: tension.iter().copied().reduce(f64::min),
    }
}

/// Why a failed run failed, from its summary: the task's failure and the truth's failed
/// checks.
pub fn failure_text(summary: &Value) -> String {
    let mut parts = Vec::new();
    let f = &summary["task"]["failure"];
    if f.is_object() {
        let mut s = format!(
            "task: phase {} {}",
            f["phase"].as_str().unwrap_or("?"),
            f["reason"].as_str().unwrap_or("?")
        );
        if let Some(d) = f["detail"].as_str() {
            s.push_str(&format!(" ({d})"));
        }
        parts.push(s);
    }
    if let Some(failed) = summary["plant"]["truth"]["failed"].as_array() {
        parts.extend(
            failed
                .iter()
                .filter_map(Value::as_str)
                .map(|s| format!("truth: {s}")),
        );
    }
    parts.join("; ")
}

/// Classifies a finished run (see the module docs).
pub fn classify(exit_code: Option<i32>, output: &str, summary: Option<&Value>) -> Outcome {
    let figures = summary.map(figures).unwrap_or_default();
    let result = summary.and_then(|s| s["result"].as_str());
    let (verdict, text) = match exit_code {
        Some(0) if result == Some("ok") => (Verdict::Ok, String::new()),
        Some(0) => (
            Verdict::Error,
            format!(
                "the launcher exited 0 but summary.json's result is {}",
                result.map_or("missing".to_owned(), |r| format!("{r:?}"))
            ),
        ),
        Some(2) if is_refusal(output) => {
            let lines: Vec<&str> = output
                .lines()
                .filter(|l| is_refusal(l))
                .map(|l| l.trim().trim_start_matches("- ").trim())
                .collect();
            (Verdict::Refused, lines.join(" | "))
        }
        Some(1) => {
            let why = summary.map(failure_text).unwrap_or_default();
            (
                Verdict::Failed,
                if why.is_empty() { tail(output) } else { why },
            )
        }
        Some(c) => (Verdict::Error, format!("exit {c}: {}", tail(output))),
        None => (
            Verdict::Error,
            format!("killed by a signal: {}", tail(output)),
        ),
    };
    Outcome {
        verdict,
        exit_code,
        text,
        figures,
    }
}
