//! System test of the recording: a short lockstep run (tests/recording/short-lockstep.toml: the
//! thesis task's approach, close and a 2 cm lift) is recorded by the launcher's recorder, and
//! the file is read back
//!
//! - with the `mcap` crate: every channel of the catalog is there with its schema
//!   (`jsonschema`, named by the msgs type), JSON messages, the `service`/`type` metadata,
//!   and as many messages as were published, where "published" comes from the processes
//!   themselves, not from the recorder: each producer's cycle count (its last
//!   `status/<name>`, as the launcher's `loops.json` has it; one off allowed, see the test)
//!   and plant-sim's tick count (`plant-sim.json`, exact); every channel's `header.seq`
//!   (numbered by the publisher) runs 0, 1, 2, ... without a gap;
//! - with the Python `mcap` package in the test's own virtual environment
//!   (`<target-dir>/py-mcap`, created on first use with `python3 -m venv` + `pip install
//!   mcap`, reused afterwards): the same channels, schemas, encodings and counts;
//! - by `handarm-report`, which must write every figure (PNG and SVG) and `report.md`.
//!
//! A second run of the same files must give the same message content on every channel
//! (`/status/*` compared without its wall-clock timing fields).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use handarm_msgs::catalog::TOPICS;
use handarm_system_tests::{Scratch, bin_dir};
use serde_json::Value;

const LAUNCH: &str = "tests/recording/short-lockstep.toml";

/// What one reader saw of one channel.
#[derive(Debug, Clone, PartialEq, Eq)]
struct ChannelView {
    schema_name: String,
    schema_encoding: String,
    message_encoding: String,
    count: u64,
}

/// A recording as the `mcap` crate reads it.
struct Recording {
    channels: BTreeMap<String, ChannelView>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// per topic: the messages as JSON values, in file order
    messages: BTreeMap<String, Vec<Value>>,
    channel_meta: BTreeMap<String, BTreeMap<String, String>>,
    attachments: Vec<String>,
}

fn read_rust(path: &Path) -> Recording {
    let bytes = std::fs::read(path).expect("read run.mcap");
    let mut channels = BTreeMap::new();
    let mut messages: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    let mut channel_meta = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP header") {
        let m = m.expect("a readable message");
        let topic = m.channel.topic.clone();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        let view = channels
            .entry(topic.clone())
            .or_insert_with(|| ChannelView {
                schema_name: schema.name.clone(),
                schema_encoding: schema.encoding.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                count: 0,
            });
        view.count += 1;
        channel_meta
            .entry(topic.clone())
            .or_insert_with(|| m.channel.metadata.clone());
        let v: Value = serde_json::from_slice(&m.data).expect("JSON message");
        messages.entry(topic).or_default().push(v);
    }
    let summary = mcap::Summary::read(&bytes)
        .expect("summary section")
        .expect("a summary");
    let mut metadata = BTreeMap::new();
    for idx in &summary.metadata_indexes {
        let md = mcap::read::metadata(&bytes, idx).expect("metadata record");
        metadata.insert(md.name.clone(), md.metadata.clone());
    }
    let attachments = summary
        .attachment_indexes
        .iter()
        .map(|a| a.name.clone())
        .collect();
    Recording {
        channels,
        metadata,
        messages,
        channel_meta,
        attachments,
    }
}

const PY_READER: &str = r#"
import json, sys
from mcap.reader import make_reader
out = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        json.loads(message.data)
        c = out.setdefault(channel.topic, {
            "schema_name": schema.name, "schema_encoding": schema.encoding,
            "message_encoding": channel.message_encoding, "count": 0})
        c["count"] += 1
print(json.dumps(out))
"#;

/// The test's own Python with the `mcap` package: `<target-dir>/py-mcap`, made if missing.
fn python_with_mcap() -> PathBuf {
    let target = bin_dir()
        .parent()
        .expect("target/<profile> has a parent")
        .to_owned();
    let venv = target.join("py-mcap");
    let py = venv.join("bin/python");
    let has_mcap = |py: &Path| {
        Command::new(py)
            .args(["-c", "import mcap.reader"])
            .status()
            .is_ok_and(|s| s.success())
    };
    if !has_mcap(&py) {
        let st = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("python3 -m venv");
        assert!(st.success(), "python3 -m venv {} failed", venv.display());
        let st = Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", "mcap"])
            .status()
            .expect("pip install mcap");
        assert!(st.success(), "pip install mcap failed");
        assert!(has_mcap(&py), "mcap not importable after pip install");
    }
    py
}

fn read_python(path: &Path, dir: &Path) -> BTreeMap<String, ChannelView> {
    let script = dir.join("read_mcap.py");
    std::fs::write(&script, PY_READER).expect("write the Python reader");
    let out = Command::new(python_with_mcap())
        .arg(&script)
        .arg(path)
        .output()
        .expect("run the Python reader");
    assert!(
        out.status.success(),
        "Python reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("Python reader's JSON");
    v.as_object()
        .expect("object")
        .iter()
        .map(|(topic, c)| {
            (
                topic.clone(),
                ChannelView {
                    schema_name: c["schema_name"].as_str().unwrap().to_owned(),
                    schema_encoding: c["schema_encoding"].as_str().unwrap().to_owned(),
                    message_encoding: c["message_encoding"].as_str().unwrap().to_owned(),
                    count: c["count"].as_u64().unwrap(),
                },
            )
        })
        .collect()
}

/// How many samples each topic's producer published, from the producers' own counts.
fn published(run_dir: &Path, processes: &[&str]) -> BTreeMap<String, u64> {
    let read = |f: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(run_dir.join(f)).expect(f)).expect(f)
    };
    let loops = read("loops.json");
    let plant = read("plant-sim.json");
    let ticks = plant["ticks"].as_u64().expect("plant-sim.json ticks");
    let cycles = |p: &str| -> u64 {
        loops[p]["cycles"]
            .as_u64()
            .unwrap_or_else(|| panic!("loops.json has no cycles of {p}"))
    };
    let mut want = BTreeMap::new();
    for t in TOPICS {
        for path in t.paths(processes) {
            let finger = path
                .split('/')
                .find_map(|s| s.parse::<usize>().ok())
                .unwrap_or(0);
            let n = match path.as_str() {
                // plant-sim publishes sensors and truth at every tick, and the clock
                "arm/joint_state" | "sim/truth" | "sim/clock" => ticks,
                p if p.starts_with("hw/finger/") && p.ends_with("/sensors") => ticks,
                p if p.starts_with("hw/finger/")
                    || p.ends_with("/joint_state")
                    || p.ends_with("/tendon_state") =>
                {
                    cycles(&format!("vllc-finger-{finger}"))
                }
                p if p.ends_with("/joint_vel_ref") && p.starts_with("finger/")
                    || p.ends_with("/tip_state") =>
                {
                    cycles(&format!("llc-finger-{finger}"))
                }
                "arm/joint_vel_ref" | "arm/palm_state" => cycles("llc-arm"),
                "arm/palm_goal" | "task/state" => cycles("mlc-master"),
                p if p.ends_with("/tip_ref") => cycles("mlc-master"),
                // nobody raised estop; status is counted by its own sequence below
                "system/estop" => 0,
                _ => continue,
            };
            want.insert(format!("/{path}"), n);
        }
    }
    want
}

fn seqs_are_contiguous(topic: &str, msgs: &[Value]) {
    for (i, m) in msgs.iter().enumerate() {
        assert_eq!(
            m["header"]["seq"].as_u64(),
            Some(i as u64),
            "{topic}: message {i} has seq {}",
            m["header"]["seq"]
        );
    }
}

/// Wall-clock fields of `status/<name>`, which differ between runs by nature.
const TIMING: [&str; 10] = [
    "period_p50_ns",
    "period_p99_ns",
    "period_max_ns",
    "lateness_p50_ns",
    "lateness_p99_ns",
    "lateness_max_ns",
    "compute_p50_ns",
    "compute_p99_ns",
    "compute_max_ns",
    "overruns",
];

fn without_timing(topic: &str, msgs: &[Value]) -> Vec<Value> {
    msgs.iter()
        .map(|m| {
            let mut m = m.clone();
            if topic.starts_with("/status/")
                && let Some(o) = m.as_object_mut()
            {
                for k in TIMING {
                    o.remove(k);
                }
            }
            m
        })
        .collect()
}

#[test]
fn a_short_lockstep_run_is_recorded_read_back_reported_and_reproduced() {
    let s = Scratch::new("rec");
    let run = s.launch(LAUNCH, &["--quiet"]);
    run.assert_success();
    let dir = s.run_dir();
    let mcap = dir.join("run.mcap");
    let err = run.stderr();
    assert!(
        err.contains(&format!("recording in {}", mcap.display())),
        "the launcher says where the recording went: {err}"
    );
    let rec = read_rust(&mcap);

    // every channel of the catalog, with its schema and encodings
    let processes: Vec<String> = {
        let pids = std::fs::read_to_string(dir.join("pids")).expect("pids");
        pids.lines()
            .filter_map(|l| l.split_once(' ').map(|(n, _)| n.to_owned()))
            .collect()
    };
    let procs: Vec<&str> = processes.iter().map(String::as_str).collect();
    assert!(
        procs.contains(&"recorder") && procs.len() == 12,
        "{procs:?}"
    );
    let want = published(&dir, &procs);
    let mut expected_topics: Vec<String> = TOPICS
        .iter()
        .flat_map(|t| t.paths(&procs))
        .map(|p| format!("/{p}"))
        .collect();
    expected_topics.sort();
    let recording = &rec.metadata["recording"];
    for topic in &expected_topics {
        let t = TOPICS
            .iter()
            .find(|t| t.paths(&procs).iter().any(|p| format!("/{p}") == *topic))
            .unwrap();
        let meta = &rec.channel_meta.get(topic);
        let counted = rec.channels.get(topic).map_or(0, |c| c.count);
        let (written, lost) = recording[topic].split_once(' ').expect("<count> <lost>");
        assert_eq!(
            written.parse::<u64>().unwrap(),
            counted,
            "{topic}: recording metadata"
        );
        assert_eq!(lost, "0", "{topic}: samples lost");
        if let Some(&n) = want.get(topic) {
            // A producer may publish nothing in its first cycle (no input yet: mlc-master's
            // goals, llc-finger's tip) or one last command when it stops (vllc-finger): one
            // either way. Losses in between show as seq gaps (checked below), at the end as
            // a shortfall of more than one.
            assert!(
                counted + 1 >= n && counted <= n + 1,
                "{topic}: {counted} messages in the file, {n} cycles of its producer"
            );
            if topic.starts_with("/hw/finger/") && topic.ends_with("/sensors")
                || ["/arm/joint_state", "/sim/truth", "/sim/clock"].contains(&topic.as_str())
            {
                assert_eq!(counted, n, "{topic}: one per plant tick");
            }
        }
        if counted == 0 {
            continue; // estop: nobody raised it
        }
        let c = &rec.channels[topic];
        assert_eq!(c.schema_name, t.msg.type_name(), "{topic}");
        assert_eq!(c.schema_encoding, "jsonschema", "{topic}");
        assert_eq!(c.message_encoding, "json", "{topic}");
        let meta = meta.unwrap();
        assert_eq!(meta["type"], t.msg.type_name());
        assert_eq!(meta["service"], format!("{}{topic}", s.domain));
        seqs_are_contiguous(topic, &rec.messages[topic]);
    }
    // status: one per process, the last one's cycle count is the process's own count
    let loops: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("loops.json")).unwrap()).unwrap();
    for p in &procs {
        let msgs = &rec.messages[&format!("/status/{p}")];
        assert!(msgs.len() > 10, "{p}: {} status messages", msgs.len());
        let last = msgs.last().unwrap();
        assert_eq!(last["process"], *p);
        if *p != "recorder" {
            assert_eq!(last["cycle_count"], loops[p]["cycles"], "{p}");
        }
    }
    // the robot view and the run's context
    let tf = &rec.channels["/tf"];
    assert_eq!(tf.schema_name, "foxglove.FrameTransform");
    assert!(tf.count > 1000);
    let frames: std::collections::BTreeSet<&str> = rec.messages["/tf"]
        .iter()
        .filter_map(|m| m["child_frame_id"].as_str())
        .collect();
    for f in ["base_link", "palm", "thumb_tip", "ring_tip", "object"] {
        assert!(frames.contains(f), "/tf has no {f}");
    }
    assert_eq!(rec.channels["/scene"].schema_name, "foxglove.SceneUpdate");
    for a in [
        "robot.urdf",
        "thesis.toml",
        "short-task.toml",
        "short-lockstep.toml",
    ] {
        assert!(
            rec.attachments.iter().any(|n| n == a),
            "attachment {a}: {:?}",
            rec.attachments
        );
    }
    assert_eq!(rec.metadata["run"]["clock"], "lockstep");
    let summary: Value = serde_json::from_str(&rec.metadata["summary"]["json"]).unwrap();
    assert_eq!(summary["task"]["result"], "ok");
    assert_eq!(summary["plant"]["ticks"], want["/sim/clock"]);

    // a reader that is not ours sees the same
    let py = read_python(&mcap, &s.dir);
    assert_eq!(py, rec.channels, "Python mcap vs Rust mcap");

    // every figure of the report
    let report = dir.join("report");
    assert!(
        err.contains(&format!("report in {}", report.join("report.md").display())),
        "{err}"
    );
    for name in handarm_report::figures::NAMES {
        for ext in ["png", "svg"] {
            let f = report.join(format!("{name}.{ext}"));
            assert!(
                std::fs::metadata(&f).is_ok_and(|m| m.len() > 1000),
                "{} missing or empty",
                f.display()
            );
        }
    }
    assert!(report.join("report.md").is_file());

    // the same files again: the same content, channel by channel
    let s2 = Scratch::new("rec2");
    let again = s2.launch(LAUNCH, &["--quiet"]);
    again.assert_success();
    let rec2 = read_rust(&s2.run_dir().join("run.mcap"));
    assert_eq!(
        rec.messages.keys().collect::<Vec<_>>(),
        rec2.messages.keys().collect::<Vec<_>>()
    );
    for (topic, msgs) in &rec.messages {
        let a = without_timing(topic, msgs);
        let b = without_timing(topic, &rec2.messages[topic]);
        assert_eq!(
            a.len(),
            b.len(),
            "{topic}: message count differs between runs"
        );
        if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
            panic!("{topic}: message {i} differs:\n{}\n{}", a[i], b[i]);
        }
    }
}
