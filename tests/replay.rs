//! System test of the replay (`handarm-replay`, docs/DESIGN.md "Replay"): a short lockstep
//! run (tests/recording/short-lockstep.toml) is recorded by the launcher; then a fresh
//! `llc-arm`, started on a domain of its own with its command line from that launch file, runs
//! with `handarm-replay --clock lockstep` as its clock master, which publishes llc-arm's
//! recorded inputs (`/arm/joint_state`, plant-sim's sensor; `/arm/palm_goal`, mlc-master's
//! goal) and captures what the LLC publishes (`--capture`). Its outputs (`/arm/joint_vel_ref`,
//! `/arm/palm_state`) must be the recorded ones exactly: as many messages, each one's CDR
//! bytes (header with seq and stamp included) and log time equal to the recording's.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use handarm_launch::LaunchFile;
use handarm_msgs::catalog::MsgType;
use handarm_msgs::{TaskState, ros2};
use handarm_system_tests::{Scratch, bin_dir, root};

use crate::live::{Client, assert_of_schema, free_port};

const LAUNCH: &str = "tests/recording/short-lockstep.toml";
/// llc-arm's inputs, which the replay publishes.
const INPUTS: [&str; 2] = ["/arm/joint_state", "/arm/palm_goal"];
/// llc-arm's outputs, compared.
const OUTPUTS: [&str; 2] = ["/arm/joint_vel_ref", "/arm/palm_state"];
/// How long the replay and the LLC may take, wall clock (the replay of the short run takes
/// about a second).
const TIMEOUT: Duration = Duration::from_secs(60);

/// A child killed and reaped when dropped, so a failing test leaves nothing running.
struct Kid(Option<Child>, &'static str);

impl Kid {
    fn term(&self) {
        if let Some(c) = &self.0 {
            // SAFETY: a signal to our own child, by pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
    }

    fn wait(&mut self) -> std::process::ExitStatus {
        let t0 = Instant::now();
        let c = self.0.as_mut().expect("child");
        loop {
            if let Some(st) = c.try_wait().expect("try_wait") {
                self.0 = None;
                return st;
            }
            assert!(
                t0.elapsed() < TIMEOUT,
                "{} did not exit in {TIMEOUT:?}",
                self.1
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Kid {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Every message of `topic` in file order: (log time, sequence, CDR bytes).
fn messages(path: &Path, topic: &str) -> Vec<(u64, u32, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    mcap::MessageStream::new(&bytes)
        .expect("MCAP header")
        .map(|m| m.unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, m.sequence, m.data.into_owned()))
        .collect()
}

#[test]
fn a_fresh_llc_arm_under_a_lockstep_replay_of_its_recorded_inputs_publishes_its_recorded_outputs_exactly()
 {
    let rec = Scratch::new("replay-rec");
    rec.launch(LAUNCH, &["--quiet"]).assert_success();
    let recording = rec.run_dir().join("run.mcap");

    let s = Scratch::new("replay");
    let launch = LaunchFile::load(&root().join(LAUNCH)).expect("the launch file");
    let spec = launch
        .processes
        .iter()
        .find(|p| p.name == "llc-arm")
        .expect("llc-arm in the launch file");
    let mut args = launch.expand_args(spec, &s.domain, &s.run_dir());
    // what the launcher adds to every process of a lockstep launch file
    let rate = spec.rate_hz.to_string();
    args.extend(
        [
            "--domain", &s.domain, "--clock", "lockstep", "--rate", &rate,
        ]
        .map(str::to_owned),
    );
    let t0 = Instant::now();
    let llc_log = std::fs::File::create(s.dir.join("llc-arm.log")).unwrap();
    let mut llc = Kid(
        Some(
            Command::new(bin_dir().join(&spec.bin))
                .args(&args)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(llc_log)
                .spawn()
                .expect("start llc-arm"),
        ),
        "llc-arm",
    );
    let capture = s.dir.join("capture.mcap");
    let replay_log = std::fs::File::create(s.dir.join("replay.log")).unwrap();
    let mut replay = Kid(
        Some(
            Command::new(bin_dir().join("handarm-replay"))
                .arg(&recording)
                .args(["--clock", "lockstep", "--domain", &s.domain, "--topics"])
                .args(INPUTS)
                .args(["--expect", "llc-arm", "--capture"])
                .arg(&capture)
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(replay_log)
                .spawn()
                .expect("start handarm-replay"),
        ),
        "handarm-replay",
    );
    // the replay says on stdout when the recording is through (then its clock holds)
    let out = replay.0.as_mut().unwrap().stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if line.contains("end of the recording") {
                let _ = tx.send(line);
            }
        }
    });
    let end = rx.recv_timeout(TIMEOUT).unwrap_or_else(|_| {
        panic!(
            "the replay did not reach the recording's end in {TIMEOUT:?}; its log:\n{}",
            std::fs::read_to_string(s.dir.join("replay.log")).unwrap_or_default()
        )
    });
    llc.term();
    let llc_st = llc.wait();
    let replay_st = replay.wait();
    let wall = t0.elapsed();
    let log = std::fs::read_to_string(s.dir.join("replay.log")).unwrap_or_default();
    assert!(llc_st.success(), "llc-arm: {llc_st}");
    assert!(
        replay_st.success(),
        "handarm-replay: {replay_st}; its log:\n{log}"
    );
    assert!(log.contains("(0 lost)"), "the capture lost samples: {log}");

    let mut compared = 0;
    for topic in OUTPUTS {
        let want = messages(&recording, topic);
        let got = messages(&capture, topic);
        assert!(!want.is_empty(), "{topic}: nothing recorded");
        assert_eq!(
            got.len(),
            want.len(),
            "{topic}: {} captured, {} recorded",
            got.len(),
            want.len()
        );
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                g == w,
                "{topic}: message {i} differs: log time {} vs {}, seq {} vs {}, {} vs {} bytes",
                g.0,
                w.0,
                g.1,
                w.1,
                g.2.len(),
                w.2.len()
            );
        }
        compared += got.len();
    }
    eprintln!("{compared} messages byte-identical ({end}); replay and LLC took {wall:?}");
    s.assert_no_shm_leftovers();
}

/// A viewer on a replay: the live view (`live`, as the launcher starts it, here alone on a
/// domain of its own) serves a real-time replay of the whole recording to a WebSocket
/// client offering the protocol's subprotocol, as the Foxglove app connects: `/task/state`
/// and `/tf` of their schemas, the task's phases in the recorded order, the robot's and the
/// object's frames; the replay ends by itself, the live view stops on SIGTERM, both exit 0
/// and nothing is left in shared memory.
#[test]
fn a_recording_replayed_in_real_time_is_watched_in_the_live_view() {
    let rec = Scratch::new("replay-live-rec");
    rec.launch(LAUNCH, &["--quiet"]).assert_success();
    let recording = rec.run_dir().join("run.mcap");
    let recorded_phases: Vec<u64> = messages(&recording, "/task/state")
        .iter()
        .map(|(_, _, b)| {
            let st: TaskState = ros2::decode(b, MsgType::TaskState).expect("TaskState");
            u64::from(st.phase_index)
        })
        .collect();

    let s = Scratch::new("replay-live");
    std::fs::create_dir_all(s.run_dir()).unwrap();
    let addr = free_port();
    let live_log = std::fs::File::create(s.dir.join("live.log")).unwrap();
    let mut live = Kid(
        Some(
            Command::new(bin_dir().join("live"))
                .args(["--listen", &addr, "--domain", &s.domain, "--run-dir"])
                .arg(s.run_dir())
                .arg("--robot-urdf")
                .arg(root().join("robots/handarm.urdf"))
                .arg("--robot-tendons")
                .arg(root().join("robots/handarm.toml"))
                .arg("--scene")
                .arg(root().join("scenes/thesis.toml"))
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(live_log)
                .spawn()
                .expect("start live"),
        ),
        "live",
    );
    let ready = s.run_dir().join("live.ready");
    let t0 = Instant::now();
    while !ready.is_file() {
        assert!(
            t0.elapsed() < TIMEOUT,
            "no {} after {TIMEOUT:?}; its log:\n{}",
            ready.display(),
            std::fs::read_to_string(s.dir.join("live.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut client = Client::connect(&addr);
    let want = ["/task/state", "/tf"].map(String::from).into();
    client.wait_for_channels(&want, Duration::from_secs(10));

    let replay_log = std::fs::File::create(s.dir.join("replay.log")).unwrap();
    let mut replay = Kid(
        Some(
            Command::new(bin_dir().join("handarm-replay"))
                .arg(&recording)
                .args(["--domain", &s.domain])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(replay_log)
                .spawn()
                .expect("start handarm-replay"),
        ),
        "handarm-replay",
    );
    client.subscribe(&["/task/state", "/tf"]);
    let frames = 1 + 6 + 4 * 5 + 1;
    let got = client.collect(TIMEOUT, |g| {
        g.get(&0).is_some_and(|v| v.len() >= 60)
            && g.get(&1).is_some_and(|v| v.len() >= 10 * frames)
    });
    assert_of_schema(
        "/task/state",
        &client.channels["/task/state"].schema,
        &got[&0],
    );
    assert_of_schema("/tf", &client.channels["/tf"].schema, &got[&1]);
    // the phases as recorded: each one seen live is the recording's next one or later
    let live_phases: Vec<u64> = got[&0]
        .iter()
        .map(|m| m["phase_index"].as_u64().expect("phase_index"))
        .collect();
    let mut at = 0;
    for p in &live_phases {
        at += recorded_phases[at..]
            .iter()
            .position(|r| r == p)
            .unwrap_or_else(|| panic!("live phases {live_phases:?} are not in the recorded order"));
    }
    let children: std::collections::BTreeSet<&str> = got[&1]
        .iter()
        .map(|m| m["child_frame_id"].as_str().unwrap())
        .collect();
    for f in ["base_link", "palm", "thumb_tip", "object"] {
        assert!(children.contains(f), "/tf has no frame {f}: {children:?}");
    }
    let replay_st = replay.wait();
    assert!(
        replay_st.success(),
        "handarm-replay: {replay_st}; its log:\n{}",
        std::fs::read_to_string(s.dir.join("replay.log")).unwrap_or_default()
    );
    drop(client);
    live.term();
    let live_st = live.wait();
    assert!(
        live_st.success(),
        "live: {live_st}; its log:\n{}",
        std::fs::read_to_string(s.dir.join("live.log")).unwrap_or_default()
    );
    s.assert_no_shm_leftovers();
}
