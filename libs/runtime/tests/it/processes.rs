//! Process tests: real `runtime-probe` processes talking through the runtime.
//!
//! Every test uses its own domain, so nextest's parallel tests never share services; every
//! child is killed when its guard drops, so a failing test leaves nothing running.

use crate::common::{ChildGuard, Domain, domain_files};
use handarm_msgs::ProcessStatus;
use handarm_msgs::codes::{ProcessState, SafeReason};
use handarm_runtime::{InputKind, Runtime, monotonic_ns};
use std::time::{Duration, Instant};

const T: Duration = Duration::from_secs(10);

fn parse_sample(line: &str) -> (u64, u64, f64, f64) {
    let f: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(f[0], "SAMPLE", "{line}");
    (
        f[1].parse().unwrap(),
        f[2].parse().unwrap(),
        f[3].parse().unwrap(),
        f[4].parse().unwrap(),
    )
}

#[test]
fn samples_flow_between_processes_in_realtime() {
    let d = Domain::new("rtflow");
    let sub = ChildGuard::probe(
        "sub",
        &["sub", "--domain", &d, "--rate", "1000", "--count", "50"],
    );
    sub.wait_for("READY", T);
    // --rt: SCHED_FIFO, mlockall, affinity where granted; warnings (not failure) where refused
    let _publ = ChildGuard::probe(
        "pub",
        &[
            "pub", "--domain", &d, "--rate", "500", "--marker", "7", "--rt", "--cpu", "0",
        ],
    );
    let mut seqs = Vec::new();
    for _ in 0..50 {
        let (seq, stamp, marker, idx) = parse_sample(&sub.wait_for("SAMPLE", T));
        assert_eq!(marker, 7.0);
        assert_eq!(idx, seq as f64, "q[1] carries the publisher's index");
        assert!(
            stamp > 0 && stamp <= monotonic_ns(),
            "stamps are CLOCK_MONOTONIC"
        );
        seqs.push(seq);
    }
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "sequence numbers increase: {seqs:?}"
    );
}

/// Runs master + planner + follower in lockstep and returns the master's TICK lines.
fn lockstep_run(d: &str, ticks: u64) -> Vec<String> {
    let common = [
        "--domain",
        d,
        "--clock",
        "lockstep",
        "--tick-rate",
        "1000",
        "--lockstep-timeout-ms",
        "3000",
    ];
    let ticks = ticks.to_string();
    let mut master_args = vec![
        "master",
        "--ticks",
        &ticks,
        "--participants",
        "planner,follower",
    ];
    master_args.extend(common);
    let mut master = ChildGuard::probe("master", &master_args);
    let mut planner_args = vec!["planner", "--rate", "500"];
    planner_args.extend(common);
    let mut follower_args = vec!["follower", "--rate", "250"];
    follower_args.extend(common);
    let mut planner = ChildGuard::probe("planner", &planner_args);
    let mut follower = ChildGuard::probe("follower", &follower_args);
    master.wait_for("READY", T);
    let st = master.wait(T);
    assert!(st.success(), "master failed: {st}");
    let lines: Vec<String> = master
        .rest(Duration::from_secs(1))
        .into_iter()
        .filter(|l| l.starts_with("TICK"))
        .collect();
    planner.term();
    follower.term();
    assert!(planner.wait(T).success());
    assert!(follower.wait(T).success());
    lines
}

#[test]
fn samples_flow_in_lockstep_and_follow_the_rules() {
    let d = Domain::new("lsflow");
    let lines = lockstep_run(&d, 200);
    assert_eq!(lines.len(), 200);
    for l in &lines {
        let f: Vec<&str> = l.split_whitespace().collect();
        let k: u64 = f[1].parse().unwrap();
        let stamp: u64 = f[3].parse().unwrap();
        let seq: i64 = f[4].parse().unwrap();
        // the follower runs every 4 ticks (250 Hz of a 1 kHz tick): after tick k the master
        // uses the command stamped at the last multiple of 4 at or before t_k
        assert_eq!(stamp, (k / 4) * 4 * 1_000_000, "{l}");
        assert_eq!(seq, (k / 4) as i64, "{l}");
    }
    // the state moved: commands were applied
    assert_ne!(
        lines[0].split_whitespace().nth(2),
        lines[199].split_whitespace().nth(2)
    );
    assert_eq!(
        domain_files(&d),
        Vec::<String>::new(),
        "a finished lockstep run leaves no file"
    );
}

#[test]
fn two_lockstep_runs_are_identical() {
    let (da, db) = (Domain::new("det-a"), Domain::new("det-b"));
    let a = lockstep_run(&da, 300);
    let b = lockstep_run(&db, 300);
    assert_eq!(a.len(), 300);
    assert_eq!(a, b);
}

#[test]
fn lockstep_ack_timeout_is_a_fault_naming_the_participant() {
    let d = Domain::new("acktimeout");
    let common = [
        "--domain",
        &*d,
        "--clock",
        "lockstep",
        "--tick-rate",
        "1000",
        "--lockstep-timeout-ms",
        "500",
    ];
    let mut margs = vec!["master", "--ticks", "100000", "--participants", "follower"];
    margs.extend(common);
    let mut master = ChildGuard::probe("master", &margs);
    let mut fargs = vec!["follower", "--rate", "250"];
    fargs.extend(common);
    let mut follower = ChildGuard::probe("follower", &fargs);
    master.wait_for("TICK", T);
    follower.kill9();
    let started = Instant::now();
    let fault = master.wait_for("FAULT", T);
    assert!(
        fault.contains("[\"follower\"]") && fault.contains("did not ack"),
        "{fault}"
    );
    let st = master.wait(T);
    assert!(
        !st.success(),
        "the master must fail when a participant stops acking"
    );
    assert!(
        started.elapsed() < Duration::from_secs(3),
        "timeout of 0.5 s, took {:?}",
        started.elapsed()
    );
}

#[test]
fn killing_the_publisher_latches_safe_within_the_freshness_bound() {
    let d = Domain::new("watchdog");
    let max_age_ms = 30u64;
    let age = max_age_ms.to_string();
    let sub = ChildGuard::probe(
        "sub",
        &[
            "sub",
            "--domain",
            &d,
            "--rate",
            "1000",
            "--max-age-ms",
            &age,
        ],
    );
    sub.wait_for("READY", T);
    let mut publ = ChildGuard::probe("pub", &["pub", "--domain", &d, "--rate", "1000"]);
    for _ in 0..20 {
        sub.wait_for("SAMPLE", T);
    }
    // watch the subscriber's status from here
    let rt = Runtime::new(&d, "test-observer").unwrap();
    let mut status = rt
        .subscriber::<ProcessStatus>(&rt.names().status("probe-sub"), InputKind::Sensor)
        .unwrap();
    publ.kill9();
    let killed = monotonic_ns();
    let safe = sub.wait_for("SAFE", T);
    let f: Vec<&str> = safe.split_whitespace().collect();
    assert_eq!(f[1], "StaleInput", "{safe}");
    let latched: u64 = f[3].parse().unwrap();
    let last_stamp: u64 = f[4].parse().unwrap();
    let bound = max_age_ms * 1_000_000;
    assert!(
        latched - last_stamp > bound,
        "latched before the bound: {safe}"
    );
    // one 1 ms cycle after the bound, plus scheduling noise on a loaded machine
    assert!(
        latched - last_stamp <= bound + 15_000_000,
        "latched late: {} ns after the last sample",
        latched - last_stamp
    );
    assert!(
        latched >= killed.saturating_sub(2_000_000),
        "latched before the kill"
    );
    // and the status topic reports it
    let deadline = Instant::now() + T;
    loop {
        if let Some(s) = status.latest().unwrap()
            && s.state == ProcessState::Safe.code()
        {
            assert_eq!(s.safe_reason, SafeReason::StaleInput.code());
            assert_eq!(s.safe_input, 0);
            assert_eq!(s.stale_mask, 1);
            assert!(s.cycle_count > 0 && s.nominal_period_ns == 1_000_000);
            break;
        }
        assert!(Instant::now() < deadline, "status never reported SAFE");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn estop_latches_safe() {
    let d = Domain::new("estop");
    let sub = ChildGuard::probe(
        "sub",
        &[
            "sub",
            "--domain",
            &d,
            "--rate",
            "1000",
            "--max-age-ms",
            "1000",
        ],
    );
    sub.wait_for("READY", T);
    let _publ = ChildGuard::probe("pub", &["pub", "--domain", &d, "--rate", "1000"]);
    sub.wait_for("SAMPLE", T);
    let mut e = ChildGuard::probe("estop", &["estop", "--domain", &d]);
    assert!(e.wait(T).success());
    let safe = sub.wait_for("SAFE", T);
    assert!(safe.starts_with("SAFE Estop "), "{safe}");
}

#[test]
fn kill_9_leaves_nothing_after_the_next_start() {
    let d = Domain::new("kill9");
    let mut hold = ChildGuard::probe("hold", &["hold", "--domain", &d]);
    hold.wait_for("READY", T);
    let before = domain_files(&d);
    assert!(
        before.iter().any(|f| f.starts_with("/dev/shm/")),
        "the run has shared memory: {before:?}"
    );
    hold.kill9();
    assert!(
        !domain_files(&d).is_empty(),
        "kill -9 leaves files behind (else this test tests nothing)"
    );
    // the next start cleans up, and works
    let mut start = ChildGuard::probe("start", &["start", "--domain", &d]);
    let cleaned = start.wait_for("CLEANED", T);
    assert_eq!(cleaned, "CLEANED 1 0");
    assert!(start.wait(T).success());
    assert_eq!(domain_files(&d), Vec::<String>::new());
    // and the same services open again
    let hold2 = ChildGuard::probe("hold2", &["hold", "--domain", &d]);
    hold2.wait_for("READY", T);
    hold2.term();
    let mut hold2 = hold2;
    assert!(hold2.wait(T).success());
    assert_eq!(domain_files(&d), Vec::<String>::new());
}

#[test]
fn two_domains_at_once_do_not_interfere() {
    let (da, db) = (Domain::new("dom-a"), Domain::new("dom-b"));
    let sub_a = ChildGuard::probe(
        "sub-a",
        &["sub", "--domain", &da, "--rate", "1000", "--count", "40"],
    );
    let sub_b = ChildGuard::probe(
        "sub-b",
        &["sub", "--domain", &db, "--rate", "1000", "--count", "40"],
    );
    sub_a.wait_for("READY", T);
    sub_b.wait_for("READY", T);
    let _pa = ChildGuard::probe(
        "pub-a",
        &["pub", "--domain", &da, "--rate", "1000", "--marker", "1"],
    );
    let _pb = ChildGuard::probe(
        "pub-b",
        &["pub", "--domain", &db, "--rate", "1000", "--marker", "2"],
    );
    for _ in 0..40 {
        assert_eq!(parse_sample(&sub_a.wait_for("SAMPLE", T)).2, 1.0);
        assert_eq!(parse_sample(&sub_b.wait_for("SAMPLE", T)).2, 2.0);
    }
    let fa = domain_files(&da);
    assert!(!fa.is_empty());
    assert!(fa.iter().all(|f| !f.contains(&*db)));
}

#[test]
fn the_node_counter_stays_while_another_process_is_in_the_domain() {
    let d = Domain::new("last-out");
    let mut hold = ChildGuard::probe("hold", &["hold", "--domain", &d]);
    hold.wait_for("READY", T);
    // a process that joins and leaves while the child is in the domain is not the last:
    // the domain's node counter (and the lock file) must stay for the child
    let rt = Runtime::new(&d, "visitor").unwrap();
    drop(rt);
    let left = domain_files(&d);
    assert!(
        left.iter().any(|f| f.ends_with("global_mgmt")),
        "the counter was removed under a live process: {left:?}"
    );
    assert!(left.iter().any(|f| f.ends_with("domain-lock")), "{left:?}");
    // the child is the last out: it removes everything
    hold.term();
    assert!(hold.wait(T).success());
    assert_eq!(domain_files(&d), Vec::<String>::new());
}
