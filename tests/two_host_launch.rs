//! The thesis task split across two simulated hosts (docs/DESIGN.md "Across hosts"): the
//! MLC, the arm's LLC and plant-sim on host A ("arm"), the four fingers' LLCs and VLLCs on
//! host B ("hand", its CLOCK_MONOTONIC 1000 s ahead), one launcher per host
//! (`handarm-launch launch/two-host.toml --host NAME`), Zenoh over the hosts' veth pair.
//! The hosts are those of [`super::two_host`].

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use handarm_system_tests::{Scratch, bin_dir, root};
use serde_json::Value;

use super::two_host::{HostProcess, SimHost, TwoHosts};

/// The shipped split launch files: real time, lockstep.
const LAUNCH_FILE: &str = "launch/two-host.toml";
const LOCKSTEP_FILE: &str = "launch/two-host-lockstep.toml";
/// How long one host's part of the real-time task may take.
const RUN_TIMEOUT: Duration = Duration::from_secs(240);

/// llc-finger's freshness bound on `finger/<i>/tip_ref` in the loaded real-time config,
/// plus scheduling slack on a shared machine (the time is the SAFE latch's log line's).
const SAFE_WITHIN: Duration = Duration::from_millis(100 + 200);

/// One host's launcher, started in `host` with its part of [`LAUNCH_FILE`].
fn launch(s: &Scratch, host: &SimHost, name: &str, extra: &[&str]) -> HostProcess {
    launch_file(s, host, name, LAUNCH_FILE, extra)
}

/// One host's launcher, started in `host` with its part of `file`.
fn launch_file(s: &Scratch, host: &SimHost, name: &str, file: &str, extra: &[&str]) -> HostProcess {
    let run_dir = s.dir.join(name);
    let file = root().join(file);
    let mut args = vec![
        file.to_str().unwrap(),
        "--host",
        name,
        "--domain",
        s.domain.as_str(),
        "--run-dir",
        run_dir.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    host.spawn(
        &s.dir,
        &format!("launch-{name}"),
        &bin_dir().join("handarm-launch"),
        &args,
    )
}

/// Both hosts' launchers, unrecorded, started and 8 s into the task: past the controllers'
/// start-up grace, the grasp closing. (host arm's, host hand's)
fn into_the_task(s: &Scratch, hosts: &TwoHosts) -> (HostProcess, HostProcess) {
    let mut arm = launch(s, &hosts.a, "arm", &["--no-record"]);
    let mut hand = launch(s, &hosts.b, "hand", &["--no-record"]);
    arm.wait_for("started ", Duration::from_secs(90));
    hand.wait_for("started ", Duration::from_secs(90));
    std::thread::sleep(Duration::from_secs(8));
    assert!(arm.running() && hand.running(), "a launcher ended early");
    (arm, hand)
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Runs `script` with `sh -c` in every namespace of `host`; its stdout.
fn in_host(host: &SimHost, script: &str) -> String {
    let out = host
        .nsenter()
        .args(["sh", "-c", script])
        .output()
        .expect("run nsenter sh");
    assert!(
        out.status.success(),
        "in host: {script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Fails naming what a host left: a process besides its first one, a file in its
/// `/dev/shm` or `/tmp/iceoryx2`.
fn assert_host_left_nothing(host: &SimHost, name: &str) {
    let procs = in_host(
        host,
        "for p in /proc/[0-9]*; do [ \"${p#/proc/}\" = \"$$\" ] || cat $p/comm 2>/dev/null; done",
    );
    let left: Vec<&str> = procs
        .lines()
        .filter(|c| !matches!(*c, "sleep" | "sh" | "cat"))
        .collect();
    assert!(left.is_empty(), "host {name}: processes left: {left:?}");
    let files = in_host(host, "find /dev/shm /tmp/iceoryx2 -type f");
    assert!(files.trim().is_empty(), "host {name}: files left:\n{files}");
}

/// Unix time of a log line's RFC 3339 timestamp (`2026-12-25T12:34:56.123456Z ...`), ns.
fn log_time_ns(line: &str) -> Option<u64> {
    let ts = line.split_whitespace().next()?.strip_suffix('Z')?;
    let (date, time) = ts.split_once('T')?;
    let d: Vec<i64> = date
        .split('-')
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    let (hms, frac) = time.split_once('.').unwrap_or((time, "0"));
    let t: Vec<i64> = hms
        .split(':')
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    let (&[y, m, day], &[hh, mm, ss]) = (&d[..], &t[..]) else {
        return None;
    };
    // days from the civil date (Howard Hinnant's algorithm)
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    let frac_ns: i64 = format!("{frac:0<9}")[..9].parse().ok()?;
    let secs = days * 86_400 + hh * 3600 + mm * 60 + ss;
    u64::try_from(secs * 1_000_000_000 + frac_ns).ok()
}

/// The first `latched SAFE` line of a process's log: its wall-clock time (ns) and the line.
fn safe_latch(run_dir: &Path, process: &str) -> Option<(u64, String)> {
    let text = std::fs::read_to_string(run_dir.join(format!("{process}.log"))).ok()?;
    let line = text.lines().find(|l| l.contains("latched SAFE"))?;
    Some((log_time_ns(line)?, line.to_owned()))
}

fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// The pid (in its host's pid namespace) of `process` in a launcher's `pids` file.
fn pid_in_host(run_dir: &Path, process: &str) -> u32 {
    let t0 = std::time::Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(run_dir.join("pids"))
            && let Some(pid) = text.lines().find_map(|l| {
                let (n, p) = l.split_once(' ')?;
                (n == process).then(|| p.parse().ok()).flatten()
            })
        {
            return pid;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no pid of {process} in {}",
            run_dir.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A bridge's statistics, one line per topic: the cross-host hop of what it imported (the
/// sender's stamp mapped onto this host's clock, to the arrival) and the local age at send
/// of what it exported (the publisher's stamp to the bridge's tap), p50 / p99 in us.
fn hop_lines(stats: &Value) -> String {
    let q = |v: &Value, k: &str| {
        format!(
            "p50 {:.0} p99 {:.0}",
            v[k]["p50_us"].as_f64().unwrap_or(f64::NAN),
            v[k]["p99_us"].as_f64().unwrap_or(f64::NAN)
        )
    };
    let mut out = String::new();
    for (section, key, what) in [
        ("imports", "hop_us", "cross-host hop"),
        ("exports", "local_age_us", "local age at send"),
    ] {
        for t in stats[section].as_array().into_iter().flatten() {
            if t[key]["count"].as_u64().unwrap_or(0) > 0 {
                out += &format!(
                    "\n    {:<22} {what}: {}",
                    t["topic"].as_str().unwrap_or("?"),
                    q(t, key)
                );
            }
        }
    }
    let hb = &stats["heartbeat"];
    out += &format!(
        "\n    heartbeat round trip: {}; offset {} ns, bound {} ns",
        q(hb, "rtt_us"),
        hb["offset_ns"],
        hb["offset_bound_ns"]
    );
    out
}

#[test]
fn two_host_thesis_task_in_real_time_completes_with_the_fingers_on_the_other_host() {
    let s = Scratch::new("two-host-task");
    let hosts = TwoHosts::new(&s.dir);
    let t0 = std::time::Instant::now();
    let mut arm = launch(&s, &hosts.a, "arm", &[]);
    let mut hand = launch(&s, &hosts.b, "hand", &[]);
    let st_arm = arm.wait(RUN_TIMEOUT);
    let st_hand = hand.wait(Duration::from_secs(60));
    let (arm_dir, hand_dir): (PathBuf, PathBuf) = (s.dir.join("arm"), s.dir.join("hand"));
    assert!(
        st_arm.success() && st_hand.success(),
        "arm: {st_arm}\n{}\nhand: {st_hand}\n{}",
        arm.stderr(),
        hand.stderr()
    );
    // host A judges the task and the truth, as on one host
    let sum = json(&arm_dir.join("summary.json"));
    assert_eq!(sum["result"], "ok", "{sum:#}");
    assert_eq!(sum["task"]["result"], "ok");
    assert_eq!(sum["plant"]["truth"]["result"], "ok");
    let pos = sum["plant"]["final_pos_err_m"].as_f64().unwrap();
    let rot = sum["plant"]["final_rot_err_rad"].as_f64().unwrap();
    assert!(pos < 5e-3, "two hosts: final position error {pos} m");
    assert!(rot < 0.05, "two hosts: final orientation error {rot} rad");
    for t in sum["plant"]["min_tension_t1_t4_n"].as_array().unwrap() {
        assert!(t.as_f64().unwrap() > 0.0, "two hosts: a tendon went slack");
    }
    // host B saw the task end on task/state and leaves the verdicts to host A
    let hand_sum = json(&hand_dir.join("summary.json"));
    assert_eq!(hand_sum["result"], "ok", "{hand_sum:#}");
    assert_eq!(hand_sum["host"]["last_task_phase"], "done");
    assert_eq!(hand_sum["task"]["on_host"], "arm");
    // each launcher saw every process's loop statistics, its own and the other host's
    let loops_arm = json(&arm_dir.join("loops.json"));
    let loops_hand = json(&hand_dir.join("loops.json"));
    for p in [
        "mlc-master",
        "llc-arm",
        "plant-sim",
        "llc-finger-0",
        "vllc-finger-3",
    ] {
        assert!(loops_arm.get(p).is_some(), "host arm has no loops of {p}");
        assert!(loops_hand.get(p).is_some(), "host hand has no loops of {p}");
    }
    // no SAFE latch anywhere in a completed run
    for (dir, procs) in [
        (&arm_dir, vec!["mlc-master", "llc-arm"]),
        (
            &hand_dir,
            vec![
                "llc-finger-0",
                "llc-finger-1",
                "llc-finger-2",
                "llc-finger-3",
                "vllc-finger-0",
                "vllc-finger-1",
                "vllc-finger-2",
                "vllc-finger-3",
            ],
        ),
    ] {
        for p in procs {
            assert!(
                safe_latch(dir, p).is_none(),
                "{p} latched SAFE in a completed run: {:?}",
                safe_latch(dir, p)
            );
        }
    }
    // both hosts recorded what they saw
    for dir in [&arm_dir, &hand_dir] {
        assert!(
            dir.join("run.mcap").is_file(),
            "no run.mcap in {}",
            dir.display()
        );
    }
    let stats_arm = json(&arm_dir.join("bridge-arm.json"));
    let stats_hand = json(&hand_dir.join("bridge-hand.json"));
    eprintln!(
        "two-host thesis task: wall {:.1} s\n  bridge-arm:{}\n  bridge-hand:{}",
        t0.elapsed().as_secs_f64(),
        hop_lines(&stats_arm),
        hop_lines(&stats_hand)
    );
    // nothing lost on the way, each host's clock kept: the offset is host B's 1000 s
    for (st, sign) in [(&stats_arm, 1i64), (&stats_hand, -1)] {
        for t in st["imports"].as_array().unwrap() {
            assert_eq!(t["lost"], 0, "{t}");
        }
        let off = st["heartbeat"]["offset_ns"].as_i64().unwrap() * sign;
        let bound = st["heartbeat"]["offset_bound_ns"].as_i64().unwrap();
        let truth = super::two_host::OFFSET_S as i64 * 1_000_000_000;
        assert!(
            (off - truth).abs() <= bound + 50_000,
            "offset estimate {off} ns, bound {bound} ns, truth {truth} ns"
        );
    }
    for (h, n) in [(&hosts.a, "arm"), (&hosts.b, "hand")] {
        assert_host_left_nothing(h, n);
    }
}

#[test]
fn two_host_killing_the_bridge_latches_safe_on_both_sides_and_both_launchers_name_it() {
    let s = Scratch::new("two-host-kill");
    let hosts = TwoHosts::new(&s.dir);
    let (mut arm, mut hand) = into_the_task(&s, &hosts);
    let (arm_dir, hand_dir) = (s.dir.join("arm"), s.dir.join("hand"));
    let victim = pid_in_host(&arm_dir, "bridge-arm");
    let killed = unix_now_ns();
    in_host(&hosts.a, &format!("kill -KILL {victim}"));
    let st_arm = arm.wait(Duration::from_secs(30));
    let st_hand = hand.wait(Duration::from_secs(30));
    let (err_arm, err_hand) = (arm.stderr(), hand.stderr());
    assert_eq!(st_arm.code(), Some(3), "arm: {st_arm}\n{err_arm}");
    assert_eq!(st_hand.code(), Some(3), "hand: {st_hand}\n{err_hand}");
    assert!(
        err_arm.contains("\"bridge-arm\" died") && err_arm.contains("SIGKILL"),
        "host arm's launcher must name its bridge and how it died:\n{err_arm}"
    );
    assert!(
        err_hand.contains("\"bridge-hand\" died") && err_hand.contains("bridge-arm"),
        "host hand's launcher must name its bridge and the peer it lost:\n{err_hand}"
    );
    // downstream of the lost topics, within their freshness bound
    let mut latches = Vec::new();
    for i in 0..handarm_msgs::FINGERS {
        let p = format!("llc-finger-{i}");
        let (at, line) = safe_latch(&hand_dir, &p)
            .unwrap_or_else(|| panic!("{p} on host hand never latched SAFE"));
        let after = Duration::from_nanos(at.saturating_sub(killed));
        assert!(
            after <= SAFE_WITHIN,
            "{p} latched SAFE {after:?} after the kill (bound {SAFE_WITHIN:?}): {line}"
        );
        // its stale tip_ref, or host hand's estop when its bridge saw the connection close
        // first: either within the bound
        assert!(
            line.contains("StaleInput") || line.contains("Estop"),
            "{p}: {line}"
        );
        latches.push((p, after));
    }
    let (at, line) = safe_latch(&arm_dir, "mlc-master").expect("mlc-master never latched SAFE");
    let after = Duration::from_nanos(at.saturating_sub(killed));
    assert!(
        after <= SAFE_WITHIN,
        "mlc-master latched SAFE {after:?} after the kill (bound {SAFE_WITHIN:?}): {line}"
    );
    latches.push(("mlc-master".into(), after));
    // host arm's own loop got the launcher's estop
    assert!(
        safe_latch(&arm_dir, "llc-arm").is_some(),
        "llc-arm on host arm never latched SAFE"
    );
    eprintln!("SAFE latches after the bridge's kill: {latches:?}");
    for (h, n) in [(&hosts.a, "arm"), (&hosts.b, "hand")] {
        assert_host_left_nothing(h, n);
    }
}

#[test]
fn two_host_lockstep_gives_the_one_host_runs_task_and_plant_summary() {
    // the one-host run, outside the simulated hosts
    let one = Scratch::new("two-host-ls-one");
    let run = one.launch("launch/sim-lockstep.toml", &["--quiet", "--no-record"]);
    run.assert_success();
    let s = Scratch::new("two-host-ls");
    let hosts = TwoHosts::new(&s.dir);
    let t0 = std::time::Instant::now();
    // unrecorded like the one-host run, so that the two wall times compare
    let mut arm = launch_file(&s, &hosts.a, "arm", LOCKSTEP_FILE, &["--no-record"]);
    let mut hand = launch_file(&s, &hosts.b, "hand", LOCKSTEP_FILE, &["--no-record"]);
    let st_arm = arm.wait(RUN_TIMEOUT);
    let wall = t0.elapsed();
    let st_hand = hand.wait(Duration::from_secs(60));
    assert!(
        st_arm.success() && st_hand.success(),
        "arm: {st_arm}\n{}\nhand: {st_hand}\n{}",
        arm.stderr(),
        hand.stderr()
    );
    let two = json(&s.dir.join("arm").join("summary.json"));
    for key in ["task", "plant"] {
        assert!(
            two[key] == run.summary[key],
            "two hosts' {key} section differs from one host's:\n{:#}\n---\n{:#}",
            two[key],
            run.summary[key]
        );
    }
    let hand_sum = json(&s.dir.join("hand").join("summary.json"));
    assert_eq!(hand_sum["result"], "ok", "{hand_sum:#}");
    let sim = two["plant"]["sim_time_s"].as_f64().unwrap();
    eprintln!(
        "lockstep, unrecorded: one host {sim:.2} s simulated in {:.2} s wall (real-time factor \
         {:.2}x); two hosts in {:.2} s wall (real-time factor {:.2}x), launchers included",
        run.wall.as_secs_f64(),
        sim / run.wall.as_secs_f64(),
        wall.as_secs_f64(),
        sim / wall.as_secs_f64()
    );
    let q = |v: &Value, k: &str| v["tick_us"][k].as_f64().unwrap_or(f64::NAN);
    for name in ["arm", "hand"] {
        let st = json(&s.dir.join(name).join(format!("bridge-{name}.json")));
        eprintln!(
            "  bridge-{name} ({}): {} ticks, {} p50 {:.0} us, p99 {:.0} us",
            st["role"].as_str().unwrap_or("?"),
            st["ticks"],
            if name == "arm" {
                "tick round trip"
            } else {
                "tick on the board"
            },
            q(&st, "p50_us"),
            q(&st, "p99_us")
        );
        assert!(st["ticks"].as_u64().unwrap() > 1000, "{st}");
    }
    for (h, n) in [(&hosts.a, "arm"), (&hosts.b, "hand")] {
        assert_host_left_nothing(h, n);
    }
    one.assert_no_shm_leftovers();
}

#[test]
fn two_host_a_controller_dying_on_one_host_raises_estop_on_the_other() {
    let s = Scratch::new("two-host-estop");
    let hosts = TwoHosts::new(&s.dir);
    let (mut arm, mut hand) = into_the_task(&s, &hosts);
    let (arm_dir, hand_dir) = (s.dir.join("arm"), s.dir.join("hand"));
    let victim = pid_in_host(&hand_dir, "llc-finger-1");
    let killed = unix_now_ns();
    in_host(&hosts.b, &format!("kill -KILL {victim}"));
    let st_hand = hand.wait(Duration::from_secs(30));
    let st_arm = arm.wait(Duration::from_secs(30));
    let (err_arm, err_hand) = (arm.stderr(), hand.stderr());
    assert_eq!(st_hand.code(), Some(3), "hand: {st_hand}\n{err_hand}");
    assert!(
        err_hand.contains("\"llc-finger-1\" died") && err_hand.contains("SIGKILL"),
        "{err_hand}"
    );
    // host hand's estop crossed: llc-arm on host arm, which reads nothing from host hand,
    // latched SAFE for it
    let (at, line) = safe_latch(&arm_dir, "llc-arm").expect("llc-arm never latched SAFE");
    assert!(line.contains("Estop"), "llc-arm: {line}");
    let after = Duration::from_nanos(at.saturating_sub(killed));
    assert!(
        after <= Duration::from_secs(1),
        "llc-arm latched SAFE {after:?} after the kill on the other host: {line}"
    );
    // host arm's run failed: the task did not complete
    assert_ne!(st_arm.code(), Some(0), "arm: {st_arm}\n{err_arm}");
    for (h, n) in [(&hosts.a, "arm"), (&hosts.b, "hand")] {
        assert_host_left_nothing(h, n);
    }
}

#[test]
fn two_host_a_host_vanishing_leaves_the_other_safe_and_its_launcher_naming_the_peer() {
    let s = Scratch::new("two-host-gone");
    let mut hosts = TwoHosts::new(&s.dir);
    let (mut arm, hand) = into_the_task(&s, &hosts);
    let arm_dir = s.dir.join("arm");
    // the hand's machine goes: every process of host hand at once
    let killed = unix_now_ns();
    hosts.b.vanish();
    let st_arm = arm.wait(Duration::from_secs(30));
    let err_arm = arm.stderr();
    // mlc-master's stale inputs or the bridge's lost peer end the run first, whichever
    // comes first; the launcher names the lost host either way
    assert!(
        matches!(st_arm.code(), Some(1 | 3)),
        "arm: {st_arm}\n{err_arm}"
    );
    assert!(
        err_arm.contains("host \"hand\" was lost: bridge-arm: peer bridge-hand lost: "),
        "host arm's launcher must name the host it lost:\n{err_arm}"
    );
    let sum = json(&arm_dir.join("summary.json"));
    assert!(sum["host"]["peer_lost"].is_string(), "{sum:#}");
    let (at, line) = safe_latch(&arm_dir, "mlc-master").expect("mlc-master never latched SAFE");
    let after = Duration::from_nanos(at.saturating_sub(killed));
    assert!(
        after <= SAFE_WITHIN,
        "mlc-master latched SAFE {after:?} after host hand went (bound {SAFE_WITHIN:?}): {line}"
    );
    drop(hand);
    assert_host_left_nothing(&hosts.a, "arm");
}
