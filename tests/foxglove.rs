//! System test of the robot view's conformance to Foxglove's published schemas: a short
//! lockstep run (tests/recording/short-lockstep.toml) is recorded, and every message of every
//! channel whose schema is one of Foxglove's (`foxglove.<Name>`, `jsonschema`: `/tf` and
//! `/scene`) is validated against the JSON Schema of that name from the npm package
//! `@foxglove/schemas` by the validator ajv, both at pinned versions ([`PACKAGES`]),
//! installed by the test into `<target-dir>/node-foxglove` (`npm install --no-save`, reused
//! when the pinned versions are there). The package is the reference, not the recorder's
//! copies: the test also checks that those copies (bins/recorder/schemas/foxglove/) are the
//! package's schemas as its README says they were written, and that each channel's schema
//! record holds the copy's bytes. It cannot pass on nothing: each channel must have as many
//! messages validated as the file holds, and `/tf` and `/scene` at least one.
//!
//! The validation itself is tested too: a scene entity short of its primitive arrays (what
//! the recorder once wrote) must fail, naming the channel, the message and ajv's error.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use handarm_system_tests::{Scratch, bin_dir, root};
use serde_json::{Value, json};

const LAUNCH: &str = "tests/recording/short-lockstep.toml";
/// The npm packages the check installs, pinned: (name, version).
const PACKAGES: [(&str, &str); 2] = [("@foxglove/schemas", "2.1.0"), ("ajv", "8.20.0")];
/// The recorder's copies of the schemas (`<Name>.json` for `foxglove.<Name>`).
const VENDORED: &str = "bins/recorder/schemas/foxglove";
/// The Foxglove-schema channels a recording of a scene must have.
const FOXGLOVE_TOPICS: [&str; 2] = ["/tf", "/scene"];

/// One install at a time (tests of one process share the folder).
static INSTALL: Mutex<()> = Mutex::new(());

/// The folder whose `node_modules` holds the pinned [`PACKAGES`]: `<target-dir>/node-foxglove`,
/// installed into with npm unless every package there already has its pinned version.
fn node_modules() -> PathBuf {
    let _one = INSTALL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = bin_dir()
        .parent()
        .expect("target/<profile> has a parent")
        .join("node-foxglove");
    let installed = |name: &str| {
        std::fs::read_to_string(dir.join("node_modules").join(name).join("package.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .and_then(|p| p["version"].as_str().map(str::to_owned))
    };
    if PACKAGES
        .iter()
        .all(|(n, v)| installed(n).as_deref() == Some(*v))
    {
        return dir;
    }
    std::fs::create_dir_all(&dir).expect("create the node folder");
    // a package.json of its own, so that npm installs here and not into a parent folder's
    std::fs::write(
        dir.join("package.json"),
        "{ \"name\": \"handarm-foxglove-check\", \"private\": true }\n",
    )
    .expect("write package.json");
    ensure_node();
    let specs: Vec<String> = PACKAGES.iter().map(|(n, v)| format!("{n}@{v}")).collect();
    let out = Command::new("npm")
        .args([
            "install",
            "--no-save",
            "--no-package-lock",
            "--no-audit",
            "--no-fund",
        ])
        .args(&specs)
        .current_dir(&dir)
        .output()
        .unwrap_or_else(|e| panic!("npm install {specs:?}: {e} (are node and npm installed?)"));
    assert!(
        out.status.success(),
        "npm install {specs:?} in {} failed: {}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    for (n, v) in PACKAGES {
        assert_eq!(installed(n).as_deref(), Some(v), "{n} after npm install");
    }
    dir
}

/// Node and npm: when the machine has none, installed from the distribution's packages
/// (Debian `nodejs` and `npm`, [`handarm_system_tests::apt_get_install`]), so a fresh machine with only the
/// Rust toolchain runs the check too.
pub(crate) fn ensure_node() {
    let has = |cmd: &str| {
        Command::new(cmd)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if has("node") && has("npm") {
        return;
    }
    let installed = handarm_system_tests::apt_get_install(&["nodejs", "npm"]);
    assert!(
        installed && has("node") && has("npm"),
        "node and npm are missing and apt-get could not install them (the check needs them \
         to run Foxglove's published schemas through ajv)"
    );
}

/// What `tests/foxglove/validate.js` found.
#[derive(Debug)]
struct Validation {
    versions: BTreeMap<String, String>,
    /// per topic, messages checked
    validated: BTreeMap<String, u64>,
    /// per topic, messages that failed
    failed: BTreeMap<String, u64>,
    /// the first failures: "channel <topic>, message <index>: <ajv's errors>"
    failures: Vec<String>,
    /// per vendored file: "identical" or why not
    vendored: BTreeMap<String, String>,
    /// per topic: whether its schema record is the package's schema ("same")
    records: BTreeMap<String, String>,
}

/// Runs the validator on `lines` (the script's input format, see the script), in `dir`.
fn validate(lines: &[Value], dir: &Path) -> Validation {
    let modules = node_modules();
    let input = dir.join("foxglove-messages.jsonl");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&input).expect("create input"));
    for l in lines {
        serde_json::to_writer(&mut f, l).expect("write a line");
        f.write_all(b"\n").expect("write a line");
    }
    f.into_inner().expect("flush input");
    let out = Command::new("node")
        .arg(root().join("tests/foxglove/validate.js"))
        .arg(&modules)
        .arg(&input)
        .arg(root().join(VENDORED))
        .output()
        .expect("start node");
    assert!(
        out.status.success(),
        "validate.js failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "validate.js output is not JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    let strings = |k: &str| -> BTreeMap<String, String> {
        serde_json::from_value(v[k].clone()).unwrap_or_else(|e| panic!("{k}: {e}: {v}"))
    };
    let counts = |k: &str| -> BTreeMap<String, u64> {
        serde_json::from_value(v[k].clone()).unwrap_or_else(|e| panic!("{k}: {e}: {v}"))
    };
    let failures = v["failures"]
        .as_array()
        .expect("failures")
        .iter()
        .map(|f| {
            format!(
                "channel {}, message {}: {}",
                f["topic"].as_str().unwrap_or("?"),
                f["index"],
                f["errors"].as_str().unwrap_or("?")
            )
        })
        .collect();
    Validation {
        versions: strings("versions"),
        validated: counts("validated"),
        failed: counts("failed"),
        failures,
        vendored: strings("vendored"),
        records: strings("records"),
    }
}

/// The Foxglove-schema channels of a recording: the validator's input lines (each channel's
/// schema record, then every message with its index in the channel), and per topic the
/// schema record's bytes and the message count.
struct FoxgloveChannels {
    lines: Vec<Value>,
    schemas: BTreeMap<String, (String, Vec<u8>)>,
    counts: BTreeMap<String, u64>,
}

fn foxglove_channels(mcap: &Path) -> FoxgloveChannels {
    let bytes = std::fs::read(mcap).expect("read run.mcap");
    let mut lines = Vec::new();
    let mut schemas = BTreeMap::new();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP header") {
        let m = m.expect("a readable message");
        let topic = &m.channel.topic;
        let Some(schema) = m.channel.schema.as_ref() else {
            continue;
        };
        if !schema.name.starts_with("foxglove.") {
            continue;
        }
        assert_eq!(schema.encoding, "jsonschema", "{topic}: schema encoding");
        assert_eq!(
            m.channel.message_encoding, "json",
            "{topic}: message encoding"
        );
        if !schemas.contains_key(topic) {
            let text = String::from_utf8(schema.data.to_vec())
                .unwrap_or_else(|e| panic!("{topic}: schema is not UTF-8: {e}"));
            lines.push(
                json!({ "kind": "schema", "topic": topic, "schema": schema.name, "data": text }),
            );
            schemas.insert(topic.clone(), (schema.name.clone(), schema.data.to_vec()));
        }
        let index = counts.entry(topic.clone()).or_default();
        let data = String::from_utf8(m.data.to_vec())
            .unwrap_or_else(|e| panic!("{topic}: message {index} is not UTF-8: {e}"));
        lines.push(json!({
            "kind": "message", "topic": topic, "schema": schema.name, "index": *index, "data": data
        }));
        *index += 1;
    }
    FoxgloveChannels {
        lines,
        schemas,
        counts,
    }
}

#[test]
fn every_foxglove_channel_of_a_recording_satisfies_the_published_schemas() {
    let s = Scratch::new("foxglove");
    let run = s.launch(LAUNCH, &["--quiet"]);
    run.assert_success();
    let ch = foxglove_channels(&s.run_dir().join("run.mcap"));
    for t in FOXGLOVE_TOPICS {
        assert!(
            ch.counts.get(t).is_some_and(|&n| n > 0),
            "{t}: no messages with a Foxglove schema: {:?}",
            ch.counts
        );
    }
    // each schema record is the recorder's copy, byte for byte
    for (topic, (name, data)) in &ch.schemas {
        let short = name.strip_prefix("foxglove.").expect("a foxglove name");
        let file = root().join(VENDORED).join(format!("{short}.json"));
        let copy = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(
            *data == copy,
            "{topic}: the schema record is not {}",
            file.display()
        );
    }

    let v = validate(&ch.lines, &s.dir);
    let pinned: BTreeMap<String, String> = PACKAGES
        .iter()
        .map(|(n, v)| ((*n).to_owned(), (*v).to_owned()))
        .collect();
    assert_eq!(v.versions, pinned, "the validator ran with other packages");
    assert!(
        v.failures.is_empty(),
        "messages failing Foxglove's schemas (per topic {:?}):\n{}",
        v.failed,
        v.failures.join("\n")
    );
    assert_eq!(
        v.validated, ch.counts,
        "messages validated per topic vs in the file"
    );
    assert_eq!(
        v.records,
        ch.schemas
            .keys()
            .map(|t| (t.clone(), "same".to_owned()))
            .collect::<BTreeMap<_, _>>(),
        "schema records vs the package's schemas"
    );
    let copies: BTreeMap<String, String> = ["FrameTransform.json", "SceneUpdate.json"]
        .into_iter()
        .map(|f| (f.to_owned(), "identical".to_owned()))
        .collect();
    assert_eq!(
        v.vendored, copies,
        "the recorder's copies vs the package's schemas"
    );
}

#[test]
fn a_scene_entity_without_its_primitive_arrays_fails_naming_channel_message_and_error() {
    let s = Scratch::new("foxglove-neg");
    let entity = |with_arrays: bool| {
        let mut e = json!({
            "timestamp": { "sec": 0, "nsec": 0 }, "frame_id": "world", "id": "table",
            "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": true, "metadata": [],
            "cubes": [{
                "pose": { "position": { "x": 0.0, "y": 0.0, "z": 0.0 },
                          "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } },
                "size": { "x": 1.0, "y": 1.0, "z": 0.02 },
                "color": { "r": 0.6, "g": 0.6, "b": 0.6, "a": 0.6 }
            }]
        });
        if with_arrays {
            for k in [
                "arrows",
                "spheres",
                "cylinders",
                "lines",
                "triangles",
                "texts",
                "models",
            ] {
                e[k] = json!([]);
            }
        }
        json!({ "deletions": [], "entities": [e] }).to_string()
    };
    let msg = |index: u64, data: String| {
        json!({ "kind": "message", "topic": "/scene", "schema": "foxglove.SceneUpdate",
                "index": index, "data": data })
    };
    let v = validate(&[msg(0, entity(true)), msg(1, entity(false))], &s.dir);
    assert_eq!(v.validated["/scene"], 2);
    assert_eq!(v.failed["/scene"], 1);
    assert_eq!(v.failures.len(), 1, "{:?}", v.failures);
    let f = &v.failures[0];
    assert!(
        f.starts_with("channel /scene, message 1: ")
            && f.contains("/entities/0")
            && f.contains("must have required property 'arrows'"),
        "{f}"
    );
}
