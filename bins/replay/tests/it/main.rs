//! The replay process alone, on recordings the test writes itself: bad input is refused with
//! a non-zero exit and a message naming the file, the option and the value (nothing left in
//! `/dev/shm`); a topic another process publishes is refused; a real-time replay delivers
//! every sample in order, on fresh stamps of this host's clock spaced as recorded, each at or
//! after its stamp and close to it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use handarm_msgs::catalog::{AnyMsg, MsgType};
use handarm_msgs::{ArmJointState, Header, PalmGoal, ServiceNames, SimClock, ros2};
use handarm_runtime::{Runtime, monotonic_ns};
use handarm_testkit::process::{ChildGuard, domain_files, unique_domain};

/// Spacing of the joint states of the test recording, ns.
const SPACING_NS: u64 = 20_000_000;
/// Joint states in the test recording.
const SAMPLES: usize = 25;
/// The recording's first stamp (a real-time recording's stamps are CLOCK_MONOTONIC of its
/// host, anything).
const FIRST_STAMP_NS: u64 = 7_000_000_000;

fn replay() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_handarm-replay"));
    c.stdin(Stdio::null()).env("RUST_LOG", "warn");
    c
}

/// A test's folder, removed when dropped.
struct Dir(PathBuf);

impl std::ops::Deref for Dir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A unique domain and a folder of the test's own.
fn scratch(tag: &str) -> (String, Dir) {
    let domain = unique_domain(tag);
    let dir = std::env::temp_dir().join(&domain);
    std::fs::create_dir_all(&dir).unwrap();
    (domain, Dir(dir))
}

/// Writes a real-time recording of `/arm/joint_state` (SAMPLES, q[0] = i, SPACING_NS apart),
/// one `/arm/palm_goal` and one `/sim/clock`, in the recorder's layout.
fn write_recording(path: &Path) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(path).unwrap(),
    ))
    .unwrap();
    let names = ServiceNames::new("recorded").unwrap();
    let mut channel = |msg: MsgType, path: &str| {
        let schema = ros2::schema(msg).unwrap();
        let sid = w
            .add_schema(
                &ros2::schema_name(msg),
                ros2::SCHEMA_ENCODING,
                schema.as_bytes(),
            )
            .unwrap();
        let meta = BTreeMap::from([
            ("service".to_owned(), names.custom(path)),
            ("type".to_owned(), msg.type_name().to_owned()),
        ]);
        w.add_channel(sid, &format!("/{path}"), ros2::MESSAGE_ENCODING, &meta)
            .unwrap()
    };
    let js = channel(MsgType::ArmJointState, "arm/joint_state");
    let goal = channel(MsgType::PalmGoal, "arm/palm_goal");
    let clock = channel(MsgType::SimClock, "sim/clock");
    let mut put = |ch: u16, msg: AnyMsg| {
        let mut buf = Vec::new();
        ros2::encode(&msg, &mut buf).unwrap();
        let h = *msg.header();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: h.seq as u32,
                log_time: h.stamp_ns,
                publish_time: h.stamp_ns,
            },
            &buf,
        )
        .unwrap();
    };
    put(
        goal,
        PalmGoal {
            header: Header {
                seq: 0,
                stamp_ns: FIRST_STAMP_NS,
            },
            ..Default::default()
        }
        .into(),
    );
    put(
        clock,
        SimClock {
            header: Header {
                seq: 0,
                stamp_ns: FIRST_STAMP_NS,
            },
            dt_ns: 1_000_000,
            ..Default::default()
        }
        .into(),
    );
    for i in 0..SAMPLES {
        let mut s = ArmJointState {
            header: Header {
                seq: i as u64,
                stamp_ns: FIRST_STAMP_NS + i as u64 * SPACING_NS,
            },
            ..Default::default()
        };
        s.q[0] = i as f64;
        put(js, s.into());
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "run".into(),
        metadata: BTreeMap::from([
            ("clock".to_owned(), "realtime".to_owned()),
            ("log_time_offset_ns".to_owned(), "0".to_owned()),
        ]),
    })
    .unwrap();
    w.finish().unwrap();
}

/// Runs the replay with `args` on `domain`; asserts it failed, left nothing in the domain and
/// said every one of `says` on stderr. Returns the output.
fn refused(domain: &str, args: &[&str], says: &[&str]) -> Output {
    let out = replay()
        .args(args)
        .args(["--domain", domain])
        .output()
        .expect("run handarm-replay");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} was accepted: {err}");
    for s in says {
        assert!(
            err.contains(s),
            "{args:?}: the message does not say {s:?}: {err}"
        );
    }
    assert!(
        domain_files(domain).is_empty(),
        "{args:?} left {:?}",
        domain_files(domain)
    );
    out
}

#[test]
fn a_missing_file_is_refused_naming_it() {
    let (domain, dir) = scratch("rp-missing");
    let missing = dir.join("no-such-run.mcap");
    let m = missing.to_str().unwrap();
    refused(&domain, &[m], &["reading the recording", m, "No such file"]);
}

#[test]
fn a_file_that_is_not_mcap_is_refused_naming_it() {
    let (domain, dir) = scratch("rp-text");
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "not a recording\n").unwrap();
    let t = text.to_str().unwrap();
    refused(
        &domain,
        &[t],
        &[t, "is not an MCAP recording", "looks like a text file"],
    );
}

#[test]
fn an_unknown_topic_is_refused_naming_it_and_the_recorded_topics() {
    let (domain, dir) = scratch("rp-topic");
    let rec = dir.join("run.mcap");
    write_recording(&rec);
    let r = rec.to_str().unwrap();
    refused(
        &domain,
        &[r, "--topics", "/arm/joint_state", "arm/jiont_state"],
        &[
            "--topics: /arm/jiont_state is not a data topic of",
            r,
            "its data topics: /arm/joint_state, /arm/palm_goal",
        ],
    );
}

#[test]
fn options_a_replay_does_not_take_are_refused_naming_them() {
    let (domain, dir) = scratch("rp-opts");
    let rec = dir.join("run.mcap");
    write_recording(&rec);
    let r = rec.to_str().unwrap();
    refused(
        &domain,
        &[r, "--rate", "500"],
        &["--rate 500", "leave --rate out"],
    );
    refused(
        &domain,
        &[r, "--expect", "llc-arm"],
        &["--expect llc-arm", "--clock lockstep"],
    );
    refused(
        &domain,
        &[r, "--clock", "lockstep", "--topics", "sim/clock"],
        &["/sim/clock cannot be replayed with --clock lockstep"],
    );
}

#[test]
fn a_topic_another_process_publishes_is_refused_naming_it() {
    let (domain, dir) = scratch("rp-taken");
    let rec = dir.join("run.mcap");
    write_recording(&rec);
    let rt = Runtime::guest(&domain, "other").unwrap();
    let names = rt.names().clone();
    let other = rt
        .publisher::<ArmJointState>(&names.arm_joint_state())
        .unwrap();
    let out = replay()
        .arg(&rec)
        .args(["--domain", &domain])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "accepted: {err}");
    assert!(
        err.contains("/arm/joint_state: 1 other publisher(s)")
            && err.contains(&format!("in domain {domain}")),
        "{err}"
    );
    drop(other);
    drop(rt);
    assert!(
        domain_files(&domain).is_empty(),
        "{:?}",
        domain_files(&domain)
    );
}

#[test]
fn a_realtime_replay_delivers_every_sample_in_order_on_fresh_stamps_spaced_as_recorded() {
    let (domain, dir) = scratch("rp-rt");
    let rec = dir.join("run.mcap");
    write_recording(&rec);
    let rt = Runtime::guest(&domain, "watcher").unwrap();
    let names = rt.names().clone();
    let mut tap = rt.tap::<ArmJointState>(&names.arm_joint_state()).unwrap();
    let started = monotonic_ns();
    let mut child = ChildGuard::spawn(
        env!("CARGO_BIN_EXE_handarm-replay"),
        &[rec.to_str().unwrap(), "--domain", &domain],
    );
    // (stamp, seq, q[0], arrival)
    let mut got: Vec<(u64, u64, f64, u64)> = Vec::new();
    let t0 = Instant::now();
    while got.len() < SAMPLES && t0.elapsed() < Duration::from_secs(30) {
        let now = monotonic_ns();
        tap.drain(|s| got.push((s.header.stamp_ns, s.header.seq, s.q[0], now)))
            .unwrap();
        std::thread::sleep(Duration::from_micros(200));
    }
    let st = child.wait(Duration::from_secs(30));
    assert!(st.success(), "handarm-replay: {st}");
    assert_eq!(got.len(), SAMPLES, "samples received");
    assert_eq!(tap.lost(), 0);
    let first = got[0].0;
    assert!(
        first >= started && first <= got[0].3,
        "the first stamp {first} is not on this host's clock between the start {started} and \
         its arrival {}",
        got[0].3
    );
    let mut worst_late = 0;
    for (i, &(stamp, seq, q0, arrived)) in got.iter().enumerate() {
        assert_eq!((seq, q0), (i as u64, i as f64), "sample {i} out of order");
        assert_eq!(stamp - first, i as u64 * SPACING_NS, "sample {i}: spacing");
        assert!(arrived >= stamp, "sample {i} arrived before its deadline");
        worst_late = worst_late.max(arrived - stamp);
    }
    // a loaded 2-CPU machine may delay a wake-up, never by a whole spacing
    assert!(
        worst_late < SPACING_NS,
        "a sample arrived {worst_late} ns after its deadline"
    );
    drop(tap);
    drop(rt);
    assert!(
        domain_files(&domain).is_empty(),
        "{:?}",
        domain_files(&domain)
    );
}
