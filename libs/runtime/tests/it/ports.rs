//! In-process checks of the ports, pick rules and watchdog (publisher and subscriber in one
//! process; the process tests are in `processes.rs`).

use crate::common::{domain_files, unique_domain};
use handarm_msgs::codes::SafeReason;
use handarm_msgs::{ArmJointState, Header};
use handarm_runtime::*;

fn lockstep(t_ns: u64) -> Tick {
    Tick {
        k: 0,
        t_ns,
        dt_ns: 1,
        mode: ClockMode::Lockstep,
    }
}

fn js(v: f64) -> ArmJointState {
    ArmJointState {
        header: Header::default(),
        q: [v; 6],
        q_dot: [0.0; 6],
    }
}

#[test]
fn newest_sample_wins_and_publisher_never_blocks() {
    let d = unique_domain("newest");
    let rt = Runtime::new(&d, "p").unwrap();
    let s = rt.names().custom("x");
    let mut sub = rt
        .subscriber::<ArmJointState>(&s, InputKind::Sensor)
        .unwrap();
    let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
    // far more samples than the buffer holds: never blocks, the newest arrives
    for i in 0..100 {
        assert_eq!(publ.publish(i, js(i as f64)).unwrap(), 1);
    }
    let got = *sub.latest().unwrap().unwrap();
    assert_eq!(got.q[0], 99.0);
    assert_eq!(
        got.header,
        Header {
            seq: 99,
            stamp_ns: 99
        }
    );
    assert!(sub.received() <= SUBSCRIBER_BUFFER as u64);
    // nothing new: the last sample stays
    assert_eq!(sub.latest().unwrap().unwrap().q[0], 99.0);
    assert!(
        !domain_files(&d).is_empty(),
        "domain files carry the prefix"
    );
    drop((sub, publ, rt));
    assert_eq!(
        domain_files(&d),
        Vec::<String>::new(),
        "orderly drop leaves no file"
    );
}

#[test]
fn late_subscriber_gets_the_last_value() {
    let d = unique_domain("history");
    let rt = Runtime::new(&d, "p").unwrap();
    let s = rt.names().custom("goal");
    let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
    publ.publish(5, js(1.0)).unwrap();
    publ.publish(6, js(2.0)).unwrap();
    let mut sub = rt.subscriber::<ArmJointState>(&s, InputKind::Peer).unwrap();
    // history is delivered when the publisher next updates its connections
    publ.publish(7, js(3.0)).unwrap();
    let mut seen = Vec::new();
    while let Some(v) = sub.latest().unwrap().copied() {
        if seen.last() == Some(&v.q[0]) {
            break;
        }
        seen.push(v.q[0]);
    }
    assert_eq!(seen.last(), Some(&3.0));
}

#[test]
fn lockstep_pick_rules() {
    let d = unique_domain("rules");
    let rt = Runtime::new(&d, "p").unwrap();
    let s = rt.names().custom("r");
    let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
    let mut peer = rt.subscriber::<ArmJointState>(&s, InputKind::Peer).unwrap();
    let mut sensor = rt
        .subscriber::<ArmJointState>(&s, InputKind::Sensor)
        .unwrap();
    publ.publish(10, js(1.0)).unwrap();
    publ.publish(20, js(2.0)).unwrap();
    // at t = 20: the peer rule takes the sample stamped 10, the sensor rule the one at 20
    assert_eq!(peer.read(&lockstep(20)).unwrap().unwrap().q[0], 1.0);
    assert_eq!(sensor.read(&lockstep(20)).unwrap().unwrap().q[0], 2.0);
    // the held-back sample becomes usable at the next tick, without a new sample
    assert_eq!(peer.read(&lockstep(30)).unwrap().unwrap().q[0], 2.0);
    // nothing stamped before t = 5: nothing usable
    let mut fresh = rt.subscriber::<ArmJointState>(&s, InputKind::Peer).unwrap();
    publ.publish(40, js(4.0)).unwrap();
    assert!(fresh.read(&lockstep(5)).unwrap().is_none());
    assert_eq!(fresh.read(&lockstep(41)).unwrap().unwrap().q[0], 4.0);
    // real-time mode ignores stamps
    let rtick = Tick {
        k: 0,
        t_ns: 0,
        dt_ns: 1,
        mode: ClockMode::Realtime,
    };
    publ.publish(50, js(5.0)).unwrap();
    assert_eq!(peer.read(&rtick).unwrap().unwrap().q[0], 5.0);
}

#[test]
fn watchdog_latches_safe_on_stale_nan_range_and_missing() {
    let d = unique_domain("watchdog");
    let rt = Runtime::new(&d, "p").unwrap();
    let s = rt.names().custom("w");
    let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
    let mk = |rt: &Runtime| {
        Input::new(
            rt.subscriber::<ArmJointState>(&s, InputKind::Sensor)
                .unwrap(),
            3,
            100,
        )
    };

    // fresh and valid: passes
    let mut input = mk(&rt);
    let mut h = Health::new();
    publ.publish(1000, js(0.5)).unwrap();
    assert!(input.read(&lockstep(1050), &mut h).unwrap().is_some());
    assert!(!h.is_safe());
    // stale: older than the bound
    assert!(input.read(&lockstep(1101), &mut h).unwrap().is_none());
    assert_eq!(h.safe_reason(), Some((SafeReason::StaleInput, 3)));
    assert_eq!(h.stale_mask(), 1 << 3);

    // NaN
    let mut input = mk(&rt);
    let mut h = Health::new();
    let mut bad = js(0.0);
    bad.q_dot[2] = f64::NAN;
    publ.publish(2000, bad).unwrap();
    assert!(input.read(&lockstep(2000), &mut h).unwrap().is_none());
    assert_eq!(h.safe_reason(), Some((SafeReason::NonFinite, 3)));

    // out of range
    let mut input = mk(&rt).with_range(|m| m.q.iter().all(|q| q.abs() < 3.0));
    let mut h = Health::new();
    publ.publish(3000, js(4.0)).unwrap();
    assert!(input.read(&lockstep(3000), &mut h).unwrap().is_none());
    assert_eq!(h.safe_reason(), Some((SafeReason::OutOfRange, 3)));

    // missing: tolerated for the start-up grace after the first read, then latched
    let other = rt.names().custom("never");
    let sub = rt
        .subscriber::<ArmJointState>(&other, InputKind::Sensor)
        .unwrap();
    let mut input = Input::new(sub, 1, 10).with_startup_grace(100);
    assert_eq!(input.startup_grace_ns(), 100);
    assert_eq!(
        Input::new(
            rt.subscriber::<ArmJointState>(&other, InputKind::Sensor)
                .unwrap(),
            2,
            10
        )
        .startup_grace_ns(),
        10
    );
    let mut h = Health::new();
    assert!(input.read(&lockstep(0), &mut h).unwrap().is_none());
    assert!(input.read(&lockstep(100), &mut h).unwrap().is_none());
    assert!(!h.is_safe());
    assert!(input.read(&lockstep(101), &mut h).unwrap().is_none());
    assert_eq!(h.safe_reason(), Some((SafeReason::MissingInput, 1)));
}

#[test]
fn layout_mismatch_is_refused() {
    // same service name, other payload type: iceoryx2 compares the versioned type names
    let d = unique_domain("mismatch");
    let rt = Runtime::new(&d, "p").unwrap();
    let s = rt.names().custom("m");
    let _p = rt.publisher::<ArmJointState>(&s).unwrap();
    let e = rt
        .subscriber::<handarm_msgs::ArmJointVelRef>(&s, InputKind::Sensor)
        .unwrap_err();
    assert!(matches!(e, RuntimeError::Service { .. }), "{e}");
}

#[test]
fn status_goes_out_at_10_hz_and_reports_stopping() {
    use handarm_msgs::ProcessStatus;
    use handarm_msgs::codes::ProcessState;
    let d = unique_domain("status");
    let mut p = Process::new("status-test", &Args::with_domain(&d)).unwrap();
    let names = p.runtime().names().clone();
    let mut status = p
        .runtime()
        .subscriber::<ProcessStatus>(&names.status("status-test"), InputKind::Sensor)
        .unwrap();
    let mut seen: Vec<ProcessStatus> = Vec::new();
    let mut t0 = None;
    let summary = p
        .run(1000.0, |tick, _| {
            let start = *t0.get_or_insert(tick.t_ns);
            if let Some(s) = status.latest()?
                && seen.last().is_none_or(|l| l.header.seq != s.header.seq)
            {
                seen.push(*s);
            }
            Ok(if tick.t_ns - start >= 350_000_000 {
                Flow::Stop
            } else {
                Flow::Continue
            })
        })
        .unwrap();
    // 0, ~100, ~200, ~300 ms (the status of the last cycle is read by nobody in the loop)
    assert!(
        (3..=4).contains(&seen.len()),
        "{} status samples in 350 ms",
        seen.len()
    );
    assert!(seen.iter().all(|s| s.state == ProcessState::Running.code()));
    assert_eq!(seen[0].process.as_str(), "status-test");
    for w in seen.windows(2) {
        let dt = w[1].header.stamp_ns - w[0].header.stamp_ns;
        assert!(dt >= 100_000_000, "status {dt} ns after the previous one");
    }
    assert!(seen[1].lateness_max_ns >= seen[1].lateness_p99_ns);
    assert!(seen[1].period_p50_ns > 0 && seen[1].compute_max_ns > 0);
    let last = *status.latest().unwrap().unwrap();
    assert_eq!(last.state, ProcessState::Stopping.code());
    assert_eq!(last.cycle_count, summary.cycles);
}
