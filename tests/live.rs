//! System test of the live view (`handarm-launch FILE --live HOST:PORT`): a short real-time
//! run (tests/live/short-realtime.toml: the short task of tests/recording) is served on a
//! free port of 127.0.0.1, and WebSocket clients (tungstenite) look at it as the Foxglove
//! app would. They offer the subprotocol `foxglove.websocket.v1` alone, as the protocol's
//! specification and its published client library do, and get it; the second offers the
//! Foxglove SDK's `foxglove.sdk.v1` as well, as the Foxglove app does, and gets that:
//!
//! - the first client, connected as soon as the server is ready (before the controllers
//!   start), gets `serverInfo` and an `advertise` of every catalog topic of the run's
//!   processes plus `/tf`, `/scene` and `/robot_description`, each JSON with a
//!   `jsonschema` schema that parses; it subscribes to `/task/state` and `/tf` and gets
//!   binary `messageData` frames whose JSON payloads have every field their advertised
//!   schema requires, with the types it says (nested objects and arrays too), and `/tf`
//!   carries every frame of the robot and the object;
//! - a second client connecting mid-run is served too;
//! - a third client subscribes to every channel and never reads: the run still completes
//!   with the task and truth verdicts ok, and the live process is in the pids file;
//! - a short lockstep run (tests/recording/short-lockstep.toml) is served too, the live view
//!   no participant of it: `/task/state` and `/sim/clock` of their schemas, the run ok;
//! - a bad `--live` value (not HOST:PORT, a port in use) is refused before anything
//!   starts, naming the value, with the bad-input exit code.

use std::collections::{BTreeMap, BTreeSet};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant};

use handarm_msgs::catalog::TOPICS;
use handarm_system_tests::{Scratch, bin_dir};
use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

const LAUNCH: &str = "tests/live/short-realtime.toml";
/// The protocol's name in its specification and published client library.
const SPEC: &str = "foxglove.websocket.v1";
/// What the Foxglove app offers: the Foxglove SDK's name of the same protocol v1 and the
/// original one.
const APP_OFFER: &str = "foxglove.sdk.v1, foxglove.websocket.v1";
/// What the server takes of the app's offer.
const SDK: &str = "foxglove.sdk.v1";
/// The run's processes (the launch file's, and the live process itself).
const PROCESSES: [&str; 12] = [
    "live",
    "plant-sim",
    "vllc-finger-0",
    "vllc-finger-1",
    "vllc-finger-2",
    "vllc-finger-3",
    "llc-finger-0",
    "llc-finger-1",
    "llc-finger-2",
    "llc-finger-3",
    "llc-arm",
    "mlc-master",
];

pub(crate) fn free_port() -> String {
    let l = TcpListener::bind("127.0.0.1:0").expect("a free port");
    l.local_addr().unwrap().to_string()
}

fn live_bin_present() {
    let live = bin_dir().join("live");
    assert!(
        live.is_file(),
        "{} missing: cargo build --release -p handarm-live",
        live.display()
    );
}

/// One channel as advertised.
#[derive(Debug, Clone)]
pub(crate) struct Channel {
    id: u64,
    encoding: String,
    schema_name: String,
    schema_encoding: String,
    pub(crate) schema: Value,
}

pub(crate) struct Client {
    ws: WebSocket<TcpStream>,
    pub(crate) channels: BTreeMap<String, Channel>,
    server_info: Option<Value>,
}

impl Client {
    /// A client offering only the specification's subprotocol name.
    pub(crate) fn connect(addr: &str) -> Client {
        Self::offering(addr, SPEC, SPEC)
    }

    /// A client offering the subprotocols `offer`, which must get `expect`.
    fn offering(addr: &str, offer: &str, expect: &str) -> Client {
        let stream = TcpStream::connect(addr).unwrap_or_else(|e| panic!("connect {addr}: {e}"));
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", offer.parse().unwrap());
        let (ws, resp) = tungstenite::client(req, stream).expect("WebSocket handshake");
        // after the handshake (which a timeout would interrupt): reads return to the loop
        ws.get_ref()
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        assert_eq!(
            resp.headers()
                .get("Sec-WebSocket-Protocol")
                .and_then(|v| v.to_str().ok()),
            Some(expect),
            "offered {offer}: the server must accept {expect}"
        );
        Client {
            ws,
            channels: BTreeMap::new(),
            server_info: None,
        }
    }

    /// Reads one message (None on the read timeout); text messages update what was
    /// advertised and are returned as JSON.
    fn read(&mut self) -> Option<Message> {
        match self.ws.read() {
            Ok(m) => {
                if let Message::Text(t) = &m {
                    let v: Value = serde_json::from_str(t.as_str()).expect("JSON text op");
                    match v["op"].as_str() {
                        Some("serverInfo") => self.server_info = Some(v.clone()),
                        Some("advertise") => {
                            for c in v["channels"].as_array().expect("channels") {
                                let schema_text = c["schema"].as_str().expect("schema text");
                                let schema: Value = serde_json::from_str(schema_text)
                                    .unwrap_or_else(|e| {
                                        panic!("{}: schema does not parse: {e}", c["topic"])
                                    });
                                self.channels.insert(
                                    c["topic"].as_str().unwrap().to_owned(),
                                    Channel {
                                        id: c["id"].as_u64().expect("id"),
                                        encoding: c["encoding"].as_str().unwrap().into(),
                                        schema_name: c["schemaName"].as_str().unwrap().into(),
                                        schema_encoding: c["schemaEncoding"]
                                            .as_str()
                                            .unwrap_or("")
                                            .into(),
                                        schema,
                                    },
                                );
                            }
                        }
                        _ => {}
                    }
                }
                Some(m)
            }
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                None
            }
            Err(e) => panic!("WebSocket read: {e}"),
        }
    }

    /// Reads until every topic of `want` is advertised.
    pub(crate) fn wait_for_channels(&mut self, want: &BTreeSet<String>, timeout: Duration) {
        let t0 = Instant::now();
        loop {
            let have: BTreeSet<String> = self.channels.keys().cloned().collect();
            if self.server_info.is_some() && want.is_subset(&have) {
                return;
            }
            assert!(
                t0.elapsed() < timeout,
                "after {timeout:?}: serverInfo {:?}, not advertised: {:?}",
                self.server_info.is_some(),
                want.difference(&have).collect::<Vec<_>>()
            );
            self.read();
        }
    }

    /// Subscribes to `topics`, subscription id = the index in `topics`.
    pub(crate) fn subscribe(&mut self, topics: &[&str]) {
        let subs: Vec<Value> = topics
            .iter()
            .enumerate()
            .map(|(i, t)| json!({ "id": i, "channelId": self.channels[*t].id }))
            .collect();
        let msg = json!({ "op": "subscribe", "subscriptions": subs }).to_string();
        self.ws.send(Message::text(msg)).expect("send subscribe");
    }

    /// Reads `messageData` frames until `enough` says so; returns per subscription id the
    /// payloads as JSON.
    pub(crate) fn collect(
        &mut self,
        timeout: Duration,
        enough: impl Fn(&BTreeMap<u32, Vec<Value>>) -> bool,
    ) -> BTreeMap<u32, Vec<Value>> {
        let t0 = Instant::now();
        let mut got: BTreeMap<u32, Vec<Value>> = BTreeMap::new();
        while !enough(&got) {
            assert!(
                t0.elapsed() < timeout,
                "after {timeout:?} only {:?} messages per subscription",
                got.iter().map(|(k, v)| (*k, v.len())).collect::<Vec<_>>()
            );
            if let Some(Message::Binary(b)) = self.read() {
                assert_eq!(b[0], 0x01, "a binary frame from the server is messageData");
                assert!(b.len() > 13, "messageData frame of {} bytes", b.len());
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                // log times on the wall clock's epoch (after 2020-01-01)
                assert!(log_time > 1_577_836_800_000_000_000, "log time {log_time}");
                let v: Value = serde_json::from_slice(&b[13..])
                    .unwrap_or_else(|e| panic!("subscription {sub}: payload is not JSON: {e}"));
                got.entry(sub).or_default().push(v);
            }
        }
        got
    }
}

/// Every violation of `schema` by `v`: a required field missing, a value not of the type
/// the schema says, an array of another length than `minItems`/`maxItems` allow, in
/// nested objects and arrays too.
fn violations(schema: &Value, v: &Value, at: &str, out: &mut Vec<String>) {
    if let Some(t) = schema["type"].as_str() {
        let ok = match t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "boolean" => v.is_boolean(),
            "number" => v.is_number(),
            "integer" => v.is_u64() || v.is_i64(),
            "null" => v.is_null(),
            other => {
                out.push(format!("{at}: schema type {other} not checked"));
                true
            }
        };
        if !ok {
            out.push(format!("{at}: {v} is not of type {t}"));
            return;
        }
    }
    for r in schema["required"].as_array().into_iter().flatten() {
        let r = r.as_str().unwrap_or_default();
        if v.get(r).is_none() {
            out.push(format!("{at}: required field {r} missing"));
        }
    }
    if let (Some(props), Some(obj)) = (schema["properties"].as_object(), v.as_object()) {
        for (k, s) in props {
            if let Some(x) = obj.get(k) {
                violations(s, x, &format!("{at}/{k}"), out);
            }
        }
    }
    if let Some(arr) = v.as_array() {
        let n = arr.len() as u64;
        if schema["minItems"].as_u64().is_some_and(|m| n < m)
            || schema["maxItems"].as_u64().is_some_and(|m| n > m)
        {
            out.push(format!("{at}: {n} items"));
        }
        if let Some(items) = schema.get("items") {
            for (i, x) in arr.iter().enumerate() {
                violations(items, x, &format!("{at}/{i}"), out);
            }
        }
    }
}

pub(crate) fn assert_of_schema(topic: &str, schema: &Value, msgs: &[Value]) {
    assert!(
        schema["required"].as_array().is_some_and(|r| !r.is_empty()),
        "{topic}: the schema requires no field"
    );
    for (i, m) in msgs.iter().enumerate() {
        let mut out = Vec::new();
        violations(schema, m, "", &mut out);
        assert!(out.is_empty(), "{topic}: message {i} {m}: {out:?}");
    }
}

/// Waits for the live view's ready file (the server listens); panics with the launcher's
/// stderr if it exits first.
fn wait_ready(s: &Scratch, launcher: &mut std::process::Child) {
    let ready = s.run_dir().join("live.ready");
    let t0 = Instant::now();
    while !ready.is_file() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no {} after 60 s",
            ready.display()
        );
        if let Some(st) = launcher.try_wait().unwrap() {
            let mut err = String::new();
            if let Some(mut e) = launcher.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            panic!("launcher exited {st} before the live view was ready:\n{err}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn live_clients_get_every_topic_with_its_schema_and_a_stalled_one_does_not_stop_the_run() {
    live_bin_present();
    let s = Scratch::new("live");
    let addr = free_port();
    let mut launcher = s.spawn(LAUNCH, &["--live", &addr, "--no-record", "--quiet"]);
    wait_ready(&s, &mut launcher);
    let mut want: BTreeSet<String> = TOPICS
        .iter()
        .flat_map(|t| t.paths(&PROCESSES))
        .map(|p| format!("/{p}"))
        .collect();
    want.extend(["/tf", "/scene", "/robot_description"].map(String::from));

    let mut first = Client::connect(&addr);
    first.wait_for_channels(&want, Duration::from_secs(10));
    let info = first.server_info.clone().unwrap();
    assert_eq!(info["name"], "handarm");
    for topic in &want {
        let c = &first.channels[topic];
        assert_eq!(c.encoding, "json", "{topic}");
        assert_eq!(c.schema_encoding, "jsonschema", "{topic}");
        assert!(c.schema.is_object(), "{topic}");
    }
    assert_eq!(first.channels["/tf"].schema_name, "foxglove.FrameTransform");
    assert_eq!(first.channels["/scene"].schema_name, "foxglove.SceneUpdate");
    // every payload channel's schema is named after its msgs type
    for t in TOPICS {
        for p in t.paths(&PROCESSES) {
            assert_eq!(
                first.channels[&format!("/{p}")].schema_name,
                t.msg.type_name()
            );
        }
    }

    // a client that subscribes to everything and never reads again
    let mut stalled = Client::connect(&addr);
    stalled.wait_for_channels(&want, Duration::from_secs(10));
    let all: Vec<&str> = want.iter().map(String::as_str).collect();
    stalled.subscribe(&all);

    first.subscribe(&["/task/state", "/tf"]);
    // the robot and the object: one transform per frame of the tree, each cycle
    let frames = 1 + 6 + 4 * 5 + 1;
    let got = first.collect(Duration::from_secs(60), |g| {
        g.get(&0).is_some_and(|v| v.len() >= 10) && g.get(&1).is_some_and(|v| v.len() >= 3 * frames)
    });
    assert_of_schema(
        "/task/state",
        &first.channels["/task/state"].schema,
        &got[&0],
    );
    assert_of_schema("/tf", &first.channels["/tf"].schema, &got[&1]);
    let stamps: Vec<u64> = got[&0]
        .iter()
        .map(|m| m["header"]["stamp_ns"].as_u64().unwrap())
        .collect();
    assert!(
        stamps.windows(2).all(|w| w[0] < w[1]),
        "/task/state is sent once per new sample, in order: {stamps:?}"
    );
    let children: BTreeSet<&str> = got[&1]
        .iter()
        .map(|m| m["child_frame_id"].as_str().unwrap())
        .collect();
    for f in ["base_link", "palm", "thumb_tip", "object"] {
        assert!(children.contains(f), "/tf has no frame {f}: {children:?}");
    }

    // a second client, mid-run
    let mut second = Client::offering(&addr, APP_OFFER, SDK);
    second.wait_for_channels(&want, Duration::from_secs(10));
    second.subscribe(&["/tf", "/robot_description", "/scene"]);
    let got2 = second.collect(Duration::from_secs(20), |g| {
        (0..3).all(|i| g.get(&i).is_some_and(|v| !v.is_empty()))
    });
    assert_of_schema("/tf", &second.channels["/tf"].schema, &got2[&0]);
    assert_of_schema("/scene", &second.channels["/scene"].schema, &got2[&2]);
    let urdf = got2[&1][0]["data"].as_str().unwrap();
    assert!(urdf.contains("<robot"), "/robot_description is the URDF");
    drop(second);
    drop(first);

    // the run goes on to the end with the stalled client still connected
    let out = launcher.wait_with_output().unwrap();
    drop(stalled);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "launcher failed: {}\n{stderr}",
        out.status
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(s.run_dir().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["result"], "ok", "{summary}");
    let pids = std::fs::read_to_string(s.run_dir().join("pids")).unwrap();
    assert!(pids.lines().any(|l| l.starts_with("live ")), "{pids}");
    assert!(Path::new(&s.run_dir().join("live.log")).is_file());
    assert!(stderr.contains(&format!("ws://{addr}")), "{stderr}");
}

#[test]
fn a_lockstep_run_is_served_live_and_completes() {
    live_bin_present();
    let s = Scratch::new("live-lockstep");
    let addr = free_port();
    let mut launcher = s.spawn(
        "tests/recording/short-lockstep.toml",
        &["--live", &addr, "--no-record", "--quiet"],
    );
    wait_ready(&s, &mut launcher);
    let mut c = Client::connect(&addr);
    let want: BTreeSet<String> = ["/task/state", "/tf", "/sim/clock"]
        .map(String::from)
        .into();
    c.wait_for_channels(&want, Duration::from_secs(10));
    c.subscribe(&["/task/state", "/sim/clock"]);
    let got = c.collect(Duration::from_secs(60), |g| {
        (0..2).all(|i| g.get(&i).is_some_and(|v| v.len() >= 3))
    });
    assert_of_schema("/task/state", &c.channels["/task/state"].schema, &got[&0]);
    assert_of_schema("/sim/clock", &c.channels["/sim/clock"].schema, &got[&1]);
    // simulated time, newest samples only: the ticks sent increase
    let ticks: Vec<u64> = got[&1]
        .iter()
        .map(|m| m["tick"].as_u64().unwrap())
        .collect();
    assert!(ticks.windows(2).all(|w| w[0] < w[1]), "{ticks:?}");
    // the client stops reading; the run (which never waits for the live view) goes on
    let out = launcher.wait_with_output().unwrap();
    drop(c);
    assert!(
        out.status.success(),
        "launcher failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_live_values_are_refused_before_anything_starts_naming_the_value() {
    live_bin_present();
    let s = Scratch::new("live-bad");
    let held = TcpListener::bind("127.0.0.1:0").unwrap();
    let taken = held.local_addr().unwrap().to_string();
    for (value, says) in [
        ("8765", "HOST:PORT"),
        ("127.0.0.1:99999", "1 to 65535"),
        (taken.as_str(), "cannot be listened on"),
    ] {
        let run = s.launch(LAUNCH, &["--live", value, "--no-record", "--quiet"]);
        let err = run.stderr();
        assert_eq!(run.out.status.code(), Some(2), "--live {value}: {err}");
        assert!(
            err.contains(&format!("--live = {value:?}")) && err.contains(says),
            "--live {value}: {err}"
        );
        assert!(
            !s.run_dir().join("pids").exists(),
            "--live {value}: processes were started"
        );
    }
    drop(held);
}
