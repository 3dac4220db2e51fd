//! The one-process mode (`[run] clock = "fused"`, docs/DESIGN.md "One-process mode"): the
//! launch file lists its processes as for lockstep, each is checked by its own binary in
//! the preflight (`--check`, `--clock lockstep`), and then, instead of one child per node,
//! the launcher starts one `sim-fused` child that runs every node it can (plant-sim,
//! vllc-finger, llc-finger, llc-arm, mlc-master, the recorder) from the very command lines
//! those processes would get. Every other process starts as usual and joins the run as a
//! lockstep participant of the plant in `sim-fused`.
//!
//! `sim-fused` takes the place of the first node (the plant) in the start order and ends
//! the run (it exits when the task is over). When a node in it fails, it says so in its
//! report (`<run_dir>/sim-fused.json`) and the launcher names the node as it names a
//! process that died ([`node_failure`]).

use std::path::Path;

use crate::config::{LaunchFile, ProcessSpec};

/// Name and binary of the one-process child.
pub const SIM_FUSED: &str = "sim-fused";
/// Its report in the run folder.
pub const REPORT_FILE: &str = "sim-fused.json";
/// Its exit code when a node failed (`handarm_sim_fused::exit::NODE_FAILED`).
pub const EXIT_NODE_FAILED: i32 = 4;
/// The binaries whose nodes run in `sim-fused`.
pub const NODE_BINS: [&str; 6] = [
    "plant-sim",
    "vllc-finger",
    "llc-finger",
    "llc-arm",
    "mlc-master",
    "recorder",
];

/// Whether `p` is the recorder (its node runs after the others of each tick).
fn is_recorder(p: &ProcessSpec) -> bool {
    Path::new(&p.bin).file_name().and_then(|n| n.to_str()) == Some("recorder")
}

/// Whether process `p` runs as a node in `sim-fused`.
pub fn is_node(p: &ProcessSpec) -> bool {
    p.common_args
        && Path::new(&p.bin)
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| NODE_BINS.contains(&n))
}

/// The process set the launcher starts for a fused launch file: the nodes (see
/// [`is_node`]) replaced by one `sim-fused` child at the place of the first, every other
/// process kept. `sim-fused`'s arguments carry each node's name, binary and command line
/// (the common arguments, then its own), placeholders unexpanded: they are expanded when
/// `sim-fused` starts, as every child's are. The nodes keep the launch file's order, the
/// recorder (which the launcher puts first) moved after the others: its drain at a tick
/// then follows the tick's cycles, and it holds back what they stamped at the tick, as the
/// recorder process does.
pub fn fuse(launch: &LaunchFile) -> LaunchFile {
    let mut args: Vec<String> = vec!["--report".into(), format!("{{run_dir}}/{REPORT_FILE}")];
    let mut processes = Vec::with_capacity(launch.processes.len());
    let mut placed = false;
    let mut ends_run = false;
    let mut rate_hz = 0.0;
    let (recorders, others): (Vec<&ProcessSpec>, Vec<&ProcessSpec>) = launch
        .processes
        .iter()
        .partition(|p| is_node(p) && is_recorder(p));
    let first_node = launch.processes.iter().position(is_node);
    let mut nodes: Vec<&ProcessSpec> = others.iter().copied().filter(|p| is_node(p)).collect();
    nodes.extend(recorders);
    if let Some(r) = nodes.iter().find(|p| !is_recorder(p)) {
        rate_hz = r.rate_hz;
    }
    for (i, p) in launch.processes.iter().enumerate() {
        if !is_node(p) {
            processes.push(p.clone());
            continue;
        }
        if !placed && Some(i) == first_node {
            placed = true;
            processes.push(ProcessSpec {
                name: SIM_FUSED.into(),
                bin: SIM_FUSED.into(),
                rate_hz: 0.0,
                args: Vec::new(),
                ends_run: false,
                common_args: false,
                ready_file: None,
                host: None,
            });
        }
    }
    for p in nodes {
        ends_run |= p.ends_run;
        args.extend(["--node".into(), p.name.clone(), p.bin.clone()]);
        args.extend([
            "--domain".into(),
            "{domain}".into(),
            "--clock".into(),
            launch.run.clock.as_arg().into(),
            "--rate".into(),
            p.rate_hz.to_string(),
        ]);
        args.extend(p.args.iter().cloned());
    }
    if let Some(f) = processes.iter_mut().find(|p| p.name == SIM_FUSED) {
        f.args = args;
        f.rate_hz = rate_hz;
        f.ends_run = ends_run;
    }
    LaunchFile {
        run: launch.run.clone(),
        processes,
        hosts: Vec::new(),
    }
}

/// The node `sim-fused` names as failed in its report in `run_dir`, with the tick and the
/// error in words, if any.
pub fn node_failure(run_dir: &Path) -> Option<(String, String)> {
    let text = std::fs::read_to_string(run_dir.join(REPORT_FILE)).ok()?;
    let doc: serde_json::Value = serde_json::from_str(&text).ok()?;
    let f = doc.get("failures")?.as_array()?.first()?;
    let node = f.get("node")?.as_str()?.to_owned();
    let tick = f
        .get("tick")
        .and_then(serde_json::Value::as_u64)
        .unwrap_or(0);
    let error = f
        .get("error")
        .and_then(serde_json::Value::as_str)
        .unwrap_or("");
    Some((
        node,
        format!("failed at tick {tick} in {SIM_FUSED}: {error}"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording;

    #[test]
    fn the_nodes_and_the_recorder_become_one_child_the_recorder_last() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sim-fused.toml");
        let mut l = LaunchFile::load(&path).unwrap();
        assert_eq!(l.run.clock, crate::ClockMode::Fused);
        let mut nodes: Vec<String> = l.processes.iter().map(|p| p.name.clone()).collect();
        recording::add_recorder(&mut l, &path);
        assert_eq!(l.processes[0].name, recording::RECORDER);
        nodes.push(recording::RECORDER.into());
        let f = fuse(&l);
        let names: Vec<&str> = f.processes.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, [SIM_FUSED]);
        let s = &f.processes[0];
        assert!(s.ends_run && !s.common_args);
        assert_eq!(s.rate_hz, 1000.0, "the plant's rate");
        let at: Vec<usize> = (0..s.args.len())
            .filter(|&i| s.args[i] == "--node")
            .collect();
        assert_eq!(at.len(), nodes.len());
        let named: Vec<&str> = at.iter().map(|&i| s.args[i + 1].as_str()).collect();
        assert_eq!(named, nodes.iter().map(String::as_str).collect::<Vec<_>>());
        // each node's command line: the common arguments first, with the lockstep clock
        let plant = &s.args[at[0] + 3..at[1]];
        assert_eq!(
            &plant[..6],
            [
                "--domain", "{domain}", "--clock", "lockstep", "--rate", "1000"
            ]
        );
        // the recorder's wait was added to the plant's arguments before the fusing
        assert!(plant.iter().any(|a| a == "--expect"));
        let args = f.expand_args(s, "dom", Path::new("/r"));
        assert!(args.contains(&"/r/sim-fused.json".to_owned()));
        assert!(!args.iter().any(|a| a.contains('{')), "{args:?}");
    }

    #[test]
    fn the_failed_node_of_the_report_is_named_with_its_tick_and_error() {
        let dir = std::env::temp_dir().join(format!("handarm-fused-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(node_failure(&dir), None, "no report, no failure");
        std::fs::write(
            dir.join(REPORT_FILE),
            r#"{"failures": [{"node": "llc-arm", "tick": 1204, "error": "cycle 1204: law"}]}"#,
        )
        .unwrap();
        let got = node_failure(&dir);
        std::fs::write(dir.join(REPORT_FILE), r#"{"failures": []}"#).unwrap();
        let none = node_failure(&dir);
        let _ = std::fs::remove_dir_all(&dir);
        let (node, status) = got.expect("the failure");
        assert_eq!(node, "llc-arm");
        assert!(
            status.contains("tick 1204") && status.contains("cycle 1204: law"),
            "{status}"
        );
        assert_eq!(none, None);
    }
}
