//! The bridge process on this host alone: bad input is refused with a non-zero exit and a
//! message naming the option and the value (nothing left in `/dev/shm`); against a Zenoh
//! peer of the test's own on loopback (one host, one clock), a bridge sends every sample of
//! its export in order as a numbered frame carrying the sample's age, publishes every
//! imported frame in order stamped with the sender's stamp mapped through the offset its
//! heartbeats measured (the test's peer answers them with a clock of its own, 5 s ahead),
//! and stops with an error naming the key and both types when a frame of another type
//! arrives. A bridge ends with 0 at its peer's bye or at SIGTERM (sending its own bye),
//! waits for a peer it never heard, exits EXIT_PEER_LOST when a heard peer goes silent and
//! 1 at a control frame of another wire version. Two hosts with their own clocks are
//! tests/two_host.rs's.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use handarm_bridge::wire::Control;
use handarm_bridge::{KEY_PREFIX, LEASE_MS, wire};
use handarm_msgs::catalog::{AnyMsg, MsgType};
use handarm_msgs::{ArmJointState, PalmGoal, ServiceNames, ros2};
use handarm_runtime::{Runtime, monotonic_ns, sleep_until_ns};
use handarm_testkit::process::{domain_files, unique_domain};
use zenoh::Wait;

const BRIDGE: &str = env!("CARGO_BIN_EXE_bridge");

/// A bridge child, its stderr in a file; killed and reaped when dropped.
struct Kid {
    child: Option<Child>,
    log: PathBuf,
}

impl Kid {
    fn spawn(log: PathBuf, args: &[&str]) -> Self {
        let err = std::fs::File::create(&log).unwrap();
        let child = Command::new(BRIDGE)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err)
            .env("RUST_LOG", "info")
            .spawn()
            .expect("spawn the bridge");
        Self {
            child: Some(child),
            log,
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Kid {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A folder of the test's own, removed when dropped.
struct Dir(PathBuf);

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn scratch(tag: &str) -> Dir {
    let d = std::env::temp_dir().join(unique_domain(tag));
    std::fs::create_dir_all(&d).unwrap();
    Dir(d)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn wait_for_file(path: &Path, kids: &[&Kid], timeout: Duration) {
    let t0 = Instant::now();
    while !path.is_file() {
        assert!(
            t0.elapsed() < timeout,
            "{} not written in {timeout:?}; logs:\n{}",
            path.display(),
            kids.iter()
                .map(|k| k.log())
                .collect::<Vec<_>>()
                .join("\n---\n")
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn bad_input_is_refused_naming_the_option_and_the_value() {
    let domain = unique_domain("bad");
    let cases: &[(&[&str], &str)] = &[
        (
            &[
                "--zenoh-listen",
                "tcp/127.0.0.1:7447",
                "--export",
                "arm/nope",
            ],
            "--export arm/nope: not a topic of the catalog; its topics: arm/joint_state",
        ),
        (
            &[
                "--zenoh-connect",
                "quic/127.0.0.1:7447",
                "--import",
                "arm/joint_state",
            ],
            "--zenoh-connect quic/127.0.0.1:7447: not an endpoint of this build",
        ),
        (&["--export", "arm/joint_state"], "no Zenoh endpoint"),
        (
            &[
                "--zenoh-listen",
                "tcp/127.0.0.1:7447",
                "--export",
                "task/state",
                "--import",
                "task/state",
            ],
            "--import task/state: already given with --export",
        ),
        (
            &[
                "--zenoh-listen",
                "tcp/127.0.0.1:7447",
                "--exchange",
                "system/estop",
                "--stats-file",
                "/nonexistent-folder/stats.json",
            ],
            "--stats-file /nonexistent-folder/stats.json: its folder /nonexistent-folder does \
             not exist",
        ),
    ];
    for (args, want) in cases {
        let out = Command::new(BRIDGE)
            .args(["--domain", &domain])
            .args(*args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    // --check accepts a good line without joining the domain
    let out = Command::new(BRIDGE)
        .args([
            "--domain",
            &domain,
            "--check",
            "--zenoh-listen",
            "tcp/127.0.0.1:7447",
        ])
        .args([
            "--export",
            "arm/joint_state",
            "--import",
            "finger/0/tip_state",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("1 topic(s) to export, 1 to import"));
    assert!(
        domain_files(&domain).is_empty(),
        "{:?}",
        domain_files(&domain)
    );
}

/// A Zenoh peer of the test's own, connected to the bridge at `endpoint`.
fn peer(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", r#""peer""#.to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
        ("scouting/gossip/enabled", "false".to_owned()),
        ("connect/endpoints", format!("[{endpoint:?}]")),
    ] {
        c.insert_json5(k, &v).unwrap();
    }
    zenoh::open(c).wait().unwrap()
}

/// The test peer's clock: this one plus 5 s.
const PEER_AHEAD_NS: u64 = 5_000_000_000;

/// Answers every ping of the bridge `bridge` at once, on the control key of a bridge
/// named `test-peer`, with a clock [`PEER_AHEAD_NS`] ahead of this one.
fn answer_pings(
    session: &zenoh::Session,
    names: &ServiceNames,
    bridge: &str,
) -> zenoh::pubsub::Subscriber<()> {
    let reply = session.clone();
    let key = format!("{KEY_PREFIX}/{}/@bridge/test-peer", names.domain());
    let to = bridge.to_owned();
    session
        .declare_subscriber(format!("{KEY_PREFIX}/{}/@bridge/{bridge}", names.domain()))
        .callback(move |sample| {
            let t1 = monotonic_ns() + PEER_AHEAD_NS;
            if let Ok(Control::Ping { t0 }) = Control::decode(&sample.payload().to_bytes()) {
                let mut buf = Vec::new();
                Control::Pong {
                    t0,
                    t1,
                    t2: monotonic_ns() + PEER_AHEAD_NS,
                    estimate: None,
                    to: to.clone(),
                }
                .encode(&mut buf);
                reply.put(key.clone(), buf).wait().unwrap();
            }
        })
        .wait()
        .unwrap()
}

#[test]
fn a_bridge_sends_its_exports_with_their_age_and_maps_its_imports_stamps_through_the_offset() {
    const N: u64 = 200;
    const PERIOD_NS: u64 = 1_000_000;
    /// the age of the samples given to the bridge, both ways
    const AGE_NS: u64 = 5_000_000;
    let dir = scratch("one");
    let domain = unique_domain("one");
    let names = ServiceNames::new(&domain).unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let ready = dir.0.join("ready");
    let mut bridge = Kid::spawn(
        dir.0.join("bridge.log"),
        &[
            "--domain",
            &domain,
            "--zenoh-listen",
            &endpoint,
            "--export",
            "arm/joint_state",
            "--import",
            "arm/palm_goal",
            "--ready-file",
            ready.to_str().unwrap(),
        ],
    );
    let rt = Runtime::guest(&domain, "test").unwrap();
    let mut publ = rt
        .publisher::<ArmJointState>(&names.arm_joint_state())
        .unwrap();
    let mut tap = rt.tap::<PalmGoal>(&names.arm_palm_goal()).unwrap();
    let session = peer(&endpoint);
    let frames = session
        .declare_subscriber(format!("{KEY_PREFIX}/{}", names.arm_joint_state()))
        .wait()
        .unwrap();
    let goals = session
        .declare_publisher(format!("{KEY_PREFIX}/{}", names.arm_palm_goal()))
        .wait()
        .unwrap();
    let _pongs = answer_pings(&session, &names, "bridge");
    // ready: the bridge's export has a subscriber (ours) and the peer's offset is estimated
    wait_for_file(&ready, &[&bridge], Duration::from_secs(20));

    // export: each sample of the domain's topic is a frame, numbered, with its age
    let start = monotonic_ns();
    let mut stamps = Vec::with_capacity(N as usize);
    for i in 0..N {
        sleep_until_ns(start + i * PERIOD_NS);
        let stamp = monotonic_ns() - AGE_NS;
        stamps.push(stamp);
        let mut s = ArmJointState::default();
        s.q[0] = i as f64;
        publ.publish(stamp, s).unwrap();
    }
    for (i, stamp) in stamps.iter().enumerate() {
        let sample = frames
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .unwrap_or_else(|| panic!("frame {i} not received: {}", bridge.log()));
        let got = monotonic_ns();
        let bytes = sample.payload().to_bytes();
        let f = wire::decode(&bytes).unwrap();
        assert_eq!(f.number, i as u64);
        assert_eq!(f.type_name, MsgType::ArmJointState.type_name());
        let AnyMsg::ArmJointState(js) = MsgType::ArmJointState.decode_cdr(f.cdr).unwrap() else {
            panic!("not a joint state")
        };
        assert_eq!(js.q[0], i as f64);
        assert_eq!(js.header.stamp_ns, *stamp, "the stamp crosses as it was");
        // the age is the sample's on this clock when the bridge sent it
        assert!(
            f.age_ns >= AGE_NS && stamp + f.age_ns <= got,
            "frame {i}: age {}",
            f.age_ns
        );
    }

    // import: each frame is published here, stamped with the sender's stamp mapped onto
    // this clock: the frames say they were sent TRANSIT_NS before the put, on the peer's
    // clock, so the stamp is the put less the transit less the age (the offset estimate
    // within its bound, a few us on loopback), not the arrival less the age
    const TRANSIT_NS: u64 = 3_000_000;
    const BOUND_NS: u64 = 1_000_000;
    let mut cdr = Vec::new();
    let mut frame = Vec::new();
    let mut put_at = Vec::with_capacity(N as usize);
    let mut seen: Vec<(u64, u64, u64)> = Vec::new();
    for i in 0..N {
        sleep_until_ns(start + (N + i) * PERIOD_NS);
        let mut g = PalmGoal::default();
        g.pose.position[0] = i as f64;
        g.header.stamp_ns = 42; // another host's clock: not taken over
        cdr.clear();
        ros2::encode(&AnyMsg::from(g), &mut cdr).unwrap();
        let put = monotonic_ns();
        let send = put + PEER_AHEAD_NS - TRANSIT_NS;
        wire::encode(
            i,
            send,
            AGE_NS,
            MsgType::PalmGoal.type_name(),
            &cdr,
            &mut frame,
        );
        put_at.push(put);
        goals.put(frame.clone()).wait().unwrap();
        tap.drain(|g| seen.push((g.pose.position[0] as u64, g.header.stamp_ns, monotonic_ns())))
            .unwrap();
    }
    let t0 = Instant::now();
    while seen.len() < N as usize && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(2));
        tap.drain(|g| seen.push((g.pose.position[0] as u64, g.header.stamp_ns, monotonic_ns())))
            .unwrap();
    }
    let order: Vec<u64> = seen.iter().map(|s| s.0).collect();
    assert_eq!(
        order,
        (0..N).collect::<Vec<_>>(),
        "every import once, in order"
    );
    assert_eq!(tap.lost(), 0, "the bridge numbers its samples from 0");
    for w in seen.windows(2) {
        assert!(w[1].1 > w[0].1, "stamps go forward: {w:?}");
    }
    for &(i, stamp, read) in &seen {
        let put = put_at[i as usize];
        let want = put - TRANSIT_NS - AGE_NS;
        assert!(
            stamp.abs_diff(want) <= BOUND_NS && stamp <= read - AGE_NS,
            "import {i}: stamp {stamp}, put {put} less transit and age {want}, read {read}"
        );
    }

    // a frame of another type stops the bridge, naming the key and both types
    wire::encode(N, 0, 0, "handarm.Other.v9", &cdr, &mut frame);
    goals.put(frame.clone()).wait().unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = bridge.child.as_mut().unwrap().try_wait().unwrap() {
            bridge.child = None;
            break st;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "bridge still running: {}",
            bridge.log()
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(!status.success());
    let log = bridge.log();
    assert!(
        log.contains(&format!(
            "{KEY_PREFIX}/{}: the peer sends handarm.Other.v9, this host's topic carries {}",
            names.arm_palm_goal(),
            MsgType::PalmGoal.type_name()
        )),
        "{log}"
    );
    drop((publ, tap, rt));
    assert!(
        domain_files(&domain).is_empty(),
        "{:?}",
        domain_files(&domain)
    );
}

fn wait_exit(kid: &mut Kid, timeout: Duration) -> (std::process::ExitStatus, Duration) {
    let t0 = Instant::now();
    loop {
        if let Some(st) = kid.child.as_mut().unwrap().try_wait().unwrap() {
            kid.child = None;
            return (st, t0.elapsed());
        }
        assert!(
            t0.elapsed() < timeout,
            "bridge still running after {timeout:?}: {}",
            kid.log()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_bridge_ends_by_its_peers_bye_waits_for_an_unheard_one_and_fails_on_a_silent_or_foreign_one() {
    let dir = scratch("end");
    let domain = unique_domain("end");
    let names = ServiceNames::new(&domain).unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let stats = dir.0.join("stats.json");
    let args = |name: &'static str| {
        vec![
            "--domain".to_owned(),
            domain.clone(),
            "--name".to_owned(),
            name.to_owned(),
            "--zenoh-listen".to_owned(),
            endpoint.clone(),
            "--import".to_owned(),
            "arm/palm_goal".to_owned(),
            "--stats-file".to_owned(),
            stats.to_str().unwrap().to_owned(),
        ]
    };
    let spawn = |name: &'static str| {
        let a = args(name);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        Kid::spawn(dir.0.join(format!("{name}.log")), &a)
    };

    // a bridge that never hears a peer waits for one, past the lease
    let lonely_stats = dir.0.join("lonely.json");
    let lonely_endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut lonely = Kid::spawn(
        dir.0.join("lonely.log"),
        &[
            "--domain",
            &domain,
            "--name",
            "lonely",
            "--zenoh-listen",
            &lonely_endpoint,
            "--import",
            "arm/palm_goal",
            "--stats-file",
            lonely_stats.to_str().unwrap(),
        ],
    );
    let lonely_since = Instant::now();

    // the peer's bye: exit 0, naming the peer
    let mut bridge = spawn("bridge");
    let session = peer(&endpoint);
    let pongs = answer_pings(&session, &names, "bridge");
    let t0 = Instant::now();
    while !bridge.log().contains("peer bridge test-peer heard") {
        assert!(t0.elapsed() < Duration::from_secs(20), "{}", bridge.log());
        std::thread::sleep(Duration::from_millis(10));
    }
    // a never-heard bridge would wait; this one has heard its peer and is kept alive by it
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        bridge.child.as_mut().unwrap().try_wait().unwrap().is_none(),
        "{}",
        bridge.log()
    );
    let mut bye = Vec::new();
    Control::Bye.encode(&mut bye);
    let key = format!("{KEY_PREFIX}/{domain}/@bridge/test-peer");
    session.put(key.clone(), bye).wait().unwrap();
    let (st, _) = wait_exit(&mut bridge, Duration::from_secs(10));
    assert!(st.success(), "{st}: {}", bridge.log());
    assert!(
        bridge
            .log()
            .contains("bridge: peer test-peer ended the run"),
        "{}",
        bridge.log()
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(s["ended"], "peer_ended");
    assert_eq!(s["peer"], "test-peer");
    assert!(
        s["heartbeat"]["rtt_us"]["count"].as_u64().unwrap() > 5,
        "{s}"
    );
    let offset = s["heartbeat"]["offset_ns"].as_i64().unwrap();
    let bound = s["heartbeat"]["offset_bound_ns"].as_u64().unwrap();
    assert!(
        offset.abs_diff(PEER_AHEAD_NS as i64) <= bound + 100_000,
        "offset {offset} ns, bound {bound} ns, true {PEER_AHEAD_NS}"
    );
    drop(pongs);
    drop(session);
    assert!(lonely_since.elapsed() > Duration::from_millis(2 * LEASE_MS));
    assert!(
        lonely.child.as_mut().unwrap().try_wait().unwrap().is_none(),
        "{}",
        lonely.log()
    );
    // SAFETY: a signal to the child this test started, by pid.
    unsafe { libc::kill(lonely.child.as_ref().unwrap().id() as i32, libc::SIGTERM) };
    let (st, _) = wait_exit(&mut lonely, Duration::from_secs(10));
    assert!(st.success(), "{st}: {}", lonely.log());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&lonely_stats).unwrap()).unwrap();
    assert_eq!(
        (&s["ended"], &s["peer"]),
        (&"stopped".into(), &serde_json::Value::Null)
    );

    // a peer that goes silent without a bye: exit EXIT_PEER_LOST within the lease and a bit
    let _ = std::fs::remove_file(&stats);
    let mut bridge = spawn("bridge");
    let session = peer(&endpoint);
    let pongs = answer_pings(&session, &names, "bridge");
    let t0 = Instant::now();
    while !bridge.log().contains("peer bridge test-peer heard") {
        assert!(t0.elapsed() < Duration::from_secs(20), "{}", bridge.log());
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(pongs);
    let (st, took) = wait_exit(&mut bridge, Duration::from_secs(5));
    assert_eq!(
        st.code(),
        Some(handarm_bridge::EXIT_PEER_LOST as i32),
        "{}",
        bridge.log()
    );
    assert!(took < Duration::from_millis(2000), "{took:?}");
    assert!(
        bridge
            .log()
            .contains("bridge: peer test-peer lost: no heartbeat for 1"),
        "{}",
        bridge.log()
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(s["ended"], "peer_lost");

    // SIGTERM: the bridge's bye reaches the peer, and it exits 0
    let mut bridge = spawn("bridge");
    let byes = session
        .declare_subscriber(format!("{KEY_PREFIX}/{domain}/@bridge/bridge"))
        .wait()
        .unwrap();
    let pongs = answer_pings(&session, &names, "bridge");
    let t0 = Instant::now();
    while !bridge.log().contains("peer bridge test-peer heard") {
        assert!(t0.elapsed() < Duration::from_secs(20), "{}", bridge.log());
        std::thread::sleep(Duration::from_millis(10));
    }
    // SAFETY: a signal to the child this test started, by pid.
    unsafe { libc::kill(bridge.child.as_ref().unwrap().id() as i32, libc::SIGTERM) };
    let (st, _) = wait_exit(&mut bridge, Duration::from_secs(10));
    assert!(st.success(), "{st}: {}", bridge.log());
    let mut got_bye = false;
    while let Ok(Some(s)) = byes.try_recv() {
        got_bye |= Control::decode(&s.payload().to_bytes()) == Ok(Control::Bye);
    }
    assert!(got_bye, "no bye from the bridge: {}", bridge.log());
    drop(pongs);

    // a peer of another wire version: exit 1, naming the key and both versions
    let mut bridge = spawn("bridge");
    let mut old = Vec::new();
    Control::Ping { t0: 0 }.encode(&mut old);
    old[4] = wire::WIRE_VERSION - 1;
    let t0 = Instant::now();
    let st = loop {
        session.put(key.clone(), old.clone()).wait().unwrap();
        if let Some(st) = bridge.child.as_mut().unwrap().try_wait().unwrap() {
            bridge.child = None;
            break st;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "{}", bridge.log());
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(st.code(), Some(1), "{}", bridge.log());
    assert!(
        bridge.log().contains(&format!(
            "{key}: a frame from the peer is not a bridge frame: wire version {}, this build \
             reads {}",
            wire::WIRE_VERSION - 1,
            wire::WIRE_VERSION
        )),
        "{}",
        bridge.log()
    );
    assert!(
        domain_files(&domain).is_empty(),
        "{:?}",
        domain_files(&domain)
    );
}
