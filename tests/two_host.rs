//! Two hosts on one machine, and a topic carried between them by two bridges
//! (docs/DESIGN.md "Across hosts").
//!
//! A simulated host ([`SimHost`]) is a set of namespaces made by `unshare`: mount (its own
//! tmpfs on `/dev/shm` and `/tmp/iceoryx2`, so the iceoryx2 domains of the two hosts share
//! nothing), network (only `lo`, plus one end of a veth pair to the other host, fixed
//! addresses 10.77.0.1 and 10.77.0.2), time (host B's CLOCK_MONOTONIC runs [`OFFSET_S`]
//! ahead, so any comparison of two hosts' monotonic stamps is off by 1000 s and shows) and
//! pid (its first process holds the namespaces; SIGKILL to it ends every process of the
//! host, and the kernel removes the veth pair with the network namespace). Processes are
//! started in a host with `nsenter`. The rest of the file system (`/tmp`, the binaries) is
//! shared, so logs are read from outside.
//!
//! Creating namespaces needs root (or CAP_SYS_ADMIN), util-linux's `unshare` and `nsenter`
//! and iproute2's `ip` (installed with apt-get if missing); where that fails the test fails
//! saying so, it never passes without having run.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use handarm_runtime::monotonic_ns;
use handarm_system_tests::{Scratch, apt_get_install, bin_dir};

/// Host B's CLOCK_MONOTONIC offset from host A's, s.
pub(crate) const OFFSET_S: u64 = 1000;
/// The hosts' addresses on their veth pair.
pub(crate) const ADDR: [&str; 2] = ["10.77.0.1", "10.77.0.2"];
/// The bridge's exit code when its peer was lost (`handarm_bridge::EXIT_PEER_LOST`; the
/// system tests start the binary and do not link its crate).
const EXIT_PEER_LOST: i32 = 3;
/// How long a host's namespaces may take to come up.
const UP_TIMEOUT: Duration = Duration::from_secs(10);

/// Fails the test naming what two simulated hosts need, if this machine cannot make them.
fn require_namespaces() {
    let need = "two_host tests need root (or CAP_SYS_ADMIN) for mount/net/time/pid \
                namespaces, util-linux's `unshare` and `nsenter`, and iproute2's `ip`";
    let probe = Command::new("unshare")
        .args([
            "--mount",
            "--net",
            "--time",
            "--pid",
            "--fork",
            "--mount-proc",
        ])
        .args(["--monotonic", "1", "true"])
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "{need}: `unshare --mount --net --time --pid --fork` failed ({}): {}",
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => panic!("{need}: cannot run `unshare`: {e}"),
    }
    let has_ip = || {
        Command::new("ip")
            .arg("-V")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !has_ip() {
        apt_get_install(&["iproute2"]);
    }
    assert!(
        has_ip(),
        "{need}: `ip` is missing and apt-get could not install iproute2"
    );
    let nsenter = Command::new("nsenter").arg("--version").output();
    assert!(
        nsenter.is_ok_and(|o| o.status.success()),
        "{need}: cannot run `nsenter`"
    );
}

/// The pids of the processes whose parent is `ppid`, from /proc.
fn children_of(ppid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // "pid (comm) state ppid ...": comm may hold spaces, so split after its ')'
        let parent = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if parent == Some(ppid) {
            out.push(pid);
        }
    }
    out
}

/// The one child of `ppid`, waited for.
fn child_of(ppid: u32, what: &str) -> u32 {
    let t0 = Instant::now();
    loop {
        if let [pid] = children_of(ppid)[..] {
            return pid;
        }
        assert!(
            t0.elapsed() < UP_TIMEOUT,
            "no child of {what} ({ppid}) after {UP_TIMEOUT:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

pub(crate) fn kill(pid: u32, signal: i32) {
    // SAFETY: a signal to a process this test started, by pid.
    unsafe { libc::kill(pid as i32, signal) };
}

/// One simulated host: the `unshare` process and the first process in its namespaces.
pub(crate) struct SimHost {
    name: &'static str,
    unshare: Option<Child>,
    /// the namespaces' first process, as seen from outside
    pub(crate) init: u32,
}

impl SimHost {
    /// Makes the namespaces of host `name` with CLOCK_MONOTONIC `offset_s` ahead.
    fn new(name: &'static str, offset_s: u64, dir: &Path) -> Self {
        let up = dir.join(format!("{name}.up"));
        let script = format!(
            "set -e; mount -t tmpfs -o mode=1777 tmpfs /dev/shm; mkdir -p /tmp/iceoryx2; \
             mount -t tmpfs -o mode=1777 tmpfs /tmp/iceoryx2; ip link set lo up; \
             touch {up}; exec sleep infinity",
            up = up.display()
        );
        let log = dir.join(format!("{name}.unshare.log"));
        let mut unshare = Command::new("unshare")
            .args([
                "--mount",
                "--net",
                "--time",
                "--pid",
                "--fork",
                "--mount-proc",
            ])
            .args(["--monotonic", &offset_s.to_string(), "sh", "-c", &script])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("run unshare");
        let t0 = Instant::now();
        while !up.is_file() {
            if let Some(st) = unshare.try_wait().unwrap() {
                panic!(
                    "host {name}: its namespaces did not come up ({st}): {}",
                    std::fs::read_to_string(&log).unwrap_or_default()
                );
            }
            assert!(
                t0.elapsed() < UP_TIMEOUT,
                "host {name} not up after {UP_TIMEOUT:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        let init = child_of(unshare.id(), "unshare");
        SimHost {
            name,
            unshare: Some(unshare),
            init,
        }
    }

    /// `nsenter` into every namespace of the host.
    pub(crate) fn nsenter(&self) -> Command {
        let mut c = Command::new("nsenter");
        c.args(["-t", &self.init.to_string(), "-m", "-n", "-T", "-p", "--"]);
        c
    }

    /// Runs `program args` in the host's network namespace to the end; panics on failure.
    fn ip(&self, args: &[&str]) {
        let out = Command::new("nsenter")
            .args(["-t", &self.init.to_string(), "-n", "--", "ip"])
            .args(args)
            .output()
            .expect("run nsenter ip");
        assert!(
            out.status.success(),
            "host {}: ip {args:?}: {}",
            self.name,
            String::from_utf8_lossy(&out.stderr)
        );
    }

    /// Starts `program args` in the host, stdout and stderr into `<dir>/<tag>.out|.err`.
    pub(crate) fn spawn(
        &self,
        dir: &Path,
        tag: &str,
        program: &Path,
        args: &[&str],
    ) -> HostProcess {
        let out = dir.join(format!("{tag}.out"));
        let err = dir.join(format!("{tag}.err"));
        let nsenter = self
            .nsenter()
            .arg(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&out).unwrap())
            .stderr(std::fs::File::create(&err).unwrap())
            .env("RUST_LOG", "info")
            .spawn()
            .expect("run nsenter");
        let pid = child_of(nsenter.id(), "nsenter");
        HostProcess {
            tag: format!("{}:{tag}", self.name),
            nsenter: Some(nsenter),
            pid,
            out,
            err,
        }
    }
}

impl SimHost {
    /// The host goes away at once, as a machine whose power is cut: SIGKILL to the pid
    /// namespace's first process ends every process in it.
    pub(crate) fn vanish(&mut self) {
        if let Some(mut u) = self.unshare.take() {
            kill(self.init, libc::SIGKILL);
            let _ = u.wait();
        }
    }
}

impl Drop for SimHost {
    fn drop(&mut self) {
        self.vanish();
    }
}

/// A process started in a simulated host through `nsenter` (which waits for it and exits
/// with its status, but forwards no signal: signals go to the process itself).
pub(crate) struct HostProcess {
    tag: String,
    nsenter: Option<Child>,
    /// the process, as seen from outside
    pid: u32,
    out: PathBuf,
    err: PathBuf,
}

impl HostProcess {
    pub(crate) fn stdout(&self) -> String {
        std::fs::read_to_string(&self.out).unwrap_or_default()
    }

    pub(crate) fn stderr(&self) -> String {
        std::fs::read_to_string(&self.err).unwrap_or_default()
    }

    pub(crate) fn running(&mut self) -> bool {
        self.nsenter
            .as_mut()
            .is_some_and(|c| c.try_wait().unwrap().is_none())
    }

    pub(crate) fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let c = self.nsenter.as_mut().expect("running");
        let t0 = Instant::now();
        loop {
            if let Some(st) = c.try_wait().unwrap() {
                self.nsenter = None;
                return st;
            }
            assert!(
                t0.elapsed() < timeout,
                "{} did not exit in {timeout:?}: {}",
                self.tag,
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// SIGTERM, then its exit status.
    pub(crate) fn stop(&mut self, timeout: Duration) -> ExitStatus {
        kill(self.pid, libc::SIGTERM);
        self.wait(timeout)
    }

    /// Waits until its stdout or stderr holds `text`; panics naming it after `timeout`.
    pub(crate) fn wait_for(&mut self, text: &str, timeout: Duration) {
        let t0 = Instant::now();
        while !(self.stdout().contains(text) || self.stderr().contains(text)) {
            assert!(
                self.running() && t0.elapsed() < timeout,
                "{}: no {text:?} after {:?}; stderr:\n{}",
                self.tag,
                t0.elapsed(),
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for HostProcess {
    fn drop(&mut self) {
        if let Some(mut c) = self.nsenter.take() {
            kill(self.pid, libc::SIGKILL);
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Two hosts joined by a veth pair: A at [`ADDR`]`[0]`, B (clock +[`OFFSET_S`]) at `[1]`.
pub(crate) struct TwoHosts {
    pub(crate) a: SimHost,
    pub(crate) b: SimHost,
}

impl TwoHosts {
    pub(crate) fn new(dir: &Path) -> Self {
        require_namespaces();
        let a = SimHost::new("a", 0, dir);
        let b = SimHost::new("b", OFFSET_S, dir);
        // one veth pair, its ends created straight in the two network namespaces
        let ends = ["veth-a", "veth-b"];
        let out = Command::new("ip")
            .args([
                "link",
                "add",
                ends[0],
                "netns",
                &a.init.to_string(),
                "type",
                "veth",
            ])
            .args(["peer", "name", ends[1], "netns", &b.init.to_string()])
            .output()
            .expect("run ip link add");
        assert!(
            out.status.success(),
            "ip link add veth: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        for (h, (end, addr)) in [&a, &b].into_iter().zip(ends.iter().zip(ADDR)) {
            h.ip(&["addr", "add", &format!("{addr}/24"), "dev", end]);
            h.ip(&["link", "set", end, "up"]);
        }
        TwoHosts { a, b }
    }

    /// The pids of both hosts' first processes.
    pub(crate) fn inits(&self) -> [u32; 2] {
        [self.a.init, self.b.init]
    }
}

/// One `sample` line of the probe: (number, stamp on the publisher's host, stamp as
/// received, read time on the observer's host).
fn samples(text: &str) -> Vec<[u64; 4]> {
    text.lines()
        .filter_map(|l| l.strip_prefix("sample "))
        .map(|l| {
            let v: Vec<u64> = l.split(' ').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

/// p50, p99, max of `v`, us.
pub(crate) fn percentiles(mut v: Vec<u64>) -> (f64, f64, f64) {
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    (at(0.5), at(0.99), at(1.0))
}

/// The probe's `clock` line.
fn clock_line(text: &str) -> u64 {
    text.lines()
        .find_map(|l| l.strip_prefix("clock "))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no clock line in {text:?}"))
}

/// The two bridges, ready: B listens and imports `topic`, A connects and exports it; both
/// exchange `system/estop` and write their statistics to `<dir>/bridge-<a|b>.json`.
fn start_bridges(
    hosts: &TwoHosts,
    dir: &Path,
    domain: &str,
    topic: &str,
) -> (HostProcess, HostProcess) {
    let bridge = bin_dir().join("bridge");
    let endpoint = format!("tcp/{}:7447", ADDR[1]);
    let estop = handarm_msgs::paths::SYSTEM_ESTOP;
    let stats = |h: &str| dir.join(format!("bridge-{h}.json"));
    let (stats_a, stats_b) = (stats("a"), stats("b"));
    let mut bridge_b = hosts.b.spawn(
        dir,
        "bridge-b",
        &bridge,
        &[
            "--domain",
            domain,
            "--name",
            "bridge-b",
            "--zenoh-listen",
            &endpoint,
            "--import",
            topic,
            "--exchange",
            estop,
            "--stats-file",
            stats_b.to_str().unwrap(),
        ],
    );
    let mut bridge_a = hosts.a.spawn(
        dir,
        "bridge-a",
        &bridge,
        &[
            "--domain",
            domain,
            "--name",
            "bridge-a",
            "--zenoh-connect",
            &endpoint,
            "--export",
            topic,
            "--exchange",
            estop,
            "--stats-file",
            stats_a.to_str().unwrap(),
        ],
    );
    bridge_a.wait_for("bridge ready", Duration::from_secs(30));
    bridge_b.wait_for("bridge ready", Duration::from_secs(30));
    (bridge_a, bridge_b)
}

/// A bridge's `--stats-file`.
fn bridge_stats(dir: &Path, host: &str) -> serde_json::Value {
    let path = dir.join(format!("bridge-{host}.json"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("bridge {host}'s stats {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("bridge {host}'s stats: {e}: {text}"))
}

/// The `estop <seq> <stamp> <source>` lines of the probe: (seq, source).
fn estops(text: &str) -> Vec<(u64, String)> {
    text.lines()
        .filter_map(|l| l.strip_prefix("estop "))
        .map(|l| {
            let v: Vec<&str> = l.split(' ').collect();
            (v[0].parse().unwrap(), v[2].to_owned())
        })
        .collect()
}

#[test]
fn two_host_bridge_carries_a_topic_with_its_age() {
    /// samples published, at RATE_HZ
    const N: u64 = 2000;
    const RATE_HZ: &str = "1000";
    /// what a stamp mapped through the offset estimate may be off beyond the bound the
    /// bridge states (rounding; the namespaces' clocks do not drift apart)
    const MARGIN_NS: u64 = 10_000;
    let s = Scratch::new("two-host");
    let dir = s.dir.clone();
    let probe = PathBuf::from(env!("CARGO_BIN_EXE_two-host-probe"));
    let hosts = TwoHosts::new(&dir);
    let inits = hosts.inits();
    let topic = handarm_msgs::paths::ARM_JOINT_STATE;
    let d = s.domain.as_str();
    let (mut bridge_a, mut bridge_b) = start_bridges(&hosts, &dir, d, topic);
    let timeout_ms = "30000";
    let n = N.to_string();
    let mut seen_b = hosts
        .b
        .spawn(&dir, "observe-b", &probe, &["observe", d, &n, timeout_ms]);
    let mut seen_a = hosts
        .a
        .spawn(&dir, "observe-a", &probe, &["observe", d, &n, timeout_ms]);
    seen_b.wait_for("clock ", Duration::from_secs(10));
    seen_a.wait_for("clock ", Duration::from_secs(10));
    // host B's clock really is OFFSET_S ahead of this one (= host A's)
    let here = monotonic_ns();
    let b_clock = clock_line(&seen_b.stdout());
    let ahead = b_clock as f64 / 1e9 - here as f64 / 1e9;
    assert!(
        (ahead - OFFSET_S as f64).abs() < 15.0,
        "host B's clock is {ahead:.3} s ahead, not {OFFSET_S} s"
    );
    let mut publisher = hosts
        .a
        .spawn(&dir, "publish-a", &probe, &["publish", d, &n, RATE_HZ]);
    assert!(
        publisher.wait(Duration::from_secs(60)).success(),
        "{}",
        publisher.stderr()
    );
    assert!(
        seen_a.wait(Duration::from_secs(40)).success(),
        "{}",
        seen_a.stderr()
    );
    assert!(
        seen_b.wait(Duration::from_secs(40)).success(),
        "{}",
        seen_b.stderr()
    );
    let (on_a, on_b) = (samples(&seen_a.stdout()), samples(&seen_b.stdout()));

    // an estop raised on B crosses to A once, and does not come back to B
    let window_ms = "3000";
    let mut estops_a = hosts
        .a
        .spawn(&dir, "estops-a", &probe, &["estops", d, window_ms]);
    let mut estops_b = hosts
        .b
        .spawn(&dir, "estops-b", &probe, &["estops", d, window_ms]);
    estops_a.wait_for("clock ", Duration::from_secs(10));
    estops_b.wait_for("clock ", Duration::from_secs(10));
    let mut raise = hosts
        .b
        .spawn(&dir, "estop-b", &probe, &["estop", d, "probe-b"]);
    assert!(
        raise.wait(Duration::from_secs(20)).success(),
        "{}",
        raise.stderr()
    );
    for w in [&mut estops_a, &mut estops_b] {
        let st = w.wait(Duration::from_secs(20));
        assert!(st.success(), "{}", w.stderr());
    }
    assert_eq!(
        estops(&estops_b.stdout()),
        [(0, "probe-b".to_owned())],
        "host B: its own estop once, none sent back by the bridges ({})",
        raise.stdout().trim()
    );
    assert_eq!(
        estops(&estops_a.stdout()),
        [(0, "probe-b".to_owned())],
        "host A: B's estop once, published by bridge A ({})",
        raise.stdout().trim()
    );

    // SIGTERM to bridge A: it says bye, and bridge B ends by itself, with success
    let stopped = bridge_a.stop(Duration::from_secs(10));
    assert!(
        stopped.success(),
        "bridge A: {stopped}: {}",
        bridge_a.stderr()
    );
    let ended = bridge_b.wait(Duration::from_secs(5));
    assert!(ended.success(), "bridge B: {ended}: {}", bridge_b.stderr());
    assert!(
        bridge_b.stderr().contains("peer bridge-a ended the run"),
        "{}",
        bridge_b.stderr()
    );
    let carried = |p: &HostProcess| {
        let e = p.stderr();
        let last = e.lines().find(|l| l.starts_with("bridge: exported"));
        last.unwrap_or("(no summary)").to_owned()
    };
    eprintln!("A {}\nB {}", carried(&bridge_a), carried(&bridge_b));
    let (stats_a, stats_b) = (bridge_stats(&dir, "a"), bridge_stats(&dir, "b"));
    assert_eq!(
        (&stats_a["ended"], &stats_a["peer"]),
        (&"stopped".into(), &"bridge-b".into())
    );
    assert_eq!(
        (&stats_b["ended"], &stats_b["peer"]),
        (&"peer_ended".into(), &"bridge-a".into())
    );
    // each bridge's offset estimate (its peer's clock minus its own) is within the bound it
    // states of the truth, +-OFFSET_S
    let offset_ns = OFFSET_S * 1_000_000_000;
    for (st, truth) in [
        (&stats_a, offset_ns as i64),
        (&stats_b, -(offset_ns as i64)),
    ] {
        let hb = &st["heartbeat"];
        let est = hb["offset_ns"].as_i64().expect("an offset estimate");
        let bound = hb["offset_bound_ns"].as_u64().expect("its bound");
        assert!(
            est.abs_diff(truth) <= bound + MARGIN_NS,
            "{}: offset {est} ns, true {truth} ns, stated bound {bound} ns",
            st["bridge"]
        );
        assert!(hb["rtt_us"]["count"].as_u64().unwrap() > 10, "{hb}");
        eprintln!(
            "{}: offset estimate off the true {truth} ns by {} ns, stated bound {bound} ns",
            st["bridge"],
            est - truth
        );
    }
    // the largest bound of an estimate bridge B mapped a stamp with
    let bound_b = stats_b["heartbeat"]["restamp_bound_max_ns"]
        .as_u64()
        .unwrap();
    let import = &stats_b["imports"][0];
    assert_eq!(import["topic"], topic);
    assert_eq!(
        import["before_offset"], 0,
        "B was ready only with an estimate"
    );
    assert_eq!(stats_a["exports"][0]["sent"], N);

    // in order, none lost once the first arrived (the bridges were ready before the
    // publisher started, so the first is the first published or close to it)
    let numbers: Vec<u64> = on_b.iter().map(|x| x[0]).collect();
    let first = *numbers.first().expect("host B saw no sample");
    assert!(first < 10, "host B's first sample is number {first}");
    assert_eq!(
        numbers,
        (first..N).collect::<Vec<_>>(),
        "host B: every sample from the first on, in order"
    );
    let (mut age_b, mut hop, mut error) = (Vec::new(), Vec::new(), Vec::new());
    for w in on_b.windows(2) {
        assert!(w[1][2] > w[0][2], "host B's stamps go forward: {w:?}");
    }
    for &[i, stamp_a, stamp_b, read_b] in &on_b {
        // the stamp is on host B's clock: close to B's now, not 1000 s off
        assert!(
            stamp_b <= read_b,
            "sample {i} stamped {stamp_b}, after B read it at {read_b}"
        );
        age_b.push(read_b - stamp_b);
        // the same sample on one clock: the new stamp is the old one, within the bound of
        // the offset estimate it was mapped with
        let stamp_a_on_b = stamp_a + offset_ns;
        assert!(
            stamp_b.abs_diff(stamp_a_on_b) <= bound_b + MARGIN_NS,
            "sample {i}: B's stamp {stamp_b}, its stamp on A {stamp_a} (+{OFFSET_S} s) \
             {stamp_a_on_b}: off by more than the bound {bound_b} ns"
        );
        error.push(stamp_b.abs_diff(stamp_a_on_b));
        hop.push(read_b - stamp_a_on_b);
    }
    let (age50, age99, age_max) = percentiles(age_b.clone());
    assert!(
        age99 < 20_000.0 && age_max < 500_000.0,
        "ages on host B's clock: p50 {age50} us, p99 {age99} us, max {age_max} us"
    );
    let local: Vec<u64> = on_a
        .iter()
        .map(|&[_, stamp, _, read]| read - stamp)
        .collect();
    assert!(
        local.len() as u64 > N / 2,
        "host A's observer saw {} samples",
        local.len()
    );
    let (h50, h99, hmax) = percentiles(hop);
    let (e50, e99, emax) = percentiles(error);
    let us = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let (rtt_a, rtt_b) = (
        &stats_a["heartbeat"]["rtt_us"],
        &stats_b["heartbeat"]["rtt_us"],
    );
    let (bridge_hop, bridge_local) = (&import["hop_us"], &stats_a["exports"][0]["local_age_us"]);
    let (l50, l99, lmax) = percentiles(local);
    eprintln!(
        "two hosts, {} samples of {topic} at {RATE_HZ} Hz (host B {OFFSET_S} s ahead):\n  \
         cross-host hop, publisher on A to observer on B: p50 {h50:.0} us, p99 {h99:.0} us, \
         max {hmax:.0} us\n  \
         |B's stamp - A's stamp mapped with the true offset|: p50 {e50:.1} us, \
         p99 {e99:.1} us, max {emax:.1} us (bound stated by bridge B: {bound_b} ns)\n  \
         heartbeat round trip: A p50 {:.0} us, p99 {:.0} us; B p50 {:.0} us, p99 {:.0} us\n  \
         bridge B's cross-host hop (arrival - mapped stamp): p50 {:.0} us, p99 {:.0} us, \
         max {:.0} us; bridge A's local age at send: p50 {:.0} us, p99 {:.0} us\n  \
         local hop on A, publisher to observer: p50 {l50:.0} us, p99 {l99:.0} us, \
         max {lmax:.0} us\n  \
         age on B's clock when read (B's now - B's stamp): p50 {age50:.0} us, \
         p99 {age99:.0} us, max {age_max:.0} us",
        on_b.len(),
        us(rtt_a, "p50_us"),
        us(rtt_a, "p99_us"),
        us(rtt_b, "p50_us"),
        us(rtt_b, "p99_us"),
        us(bridge_hop, "p50_us"),
        us(bridge_hop, "p99_us"),
        us(bridge_hop, "max_us"),
        us(bridge_local, "p50_us"),
        us(bridge_local, "p99_us"),
    );

    assert!(
        bridge_a.stderr().contains(&format!(
            "exported {N} (0 lost by the taps, 1 of its own not sent back)"
        )),
        "{}",
        bridge_a.stderr()
    );
    assert!(
        bridge_b.stderr().contains(&format!(
            "imported {N} (0 sent before the first received, 0 lost"
        )),
        "{}",
        bridge_b.stderr()
    );
    drop(hosts);
    // nothing left: no process of either host, no veth end, no file in this /dev/shm
    std::thread::sleep(Duration::from_millis(50));
    for pid in inits {
        assert!(
            !Path::new(&format!("/proc/{pid}")).exists(),
            "host process {pid} still there"
        );
    }
    let links = Command::new("ip").args(["-o", "link"]).output().unwrap();
    let links = String::from_utf8_lossy(&links.stdout);
    assert!(
        !links.contains("veth-a") && !links.contains("veth-b"),
        "{links}"
    );
    s.assert_no_shm_leftovers();
}

#[test]
fn two_host_a_killed_bridge_makes_its_peer_exit_naming_it() {
    let s = Scratch::new("two-host-kill");
    let dir = s.dir.clone();
    let hosts = TwoHosts::new(&dir);
    let topic = handarm_msgs::paths::ARM_JOINT_STATE;
    let (mut bridge_a, mut bridge_b) = start_bridges(&hosts, &dir, &s.domain, topic);
    // both have heard each other: B was ready with an offset estimate, and A's heartbeats
    // come back
    bridge_a.wait_for("peer bridge bridge-b heard", Duration::from_secs(10));
    bridge_b.wait_for("peer bridge bridge-a heard", Duration::from_secs(10));
    kill(bridge_b.pid, libc::SIGKILL);
    let killed = Instant::now();
    let st = bridge_a.wait(Duration::from_secs(5));
    let took = killed.elapsed();
    assert_eq!(
        st.code(),
        Some(EXIT_PEER_LOST),
        "bridge A: {st}: {}",
        bridge_a.stderr()
    );
    assert!(
        took < Duration::from_millis(2000),
        "bridge A took {took:?} to notice"
    );
    let err = bridge_a.stderr();
    assert!(err.contains("bridge: peer bridge-b lost: "), "{err}");
    let stats = bridge_stats(&dir, "a");
    assert_eq!(
        (&stats["ended"], &stats["peer"]),
        (&"peer_lost".into(), &"bridge-b".into())
    );
    eprintln!("bridge A noticed the SIGKILL of bridge B after {took:?}");
    let _ = bridge_b.wait(Duration::from_secs(5));
}
