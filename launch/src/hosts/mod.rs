//! A run split across two hosts (docs/DESIGN.md "Across hosts").
//!
//! A launch file with `[[host]]` sections names the machines, and each `[[process]]` says
//! which one it runs on (`host = "..."`). On each machine `handarm-launch FILE --host NAME`
//! starts that host's part ([`split`]): a `bridge` process first, then the host's processes
//! in launch-file order.
//!
//! - **What crosses** follows from the split ([`roles`]): a topic read on this host and
//!   published on the other is imported, one published here and read there is exported.
//!   Every process's `status/<name>` goes to the other host too (mlc-master watches the
//!   controllers' SAFE latches, each launcher shows every process's loop statistics), and
//!   `task/state` goes to a host without mlc-master (its launcher follows the task and ends
//!   with it). `system/estop` crosses both ways: either host may raise it.
//! - **The bridge** listens on its host's `address`; the second host's also connects to the
//!   first's. The launcher starts the rest of the host once the bridge is ready (it has met
//!   its peer), so start the two hosts' launchers within the bridge's ready timeout of each
//!   other.
//! - **How a host's run ends**: the host with the `ends_run` process ends as on one host;
//!   the bridge ends every host's run too: it exits 0 when the peer bridge said goodbye (the
//!   other host ended its run), non-zero when the peer was lost (named as a process that
//!   died). A host without the `ends_run` process also ends when `task/state` says the task
//!   is done or failed.
//! - Real time only: the lockstep tick barrier does not cross hosts, so a lockstep or fused
//!   launch file with `[[host]]` sections is refused.

use std::collections::BTreeSet;

use handarm_msgs::paths;

use crate::config::{
    ClockMode, DEFAULT_TICK_RATE, HostSpec, LaunchFile, ProcessSpec, flag_value, is_master,
    valid_domain_char,
};

pub mod roles;

/// The bridge binary.
pub const BRIDGE_BIN: &str = "bridge";
/// The bridge's poll rate, Hz (`--rate`).
pub const BRIDGE_RATE_HZ: f64 = 5_000.0;
/// How many hosts a split run has: one bridge joins two.
pub const HOSTS: usize = 2;

/// The name of host `host`'s bridge process (`status/<name>`, its log file).
pub fn bridge_name(host: &str) -> String {
    format!("bridge-{host}")
}

/// Checks the `[[host]]` sections and the processes' `host` fields; the message names the
/// entry, the value and what is allowed.
pub fn check(launch: &LaunchFile) -> Result<(), String> {
    if launch.hosts.is_empty() {
        if let Some(p) = launch.processes.iter().find(|p| p.host.is_some()) {
            return Err(format!(
                "process {:?} has host = {:?}, but the file has no [[host]] sections",
                p.name,
                p.host.as_deref().unwrap_or_default()
            ));
        }
        return Ok(());
    }
    if launch.hosts.len() != HOSTS {
        return Err(format!(
            "{} [[host]] sections: a split run has exactly {HOSTS} (one bridge joins two hosts)",
            launch.hosts.len()
        ));
    }
    if launch.run.clock == ClockMode::Fused {
        return Err(
            "run.clock = \"fused\" with [[host]] sections: one process cannot run on two \
             hosts (use \"lockstep\" or \"realtime\")"
                .into(),
        );
    }
    let mut names = BTreeSet::new();
    for (i, h) in launch.hosts.iter().enumerate() {
        if h.name.is_empty() || !h.name.chars().all(valid_domain_char) {
            return Err(format!(
                "host[{i}].name = {:?}: must be non-empty ASCII letters, digits, '-' or '_'",
                h.name
            ));
        }
        if !names.insert(h.name.as_str()) {
            return Err(format!(
                "host[{i}].name = {:?}: duplicate host name",
                h.name
            ));
        }
        check_address(&h.address)
            .map_err(|why| format!("host[{i}] ({:?}).address = {:?}: {why}", h.name, h.address))?;
        if launch
            .processes
            .iter()
            .any(|p| p.name == bridge_name(&h.name))
        {
            return Err(format!(
                "host[{i}] ({:?}): a process is named {:?}, the name of the host's bridge",
                h.name,
                bridge_name(&h.name)
            ));
        }
    }
    for p in &launch.processes {
        match &p.host {
            None => {
                return Err(format!(
                    "process {:?} has no host: with [[host]] sections every process says \
                     which it runs on (host = one of {})",
                    p.name,
                    host_list(&launch.hosts)
                ));
            }
            Some(h) if !names.contains(h.as_str()) => {
                return Err(format!(
                    "process {:?}: host = {h:?} is not a [[host]] (one of {})",
                    p.name,
                    host_list(&launch.hosts)
                ));
            }
            Some(_) => {}
        }
        roles::topics_of(p)?;
    }
    for h in &launch.hosts {
        if !launch
            .processes
            .iter()
            .any(|p| p.host.as_deref() == Some(&h.name))
        {
            return Err(format!("host {:?} runs no process", h.name));
        }
    }
    if launch.run.clock == ClockMode::Lockstep {
        let masters: Vec<&ProcessSpec> = launch.processes.iter().filter(|p| is_master(p)).collect();
        if masters.len() != 1 {
            return Err(format!(
                "a lockstep run split across hosts has one clock master (plant-sim), on one \
                 host; this one has {}",
                masters.len()
            ));
        }
    }
    Ok(())
}

fn host_list(hosts: &[HostSpec]) -> String {
    hosts
        .iter()
        .map(|h| format!("{:?}", h.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Checks a `tcp/ADDR:PORT` endpoint.
pub fn check_address(v: &str) -> Result<(), &'static str> {
    let addr = v
        .strip_prefix("tcp/")
        .ok_or("it does not start with tcp/ (allowed: tcp/ADDR:PORT)")?;
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or("no :PORT after the address (allowed: tcp/ADDR:PORT)")?;
    if host.is_empty() || host.contains(['/', '#', '?', ',', ' ']) {
        return Err("the address is empty or holds one of / # ? , or a space");
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(()),
        _ => Err("the port is not a number 1..=65535"),
    }
}

/// One host's part of a split run.
#[derive(Debug, Clone)]
pub struct HostPart {
    /// this host's name
    pub host: String,
    /// the other host's name
    pub peer: String,
    /// the processes this host starts: its bridge first, then its own in file order
    /// (`hosts` is empty: the part is a one-host launch file)
    pub launch: LaunchFile,
    /// the other host's processes' names
    pub remote: Vec<String>,
    /// topics this host sends to the other
    pub exports: Vec<String>,
    /// topics this host receives from the other
    pub imports: Vec<String>,
    /// topics carried both ways
    pub exchanged: Vec<String>,
    /// whether this host runs the process whose exit ends the run
    pub ends_here: bool,
    /// whether mlc-master (the task's summary) runs here
    pub task_here: bool,
    /// whether plant-sim (the truth's summary) runs here
    pub plant_here: bool,
}

/// What the processes of `procs` publish and read (observers excluded).
fn traffic(procs: &[&ProcessSpec]) -> Result<(BTreeSet<String>, BTreeSet<String>), String> {
    let (mut pubs, mut reads) = (BTreeSet::new(), BTreeSet::new());
    for p in procs {
        if let Some(t) = roles::topics_of(p)? {
            pubs.extend(t.publishes);
            reads.extend(t.reads);
            pubs.insert(paths::STATUS.replace("{name}", &p.name));
        }
    }
    Ok((pubs, reads))
}

/// Whether a host's launcher reads `topic`: every status, and `task/state` when the task's
/// process runs elsewhere.
fn launcher_reads(topic: &str, task_elsewhere: bool) -> bool {
    topic.starts_with("status/") || (task_elsewhere && topic == paths::TASK_STATE)
}

/// The part of `launch` that host `host` runs (see the module docs). `launch` has been
/// checked ([`check`]); the error names the host asked for and the ones there are.
pub fn split(launch: &LaunchFile, host: &str) -> Result<HostPart, String> {
    let Some(me) = launch.hosts.iter().position(|h| h.name == host) else {
        return Err(if launch.hosts.is_empty() {
            format!("--host {host:?}: the launch file has no [[host]] sections")
        } else {
            format!(
                "--host {host:?} is not a [[host]] of the launch file (one of {})",
                host_list(&launch.hosts)
            )
        });
    };
    let peer = &launch.hosts[1 - me];
    let on = |h: &str| -> Vec<&ProcessSpec> {
        launch
            .processes
            .iter()
            .filter(|p| p.host.as_deref() == Some(h))
            .collect()
    };
    let (mine, theirs) = (on(host), on(&peer.name));
    let (my_pubs, my_reads) = traffic(&mine)?;
    let (their_pubs, their_reads) = traffic(&theirs)?;
    let ends_here = mine.iter().any(|p| p.ends_run);
    let runs = |procs: &[&ProcessSpec], bin: &str| procs.iter().any(|p| roles::bin_name(p) == bin);
    let (task_here, task_there) = (runs(&mine, "mlc-master"), runs(&theirs, "mlc-master"));
    let plant_here = runs(&mine, "plant-sim");
    let exports: Vec<String> = my_pubs
        .iter()
        .filter(|t| their_reads.contains(*t) || launcher_reads(t, !task_there && task_here))
        .cloned()
        .collect();
    let imports: Vec<String> = their_pubs
        .iter()
        .filter(|t| my_reads.contains(*t) || launcher_reads(t, !task_here && task_there))
        .cloned()
        .collect();
    let exchanged = vec![paths::SYSTEM_ESTOP.to_owned()];
    let mut bridge = bridge_spec(launch, me, &exports, &imports, &exchanged);
    let mut processes: Vec<ProcessSpec> = mine.into_iter().cloned().collect();
    if launch.run.clock == ClockMode::Lockstep {
        lockstep_roles(launch, &mut bridge, &mut processes);
    }
    processes.insert(0, bridge);
    Ok(HostPart {
        host: host.to_owned(),
        peer: peer.name.clone(),
        launch: LaunchFile {
            run: launch.run.clone(),
            processes,
            hosts: Vec::new(),
        },
        remote: theirs.iter().map(|p| p.name.clone()).collect(),
        exports,
        imports,
        exchanged,
        ends_here,
        task_here,
        plant_here,
    })
}

/// A lockstep part: the bridge runs at the tick rate (a participant due every tick on the
/// master's host, the master of the board on the other, waiting for that host's
/// participants), and the master waits for the bridge among its participants.
fn lockstep_roles(launch: &LaunchFile, bridge: &mut ProcessSpec, processes: &mut [ProcessSpec]) {
    let tick = launch
        .processes
        .iter()
        .find(|p| is_master(p))
        .and_then(|m| flag_value(&m.args, "--tick-rate"))
        .and_then(|(_, v)| v.parse::<f64>().ok())
        .unwrap_or(DEFAULT_TICK_RATE);
    bridge.rate_hz = tick;
    bridge
        .args
        .extend(["--tick-rate".to_owned(), tick.to_string()]);
    let participants = |except: &str, procs: &[ProcessSpec]| -> Vec<String> {
        procs
            .iter()
            .filter(|p| p.common_args && p.name != except && !is_master(p))
            .map(|p| p.name.clone())
            .collect()
    };
    match processes.iter().position(is_master) {
        Some(m) => {
            let mut expect = participants(&processes[m].name, processes);
            expect.push(bridge.name.clone());
            let master = &mut processes[m];
            if flag_value(&master.args, "--expect").is_none()
                && flag_value(&master.args, "--participants").is_none()
            {
                master
                    .args
                    .extend(["--expect".to_owned(), expect.join(",")]);
            }
        }
        None => {
            let expect = participants(&bridge.name, processes);
            bridge
                .args
                .extend(["--expect".to_owned(), expect.join(",")]);
        }
    }
}

/// What the host's bridge said when it lost its peer (its log's `peer ... lost: ...` line),
/// if it did: the other host went away, whatever else the run's end names.
pub fn peer_lost(run_dir: &std::path::Path, part: &HostPart) -> Option<String> {
    let log = run_dir.join(format!("{}.log", bridge_name(&part.host)));
    let text = std::fs::read_to_string(log).ok()?;
    text.lines()
        .rev()
        .find(|l| l.starts_with("bridge: peer ") && l.contains(" lost: "))
        .map(|l| l.trim_start_matches("bridge: ").to_owned())
}

/// The bridge process of host `me`.
fn bridge_spec(
    launch: &LaunchFile,
    me: usize,
    exports: &[String],
    imports: &[String],
    exchanged: &[String],
) -> ProcessSpec {
    let host = &launch.hosts[me];
    let name = bridge_name(&host.name);
    let mut args = vec![
        "--name".to_owned(),
        name.clone(),
        "--zenoh-listen".to_owned(),
        host.address.clone(),
    ];
    if me > 0 {
        args.extend([
            "--zenoh-connect".to_owned(),
            launch.hosts[0].address.clone(),
        ]);
    }
    for (flag, list) in [
        ("--export", exports),
        ("--import", imports),
        ("--exchange", exchanged),
    ] {
        if !list.is_empty() {
            args.extend([flag.to_owned(), list.join(",")]);
        }
    }
    args.extend([
        "--ready-file".to_owned(),
        format!("{{run_dir}}/{name}.ready"),
        "--stats-file".to_owned(),
        format!("{{run_dir}}/{name}.json"),
    ]);
    ProcessSpec {
        name: name.clone(),
        bin: BRIDGE_BIN.to_owned(),
        rate_hz: BRIDGE_RATE_HZ,
        args,
        ends_run: true,
        common_args: true,
        ready_file: Some(format!("{{run_dir}}/{name}.ready")),
        host: Some(host.name.clone()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::{Path, PathBuf};

    fn shipped() -> LaunchFile {
        load("two-host.toml")
    }

    fn load(name: &str) -> LaunchFile {
        LaunchFile::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(name)).unwrap()
    }

    fn value<'a>(p: &'a ProcessSpec, flag: &str) -> Vec<&'a str> {
        flag_value(&p.args, flag)
            .map(|(_, v)| v.split(',').collect())
            .unwrap_or_default()
    }

    #[test]
    fn in_lockstep_the_bridges_carry_the_tick_the_relay_waits_for_its_hosts_participants() {
        let launch = load("two-host-lockstep.toml");
        let arm = split(&launch, "arm").unwrap();
        let hand = split(&launch, "hand").unwrap();
        let (ba, bh) = (&arm.launch.processes[0], &hand.launch.processes[0]);
        for b in [ba, bh] {
            assert_eq!(b.rate_hz, 1000.0);
            assert_eq!(value(b, "--tick-rate"), ["1000"]);
        }
        // host arm: plant-sim is the master and waits for its host's participants and the
        // bridge standing in for the other host's
        let plant = arm
            .launch
            .processes
            .iter()
            .find(|p| p.name == "plant-sim")
            .unwrap();
        assert_eq!(
            value(plant, "--expect"),
            ["llc-arm", "mlc-master", "bridge-arm"]
        );
        assert!(!is_master(ba) && value(ba, "--expect").is_empty());
        // host hand: the bridge is the board's master, for the eight finger controllers
        assert!(is_master(bh));
        let mut want: Vec<String> = (0..4)
            .flat_map(|i| [format!("vllc-finger-{i}"), format!("llc-finger-{i}")])
            .collect();
        want.sort();
        let mut got: Vec<String> = value(bh, "--expect")
            .iter()
            .map(|s| s.to_string())
            .collect();
        got.sort();
        assert_eq!(got, want);
        // each part passes the launch file's rate rules against its own master
        arm.launch.check_rates(Path::new("arm")).unwrap();
        hand.launch.check_rates(Path::new("hand")).unwrap();
    }

    fn with(edit: impl Fn(&str) -> String) -> Result<LaunchFile, crate::LaunchError> {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("two-host.toml");
        let text = edit(&std::fs::read_to_string(&src).unwrap());
        let dir = std::env::temp_dir().join(format!("hosts-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p: PathBuf = dir.join(format!(
            "two-host-{}.toml",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        // the named files are relative to the shipped file's folder
        let text = text.replace(
            "\"../",
            &format!("\"{}/../", src.parent().unwrap().display()),
        );
        std::fs::write(&p, text).unwrap();
        LaunchFile::load(&p)
    }

    #[test]
    fn the_split_carries_what_the_other_host_reads_and_estop_both_ways() {
        let launch = shipped();
        let arm = split(&launch, "arm").unwrap();
        let hand = split(&launch, "hand").unwrap();
        assert_eq!(arm.exports, hand.imports);
        assert_eq!(hand.exports, arm.imports);
        let has = |v: &[String], t: &str| v.iter().any(|x| x == t);
        for i in 0..handarm_msgs::FINGERS {
            // the MLC's references go to the fingers, the fingers' states come back
            assert!(has(&arm.exports, &format!("finger/{i}/tip_ref")));
            assert!(has(&hand.exports, &format!("finger/{i}/tip_state")));
            // the plant's sensors and the motors' commands
            assert!(has(&arm.exports, &format!("hw/finger/{i}/sensors")));
            assert!(has(&hand.exports, &format!("hw/finger/{i}/motor_cmd")));
            assert!(has(&hand.exports, &format!("status/llc-finger-{i}")));
            // a finger's own loop stays on its host
            assert!(!has(&hand.exports, &format!("finger/{i}/joint_vel_ref")));
            assert!(!has(&hand.exports, &format!("finger/{i}/joint_state")));
        }
        // the hand host follows the task; the arm's own loop stays home
        assert!(has(&arm.exports, "task/state"));
        assert!(!has(&arm.exports, "arm/joint_state"));
        assert!(!has(&arm.exports, "arm/palm_goal"));
        assert!(!has(&arm.exports, "sim/truth"));
        assert_eq!(arm.exchanged, vec!["system/estop".to_owned()]);
        // each part is its host's processes behind its bridge
        assert_eq!(arm.launch.processes[0].name, "bridge-arm");
        assert_eq!(hand.launch.processes[0].name, "bridge-hand");
        assert_eq!(arm.launch.processes.len() + hand.launch.processes.len(), 13);
        assert!(arm.ends_here && !hand.ends_here);
        // the second host's bridge connects to the first's
        let args = &hand.launch.processes[0].args;
        let at = args.iter().position(|a| a == "--zenoh-connect").unwrap();
        assert_eq!(args[at + 1], launch.hosts[0].address);
        assert!(
            !arm.launch.processes[0]
                .args
                .contains(&"--zenoh-connect".to_owned())
        );
    }

    #[test]
    fn a_bad_host_split_is_refused_naming_the_entry() {
        let err = |edit: &dyn Fn(&str) -> String| with(edit).unwrap_err().to_string();
        let e = err(&|t| t.replacen("host = \"hand\"", "host = \"foot\"", 1));
        assert!(e.contains("host = \"foot\" is not a [[host]]"), "{e}");
        let e = err(&|t| t.replacen("host = \"hand\"\n", "", 1));
        assert!(e.contains("has no host"), "{e}");
        let e = err(&|t| t.replacen("tcp/10.77.0.2:7447", "udp/10.77.0.2:7447", 1));
        assert!(e.contains("address = \"udp/10.77.0.2:7447\""), "{e}");
        let e = err(&|t| t.replace("clock = \"realtime\"", "clock = \"fused\""));
        assert!(e.contains("one process cannot run on two hosts"), "{e}");
        let e = err(&|t| t.replacen("name = \"hand\"", "name = \"arm\"", 1));
        assert!(e.contains("duplicate host name"), "{e}");
        let launch = shipped();
        let e = split(&launch, "foot").unwrap_err();
        assert!(e.contains("one of \"arm\", \"hand\""), "{e}");
    }
}
