//! sweep.csv and sweep.json.

use std::path::PathBuf;

use handarm_sweep::classify::{Figures, Verdict};
use handarm_sweep::config::AxisValue;
use handarm_sweep::expect::Expect;
use handarm_sweep::outputs::{RunRecord, SweepInfo, csv, field, json_doc, write};

use crate::common::tmp;

pub(crate) fn record(
    index: usize,
    mu: f64,
    verdict: Verdict,
    expected: Expect,
    text: &str,
) -> RunRecord {
    RunRecord {
        index,
        matrix: "m".into(),
        label: format!("mu={mu}"),
        dir: PathBuf::from(format!("/o/runs/{index:03}")),
        coords: vec![index - 1],
        values: vec![("mu".into(), AxisValue::Value(toml::Value::Float(mu)))],
        expected,
        verdict,
        matched: expected.admits(verdict),
        exit_code: Some(0),
        wall_s: 40.04,
        figures: Figures {
            ended: Some("completed".into()),
            min_friction_margin_rad: Some(0.05),
            slip_events: Some(0),
            ..Default::default()
        },
        text: text.into(),
    }
}

#[test]
fn csv_fields_with_commas_quotes_or_newlines_are_quoted() {
    assert_eq!(field("plain"), "plain");
    assert_eq!(field("a, b"), "\"a, b\"");
    assert_eq!(field("say \"x\""), "\"say \"\"x\"\"\"");
    assert_eq!(field("a\nb"), "\"a\nb\"");
}

#[test]
fn the_csv_has_a_column_per_axis_and_a_row_per_run() {
    let mut other = record(
        2,
        0.6,
        Verdict::Refused,
        Expect::Ok,
        "cannot hold: needs 2 N, has 1 N",
    );
    other.matrix = "shapes".into();
    other.values = vec![("shape".into(), AxisValue::Case("cylinder r3 h8".into()))];
    let text = csv(&[record(1, 0.3, Verdict::Ok, Expect::Ok, ""), other]);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(
        lines[0],
        "index,matrix,label,mu,shape,verdict,expected,match,exit_code,ended,sim_time_s,final_pos_err_m,final_rot_err_rad,min_friction_margin_rad,max_slide_m,slip_events,min_tension_n,wall_s,text"
    );
    assert_eq!(
        lines[1],
        "1,m,mu=0.3,0.3,,ok,ok,yes,0,completed,,,,0.05,,0,,40.0,"
    );
    assert!(
        lines[2].starts_with("2,shapes,mu=0.6,,cylinder r3 h8,refused,ok,no,")
            && lines[2].ends_with(",\"cannot hold: needs 2 N, has 1 N\""),
        "{}",
        lines[2]
    );
}

#[test]
fn the_json_has_the_sweep_file_counts_and_runs() {
    let info = SweepInfo {
        sweep_file: "/s/x.toml".into(),
        launch: "/l.toml".into(),
        planned: 3,
        interrupted: false,
        wall_s: 80.0,
    };
    let sweep: toml::Table = toml::from_str("launch = \"l.toml\"\n").unwrap();
    let recs = [
        record(1, 0.3, Verdict::Ok, Expect::Ok, ""),
        record(2, 0.6, Verdict::Failed, Expect::Ok, "task: lift"),
    ];
    let doc = json_doc(&info, &sweep, &recs);
    assert_eq!(doc["sweep"]["launch"], "l.toml");
    assert_eq!(doc["planned"], 3);
    assert_eq!(doc["finished"], 2);
    assert_eq!(doc["counts"]["ok"], 1);
    assert_eq!(doc["counts"]["failed"], 1);
    assert_eq!(doc["mismatches"], 1);
    assert_eq!(doc["runs"][1]["values"]["mu"], 0.6);
    assert_eq!(doc["runs"][1]["verdict"], "failed");
    assert_eq!(doc["runs"][1]["expected"], "ok");
    assert_eq!(doc["runs"][1]["matched"], false);
    assert_eq!(doc["runs"][1]["min_friction_margin_rad"], 0.05);
    let d = tmp("outputs");
    let [c, j] = write(&d, &info, &sweep, &recs).unwrap();
    assert_eq!(std::fs::read_to_string(c).unwrap(), csv(&recs));
    let back: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(j).unwrap()).unwrap();
    assert_eq!(back, doc);
}
