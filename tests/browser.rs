//! System test of the live view in a browser: headless Chromium opens a page of the
//! project's own (tests/browser/page.js) that connects to a short real-time run
//! (tests/live/short-realtime.toml with `--live 127.0.0.1:PORT`) with Foxglove's published
//! WebSocket client (npm `@foxglove/ws-protocol`'s FoxgloveClient), subscribes to
//! `/task/state` and `/tf`, and validates every message against the JSON Schema advertised
//! with its channel (ajv). tests/browser/run.js bundles the page (esbuild), serves it on
//! 127.0.0.1 and drives Chromium (puppeteer-core); the test judges its JSON report: the
//! negotiated subprotocol `foxglove.websocket.v1`, both channels advertised as JSON with
//! `jsonschema` schemas named `foxglove.FrameTransform` and the msgs type name, at least
//! [`MIN`] messages on each topic, every one valid, log times on the wall clock's epoch,
//! `/tf` carrying the robot's and the object's frames, the page's checker rejecting copies
//! of a real message made wrong on purpose (so that no failures cannot come from a checker
//! that accepts anything), and the run then completing ok with nothing left in shared
//! memory.
//!
//! What it needs it installs: node and npm ([`crate::foxglove::ensure_node`]), the npm
//! packages of tests/browser/package.json at the versions of its package-lock.json
//! (`npm ci --ignore-scripts` into `<target-dir>/node-browser`, reused while its copies of
//! the two files are the repository's), and Chromium (Debian package `chromium`, apt-get,
//! unless `chromium` is on PATH). puppeteer-core downloads no browser; it starts that one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use handarm_msgs::catalog::MsgType;
use handarm_system_tests::{Scratch, apt_get_install, bin_dir, root};
use serde_json::Value;

const LAUNCH: &str = "tests/live/short-realtime.toml";
/// The page's sources and the npm manifest and lock file of what it needs.
const SOURCES: &str = "tests/browser";
/// The topics the page subscribes to.
const TOPICS: [&str; 2] = ["/task/state", "/tf"];
/// Messages per topic the page waits for (the run sends `/task/state` at 30 Hz and `/tf`
/// 28 frames at a time).
const MIN: u64 = 60;
/// Seconds the page may take once opened.
const PAGE_TIMEOUT_S: u64 = 60;
/// The protocol's name in its specification and in the client library.
const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The folder whose `node_modules` holds the packages of tests/browser/package-lock.json, and
/// the direct dependencies' pinned versions (name, version):
/// `<target-dir>/node-browser`, installed into with `npm ci` unless its copies of
/// package.json and package-lock.json are the repository's and every direct dependency
/// there has its pinned version.
fn node_modules() -> (PathBuf, BTreeMap<String, String>) {
    let src = root().join(SOURCES);
    let dir = bin_dir()
        .parent()
        .expect("target/<profile> has a parent")
        .join("node-browser");
    let read = |p: &Path| std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let manifest = read(&src.join("package.json"));
    let lock = read(&src.join("package-lock.json"));
    let pinned: BTreeMap<String, String> = serde_json::from_slice::<Value>(&manifest)
        .expect("tests/browser/package.json is JSON")["dependencies"]
        .as_object()
        .expect("tests/browser/package.json has dependencies")
        .iter()
        .map(|(n, v)| (n.clone(), v.as_str().expect("a version").to_owned()))
        .collect();
    let installed = |name: &str| {
        std::fs::read_to_string(dir.join("node_modules").join(name).join("package.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .and_then(|p| p["version"].as_str().map(str::to_owned))
    };
    let current = || {
        std::fs::read(dir.join("package.json")).ok().as_ref() == Some(&manifest)
            && std::fs::read(dir.join("package-lock.json")).ok().as_ref() == Some(&lock)
            && pinned
                .iter()
                .all(|(n, v)| installed(n).as_deref() == Some(v.as_str()))
    };
    if current() {
        return (dir, pinned);
    }
    std::fs::create_dir_all(&dir).expect("create the node folder");
    std::fs::write(dir.join("package.json"), &manifest).expect("copy package.json");
    std::fs::write(dir.join("package-lock.json"), &lock).expect("copy package-lock.json");
    crate::foxglove::ensure_node();
    // --ignore-scripts: no install step runs (none downloads a browser or a binary; esbuild
    // finds its platform package without its postinstall check)
    let out = Command::new("npm")
        .args(["ci", "--ignore-scripts", "--no-audit", "--no-fund"])
        .current_dir(&dir)
        .output()
        .unwrap_or_else(|e| panic!("npm ci in {}: {e}", dir.display()));
    assert!(
        out.status.success(),
        "npm ci (tests/browser/package-lock.json) in {} failed: {}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        current(),
        "after npm ci in {}: installed {:?}, pinned {pinned:?}",
        dir.display(),
        pinned.keys().map(|n| installed(n)).collect::<Vec<_>>()
    );
    (dir, pinned)
}

/// Chromium's executable: `chromium` on PATH, or else the Debian package `chromium`
/// installed with apt-get ([`apt_get_install`]), so a fresh machine runs the test too.
fn chromium() -> PathBuf {
    let find = || {
        std::env::var_os("PATH").and_then(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join("chromium"))
                .find(|f| f.is_file())
        })
    };
    if let Some(c) = find() {
        return c;
    }
    let installed = apt_get_install(&["chromium"]);
    let c = find();
    assert!(
        installed && c.is_some(),
        "chromium is missing and apt-get could not install the Debian package chromium (the \
         browser test runs its page in headless Chromium)"
    );
    c.unwrap()
}

fn free_port() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    l.local_addr().unwrap().to_string()
}

#[test]
fn browser_page_gets_task_state_and_tf_with_their_schemas() {
    let live = bin_dir().join("live");
    assert!(
        live.is_file(),
        "{} missing: cargo build --release -p handarm-live",
        live.display()
    );
    let (modules, pinned) = node_modules();
    let browser = chromium();
    let s = Scratch::new("browser");
    let addr = free_port();
    let ready = s.run_dir().join("live.ready");
    // the browser starts while the run does; the page opens once the live view listens
    let runner = Command::new("node")
        .arg(root().join(SOURCES).join("run.js"))
        .arg(&modules)
        .arg(&browser)
        .arg(format!("ws://{addr}"))
        .arg(TOPICS.join(","))
        .arg(MIN.to_string())
        .arg(PAGE_TIMEOUT_S.to_string())
        .arg(&ready)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start node");
    let launcher = s.spawn(LAUNCH, &["--live", &addr, "--no-record", "--quiet"]);
    let page = runner.wait_with_output().expect("wait for run.js");
    let run = launcher.wait_with_output().expect("wait for the launcher");
    let run_err = String::from_utf8_lossy(&run.stderr);

    let report: Value = serde_json::from_slice(&page.stdout).unwrap_or_else(|e| {
        panic!(
            "run.js printed no JSON ({e}; exit {}):\n{}\n--- stderr\n{}\n--- launcher stderr\n{run_err}",
            page.status,
            String::from_utf8_lossy(&page.stdout),
            String::from_utf8_lossy(&page.stderr)
        )
    });
    assert!(
        page.status.success() && report["ok"] == true,
        "the browser page failed (exit {}): {}\n{report:#}\n--- launcher stderr\n{run_err}",
        page.status,
        report["error"]
    );
    let r = &report["result"];
    let versions: BTreeMap<String, String> = report["packages"]
        .as_object()
        .expect("packages")
        .iter()
        .map(|(n, v)| (n.clone(), v.as_str().unwrap_or("?").to_owned()))
        .collect();
    assert_eq!(versions, pinned, "run.js ran with other packages");
    assert!(
        report["browser"]
            .as_str()
            .is_some_and(|b| b.contains("Chrome/")),
        "{}",
        report["browser"]
    );
    assert_eq!(r["library"], "@foxglove/ws-protocol FoxgloveClient");
    assert_eq!(r["offered"], serde_json::json!([SUBPROTOCOL]));
    assert_eq!(r["subprotocol"], SUBPROTOCOL, "negotiated subprotocol");
    assert_eq!(r["serverName"], "handarm");

    // the channels as the server advertised them
    let task_type = MsgType::TaskState.type_name();
    for (topic, schema_name) in [
        ("/task/state", task_type),
        ("/tf", "foxglove.FrameTransform"),
    ] {
        let c = &r["channels"][topic];
        assert_eq!(c["schemaName"], schema_name, "{topic}: {c}");
        assert_eq!(c["title"], schema_name, "{topic}: the schema's title");
        assert_eq!(c["encoding"], "json", "{topic}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{topic}");
        assert!(
            c["required"].as_array().is_some_and(|a| !a.is_empty()),
            "{topic}: the schema requires no field: {c}"
        );
    }
    let required = |topic: &str| -> Vec<&str> {
        r["channels"][topic]["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect()
    };
    assert!(required("/task/state").contains(&"header"), "{r}");
    for f in [
        "parent_frame_id",
        "child_frame_id",
        "translation",
        "rotation",
    ] {
        assert!(required("/tf").contains(&f), "/tf requires {f}: {r}");
    }

    // the messages: enough, every one valid, on the wall clock's epoch
    assert_eq!(
        r["failures"],
        serde_json::json!([]),
        "messages failing their schemas"
    );
    for topic in TOPICS {
        let n = r["received"][topic].as_u64().unwrap_or(0);
        assert!(n >= MIN, "{topic}: {n} messages, fewer than {MIN}");
        assert_eq!(r["valid"][topic], n, "{topic}: valid of received");
        assert_eq!(r["invalid"][topic], 0, "{topic}");
        let t = &r["logTimeNs"][topic];
        assert_eq!(t["beforeEpoch2020"], 0, "{topic}: log times {t}");
        // the page's checker rejects real messages made wrong
        let c = &r["selfCheck"][topic];
        assert_eq!(
            (
                &c["originalValid"],
                &c["missingRejected"],
                &c["wrongTypeRejected"]
            ),
            (&Value::Bool(true), &Value::Bool(true), &Value::Bool(true)),
            "{topic}: the page's checker on a message without / with a wrong {}: {c}",
            c["field"]
        );
    }
    let frames: Vec<&str> = r["tfChildFrames"]
        .as_array()
        .expect("tfChildFrames")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for f in ["base_link", "palm", "thumb_tip", "object"] {
        assert!(frames.contains(&f), "/tf has no frame {f}: {frames:?}");
    }

    // the run, watched from a browser, completes as without it
    assert!(
        run.status.success(),
        "launcher failed: {}\n{run_err}",
        run.status
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(s.run_dir().join("summary.json")).expect("summary.json"),
    )
    .expect("summary.json is JSON");
    assert_eq!(summary["result"], "ok", "{summary}");
    s.assert_no_shm_leftovers();
}
