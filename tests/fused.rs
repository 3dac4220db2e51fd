//! System tests of the one-process mode (`launch/sim-fused.toml`: the processes of
//! `launch/sim-lockstep.toml` as nodes of one `sim-fused` process): the same task and plant
//! results as the eleven processes, byte for byte; the recording and the report of a
//! recorded run; the preflight of each node's own binary.

use std::collections::BTreeMap;
use std::path::Path;

use handarm_system_tests::{Scratch, bin_dir};
use serde_json::Value;

const FUSED: &str = "launch/sim-fused.toml";
const LOCKSTEP: &str = "launch/sim-lockstep.toml";

fn bytes(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
}

fn assert_same(what: &str, a: &[u8], b: &[u8]) {
    assert!(
        a == b,
        "{what} differs between the one-process and the lockstep run:\n{}\n---\n{}",
        String::from_utf8_lossy(a),
        String::from_utf8_lossy(b)
    );
}

#[test]
fn the_one_process_run_gives_the_lockstep_task_and_plant_sections_byte_for_byte() {
    assert!(
        bin_dir().join("sim-fused").is_file(),
        "sim-fused is not built"
    );
    let f = Scratch::new("fused");
    let fused = f.launch(FUSED, &["--quiet", "--no-record"]);
    fused.assert_success();
    let l = Scratch::new("fused-lock");
    let lock = l.launch(LOCKSTEP, &["--quiet", "--no-record"]);
    lock.assert_success();

    assert_eq!(fused.summary["clock"], "fused");
    assert_eq!(lock.summary["clock"], "lockstep");
    assert_eq!(fused.summary["result"], "ok");
    // the sections of summary.json, as the launcher wrote them
    for section in ["task", "plant"] {
        let a = serde_json::to_vec_pretty(&fused.summary[section]).unwrap();
        let b = serde_json::to_vec_pretty(&lock.summary[section]).unwrap();
        assert!(a.len() > 100, "{section}: {}", String::from_utf8_lossy(&a));
        assert_same(&format!("summary.json {section}"), &a, &b);
    }
    // and the nodes' own files they came from
    for file in ["mlc-master.json", "plant-sim.json"] {
        assert_same(file, &bytes(&f.run_dir(), file), &bytes(&l.run_dir(), file));
    }
    let out = fused.stdout();
    assert!(out.contains("real-time factor"), "{out}");
    // every node reported its loop, as its own process would
    let loops: Value = serde_json::from_slice(&bytes(&f.run_dir(), "loops.json")).unwrap();
    for name in [
        "plant-sim",
        "vllc-finger-3",
        "llc-finger-0",
        "llc-arm",
        "mlc-master",
    ] {
        assert!(
            loops[name]["cycles"].as_u64().is_some_and(|c| c > 0),
            "{name}: {loops:#}"
        );
    }
    let pids = std::fs::read_to_string(f.run_dir().join("pids")).unwrap();
    assert_eq!(pids.lines().count(), 1, "one process: {pids}");
    f.assert_no_shm_leftovers();
    l.assert_no_shm_leftovers();
}

/// The recording's metadata: per topic, "<written> <lost>".
fn recording_counts(mcap_file: &Path) -> BTreeMap<String, (u64, u64)> {
    let bytes = std::fs::read(mcap_file).expect("read run.mcap");
    let summary = mcap::Summary::read(&bytes)
        .expect("an MCAP summary")
        .expect("a summary section");
    let mut out = BTreeMap::new();
    for index in &summary.metadata_indexes {
        let meta = mcap::read::metadata(&bytes, index).expect("metadata");
        if meta.name != "recording" {
            continue;
        }
        for (topic, v) in meta.metadata {
            if let Some((w, l)) = v.split_once(' ')
                && let (Ok(w), Ok(l)) = (w.parse(), l.parse())
            {
                out.insert(topic, (w, l));
            }
        }
    }
    out
}

#[test]
fn a_recorded_one_process_run_is_recorded_without_loss_and_reported() {
    let s = Scratch::new("fused-rec");
    let run = s.launch(FUSED, &["--quiet"]);
    run.assert_success();
    let dir = s.run_dir();
    // the recorder is a node of sim-fused too
    let pids = std::fs::read_to_string(dir.join("pids")).unwrap();
    let names: Vec<&str> = pids.lines().filter_map(|l| l.split(' ').next()).collect();
    assert_eq!(names, ["sim-fused"], "{pids}");
    let counts = recording_counts(&dir.join("run.mcap"));
    let ticks = run.num("/plant/ticks") as u64;
    assert_eq!(
        counts.get("/arm/joint_state").map(|c| c.0),
        Some(ticks),
        "one joint state per plant tick: {counts:?}"
    );
    for topic in [
        "/task/state",
        "/finger/2/tip_state",
        "/hw/finger/1/motor_cmd",
    ] {
        assert!(
            counts.get(topic).is_some_and(|c| c.0 > 0),
            "{topic}: {counts:?}"
        );
    }
    let lost: Vec<_> = counts.iter().filter(|(_, c)| c.1 > 0).collect();
    assert!(lost.is_empty(), "samples lost: {lost:?}");
    if bin_dir().join("handarm-report").is_file() {
        assert!(
            dir.join("report/report.md").is_file(),
            "no report: {}",
            run.stderr()
        );
    }
    s.assert_no_shm_leftovers();
}

#[test]
fn bad_input_is_refused_by_each_nodes_preflight_before_the_one_process_run_starts() {
    let s = Scratch::new("fused-bad");
    let run = s.launch(
        FUSED,
        &[
            "--quiet",
            "--no-record",
            "--arg",
            "mlc-master=--max-age-ms=0",
        ],
    );
    assert_eq!(run.out.status.code(), Some(2), "{}", run.stderr());
    let err = run.stderr();
    assert!(
        err.contains("preflight") && err.contains("mlc-master") && err.contains("--max-age-ms"),
        "{err}"
    );
    assert!(
        !s.run_dir().join("sim-fused.json").exists(),
        "nothing ran: {err}"
    );
    s.assert_no_shm_leftovers();
}
