//! `two-host-probe`: the smallest publisher and observer for the two-host tests
//! (tests/two_host.rs), one process each, inside a simulated host's namespaces.
//!
//! - `two-host-probe publish DOMAIN COUNT RATE_HZ`: publishes `arm/joint_state` COUNT times
//!   at RATE_HZ on absolute deadlines, each sample stamped now (this host's
//!   CLOCK_MONOTONIC) and carrying its number in `q[0]` and its stamp in `q[1]` (an f64
//!   holds ns exactly up to 2^53, 104 days), so an observer on another host still knows
//!   the original stamp after a bridge rewrote the header's.
//! - `two-host-probe observe DOMAIN COUNT TIMEOUT_MS`: taps `arm/joint_state`, prints
//!   `clock <now>` once the tap is open, then one line `sample <number> <q[1]> <stamp>
//!   <read>` per sample (read = this host's CLOCK_MONOTONIC when the tap handed it over),
//!   until the sample numbered COUNT-1 or the timeout, polling every 50 us.
//! - `two-host-probe estop DOMAIN SOURCE`: raises `system/estop` once (cause 1, operator,
//!   source SOURCE) 200 ms after its publisher opened, prints `delivered <subscribers>`,
//!   and stays 1 s longer so that every subscriber takes the sample.
//! - `two-host-probe estops DOMAIN DURATION_MS`: taps `system/estop`, prints `clock <now>`
//!   once the tap is open, then for DURATION_MS one line `estop <seq> <stamp> <source>` per
//!   sample.

use std::io::Write;
use std::time::{Duration, Instant};

use handarm_msgs::{ArmJointState, EStop, FixedName, ServiceNames};
use handarm_runtime::{Runtime, monotonic_ns, sleep_until_ns};

fn arg<T: std::str::FromStr>(args: &[String], i: usize, what: &str) -> T {
    args.get(i)
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("two-host-probe: argument {i} ({what}) missing or bad: {args:?}"))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode: String = arg(&args, 1, "publish|observe");
    let domain: String = arg(&args, 2, "domain");
    let names = ServiceNames::new(&domain).expect("a valid domain");
    let service = names.arm_joint_state();
    let rt = Runtime::guest(&domain, &format!("probe-{mode}")).expect("join the domain");
    let mut out = std::io::stdout().lock();
    match mode.as_str() {
        "estop" => {
            let source: String = arg(&args, 3, "source");
            let mut p = rt
                .publisher::<EStop>(&names.system_estop())
                .expect("a publisher");
            std::thread::sleep(Duration::from_millis(200));
            let e = EStop {
                source: FixedName::new(&source),
                cause: 1,
                ..EStop::default()
            };
            let n = p.publish(monotonic_ns(), e).expect("publish");
            writeln!(out, "delivered {n}").unwrap();
            out.flush().unwrap();
            std::thread::sleep(Duration::from_secs(1));
            return;
        }
        "estops" => {
            let duration = Duration::from_millis(arg(&args, 3, "duration ms"));
            let mut tap = rt.tap::<EStop>(&names.system_estop()).expect("a tap");
            writeln!(out, "clock {}", monotonic_ns()).unwrap();
            out.flush().unwrap();
            let t0 = Instant::now();
            while t0.elapsed() < duration {
                tap.drain(|e| {
                    writeln!(
                        out,
                        "estop {} {} {}",
                        e.header.seq,
                        e.header.stamp_ns,
                        e.source.as_str()
                    )
                    .unwrap();
                })
                .expect("drain");
                std::thread::sleep(Duration::from_millis(1));
            }
            return;
        }
        _ => {}
    }
    let count: u64 = arg(&args, 3, "count");
    match mode.as_str() {
        "publish" => {
            let rate: f64 = arg(&args, 4, "rate Hz");
            let period = (1e9 / rate).round() as u64;
            let mut p = rt
                .publisher::<ArmJointState>(&service)
                .expect("a publisher");
            let start = monotonic_ns();
            for i in 0..count {
                sleep_until_ns(start + i * period);
                let stamp = monotonic_ns();
                let mut s = ArmJointState::default();
                s.q[0] = i as f64;
                s.q[1] = stamp as f64;
                p.publish(stamp, s).expect("publish");
            }
            writeln!(out, "published {count}").unwrap();
        }
        "observe" => {
            let timeout = Duration::from_millis(arg(&args, 4, "timeout ms"));
            let mut tap = rt.tap::<ArmJointState>(&service).expect("a tap");
            writeln!(out, "clock {}", monotonic_ns()).unwrap();
            out.flush().unwrap();
            let t0 = Instant::now();
            let mut lines = Vec::with_capacity(count as usize);
            let mut last = false;
            while !last && t0.elapsed() < timeout {
                tap.drain(|s| {
                    let read = monotonic_ns();
                    let n = s.q[0] as u64;
                    last |= n + 1 >= count;
                    lines.push((n, s.q[1] as u64, s.header.stamp_ns, read));
                })
                .expect("drain");
                std::thread::sleep(Duration::from_micros(50));
            }
            for (n, orig, stamp, read) in lines {
                writeln!(out, "sample {n} {orig} {stamp} {read}").unwrap();
            }
        }
        other => panic!("two-host-probe: mode {other:?}: publish, observe, estop or estops"),
    }
}
