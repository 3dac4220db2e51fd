//! The machine-readable outputs: `sweep.csv` (one line per run, a multi-line text joined
//! with " | ") and `sweep.json` (the same, with the sweep file and how the sweep ended).

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::{Value, json};

use crate::SweepError;
use crate::classify::{Figures, Verdict};
use crate::config::AxisValue;
use crate::expect::Expect;

/// One finished run, as the outputs show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRecord {
    /// 1-based index across the sweep
    pub index: usize,
    /// its matrix's name
    pub matrix: String,
    /// `mu=0.3 mass=0.05`
    pub label: String,
    /// the run folder
    pub dir: PathBuf,
    /// per axis of its matrix, the point's index (for the map)
    #[serde(skip)]
    pub coords: Vec<usize>,
    /// per axis of its matrix, (name, value)
    #[serde(skip)]
    pub values: Vec<(String, AxisValue)>,
    /// the expected verdict
    pub expected: Expect,
    /// the verdict
    pub verdict: Verdict,
    /// whether the verdict is what was expected
    pub matched: bool,
    /// the launcher's exit code (`None`: a signal, or it never started)
    pub exit_code: Option<i32>,
    /// wall time of the run, s
    pub wall_s: f64,
    /// the summary's figures
    #[serde(flatten)]
    pub figures: Figures,
    /// the refusal, the failure or the error
    pub text: String,
}

impl RunRecord {
    /// The record in JSON, with its axis values by name.
    pub fn to_json(&self) -> Value {
        let mut v = serde_json::to_value(self).unwrap_or(Value::Null);
        let values: serde_json::Map<String, Value> = self
            .values
            .iter()
            .map(|(n, a)| (n.clone(), a.to_json()))
            .collect();
        if let Value::Object(m) = &mut v {
            m.insert("values".into(), Value::Object(values));
        }
        v
    }
}

/// Every axis name of the records, in order of first appearance (the CSV's axis columns).
pub fn axis_names(records: &[RunRecord]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for r in records {
        for (n, _) in &r.values {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
    }
    names
}

/// A CSV field, quoted when it has a comma, a quote or a line break.
pub fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

fn opt<T: std::fmt::Display>(v: &Option<T>) -> String {
    v.as_ref().map(|x| x.to_string()).unwrap_or_default()
}

/// The CSV text: a header and one row per record.
pub fn csv(records: &[RunRecord]) -> String {
    let axes = axis_names(records);
    let mut head: Vec<String> = ["index", "matrix", "label"].map(String::from).to_vec();
    head.extend(axes.iter().cloned());
    head.extend(
        [
            "verdict",
            "expected",
            "match",
            "exit_code",
            "ended",
            "sim_time_s",
            "final_pos_err_m",
            "final_rot_err_rad",
            "min_friction_margin_rad",
            "max_slide_m",
            "slip_events",
            "min_tension_n",
            "wall_s",
            "text",
        ]
        .map(String::from),
    );
    let mut out = head.iter().map(|h| field(h)).collect::<Vec<_>>().join(",") + "\n";
    for r in records {
        let f = &r.figures;
        let mut row = vec![r.index.to_string(), r.matrix.clone(), r.label.clone()];
        for a in &axes {
            row.push(
                r.values
                    .iter()
                    .find(|(n, _)| n == a)
                    .map(|(_, v)| v.display())
                    .unwrap_or_default(),
            );
        }
        row.extend([
            r.verdict.as_str().to_owned(),
            r.expected.as_str().to_owned(),
            if r.matched { "yes" } else { "no" }.to_owned(),
            opt(&r.exit_code),
            opt(&f.ended),
            opt(&f.sim_time_s),
            opt(&f.final_pos_err_m),
            opt(&f.final_rot_err_rad),
            opt(&f.min_friction_margin_rad),
            opt(&f.max_slide_m),
            opt(&f.slip_events),
            opt(&f.min_tension_n),
            format!("{:.1}", r.wall_s),
            // one physical line per run; sweep.json keeps the lines
            r.text.replace("\r\n", "\n").replace('\n', " | "),
        ]);
        out += &(row.iter().map(|c| field(c)).collect::<Vec<_>>().join(",") + "\n");
    }
    out
}

/// How the sweep went, for `sweep.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SweepInfo {
    /// the sweep file
    pub sweep_file: PathBuf,
    /// the base launch file
    pub launch: PathBuf,
    /// runs planned
    pub planned: usize,
    /// a stop request ended the sweep early
    pub interrupted: bool,
    /// wall time of the whole sweep, s
    pub wall_s: f64,
}

/// The JSON document: the info, the sweep file (as parsed), the counts and the runs.
pub fn json_doc(info: &SweepInfo, sweep: &toml::Table, records: &[RunRecord]) -> Value {
    let counts: serde_json::Map<String, Value> = Verdict::ALL
        .iter()
        .map(|v| {
            (
                v.as_str().to_owned(),
                json!(records.iter().filter(|r| r.verdict == *v).count()),
            )
        })
        .collect();
    let mut doc = serde_json::to_value(info).unwrap_or(json!({}));
    if let Value::Object(m) = &mut doc {
        m.insert(
            "sweep".into(),
            serde_json::to_value(sweep).unwrap_or(Value::Null),
        );
        m.insert("finished".into(), json!(records.len()));
        m.insert("counts".into(), Value::Object(counts));
        m.insert(
            "mismatches".into(),
            json!(records.iter().filter(|r| !r.matched).count()),
        );
        m.insert(
            "runs".into(),
            Value::Array(records.iter().map(RunRecord::to_json).collect()),
        );
    }
    doc
}

/// Writes `sweep.csv` and `sweep.json` into `dir`; returns their paths.
pub fn write(
    dir: &Path,
    info: &SweepInfo,
    sweep: &toml::Table,
    records: &[RunRecord],
) -> Result<[PathBuf; 2], SweepError> {
    let csv_path = dir.join("sweep.csv");
    std::fs::write(&csv_path, csv(records))
        .map_err(SweepError::io(format!("writing {}", csv_path.display())))?;
    let json_path = dir.join("sweep.json");
    let text =
        serde_json::to_string_pretty(&json_doc(info, sweep, records)).unwrap_or_default() + "\n";
    std::fs::write(&json_path, text)
        .map_err(SweepError::io(format!("writing {}", json_path.display())))?;
    Ok([csv_path, json_path])
}
