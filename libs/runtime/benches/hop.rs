//! Benchmark: `cargo bench -p handarm-runtime`.
//!
//! 1. One hop between two processes through the runtime ports vs. a plain iceoryx2 pub/sub
//!    hop, measured in the same run: ping-pong with one `runtime-probe echo` child serving
//!    both paths, one hop = round trip / 2, both sides polling (with `sched_yield`); the two
//!    variants alternate in rounds so that machine load hits both alike. Target: runtime within 1.5x of raw.
//! 2. Wake-up lateness of the real-time executor at 1 kHz vs. a bare `clock_nanosleep`
//!    (TIMER_ABSTIME) loop, alternating in rounds. Target: executor p99 within 1.2x of bare.

use handarm_msgs::{ArmJointState, ServiceNames};
use handarm_runtime::*;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const ROUNDS: usize = 6;
const TRIPS_PER_ROUND: usize = 1000;
/// Lateness rounds: short, many, alternating, so that both loops see the same machine load.
const LATENESS_ROUNDS: usize = 40;
const WAKES_PER_ROUND: usize = 100;

struct Echo(Child);

impl Echo {
    fn start(domain: &str) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_runtime-probe"));
        cmd.args(["echo", "--domain", domain])
            .stdout(Stdio::piped())
            .env("RUST_LOG", "warn");
        let mut child = cmd.spawn().expect("spawn runtime-probe echo");
        let mut line = String::new();
        BufReader::new(child.stdout.as_mut().expect("stdout"))
            .read_line(&mut line)
            .expect("READY");
        assert_eq!(line.trim(), "READY");
        Self(child)
    }
}

impl Drop for Echo {
    fn drop(&mut self) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

fn summary(v: &mut [u64]) -> Summary {
    let mut w = Window::new(v.len());
    for &x in v.iter() {
        w.record(x);
    }
    w.summary()
}

fn fmt(s: &Summary) -> String {
    format!(
        "p50 {:>7} ns  p99 {:>7} ns  max {:>8} ns  (n = {})",
        s.p50, s.p99, s.max, s.count
    )
}

/// One-way hop times of `trips` round trips; `send(i)` sends ping i, `recv()` polls a pong
/// index.
fn ping_pong(
    trips: usize,
    mut send: impl FnMut(u64),
    mut recv: impl FnMut() -> Option<u64>,
    out: &mut Vec<u64>,
) {
    for i in 0..trips as u64 {
        let t0 = monotonic_ns();
        send(i);
        let start = Instant::now();
        loop {
            if recv() == Some(i) {
                break;
            }
            if start.elapsed() > Duration::from_secs(1) {
                send(i); // lost (should not happen): ask again
            }
            // SAFETY: plain syscall; the echo process polls the same way, so both paths pay it.
            unsafe { libc::sched_yield() };
        }
        out.push((monotonic_ns() - t0) / 2);
    }
}

fn hop_bench() {
    let domain = format!("bench-hop-{}", std::process::id());
    let rt = Runtime::new(&domain, "bench").expect("runtime");
    let names = ServiceNames::new(&domain).expect("names");

    // runtime ports
    let mut ping = rt
        .publisher::<ArmJointState>(&names.custom("probe/ping"))
        .expect("ping");
    let mut pong = rt
        .subscriber::<ArmJointState>(&names.custom("probe/pong"), InputKind::Sensor)
        .expect("pong");
    // plain iceoryx2 ports, same quality of service
    let raw = |path: &str| {
        rt.node()
            .service_builder(&names.custom(path).as_str().try_into().expect("name"))
            .publish_subscribe::<ArmJointState>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .history_size(HISTORY)
            .open_or_create()
            .expect("raw service")
    };
    let raw_ping = raw("probe/raw_ping")
        .publisher_builder()
        .create()
        .expect("raw ping");
    let raw_pong = raw("probe/raw_pong")
        .subscriber_builder()
        .create()
        .expect("raw pong");

    let _echo = Echo::start(&domain);

    let mut ours = Vec::with_capacity(ROUNDS * TRIPS_PER_ROUND);
    let mut plain = Vec::with_capacity(ROUNDS * TRIPS_PER_ROUND);
    let mut scratch = Vec::with_capacity(TRIPS_PER_ROUND);
    let mut send_ours = |i: u64| {
        let mut s = ArmJointState::default();
        s.q[1] = i as f64;
        // stamps must grow (subscribers keep the newest by stamp); indices restart per round
        ping.publish(monotonic_ns(), s).expect("publish");
    };
    let mut recv_ours = || pong.latest().expect("receive").map(|s| s.q[1] as u64);
    let send_raw = |i: u64| {
        let mut s = ArmJointState::default();
        s.q[1] = i as f64;
        raw_ping.send_copy(s).expect("raw send");
    };
    let recv_raw = || {
        let mut last = None;
        while let Some(s) = raw_pong.receive().expect("raw receive") {
            last = Some(s.payload().q[1] as u64);
        }
        last
    };
    // warm-up (connections, caches), then alternate rounds
    ping_pong(300, &mut send_ours, &mut recv_ours, &mut scratch);
    ping_pong(300, send_raw, recv_raw, &mut scratch);
    for _ in 0..ROUNDS {
        ping_pong(TRIPS_PER_ROUND, &mut send_ours, &mut recv_ours, &mut ours);
        ping_pong(TRIPS_PER_ROUND, send_raw, recv_raw, &mut plain);
    }
    let (o, p) = (summary(&mut ours), summary(&mut plain));
    println!("one hop between two processes (round trip / 2, polling with sched_yield):");
    println!("  runtime ports : {}", fmt(&o));
    println!("  raw iceoryx2  : {}", fmt(&p));
    println!(
        "  ratio runtime/raw: p50 {:.2}x, p99 {:.2}x   (target <= 1.5x)",
        o.p50 as f64 / p.p50 as f64,
        o.p99 as f64 / p.p99 as f64
    );
}

fn lateness_bench() {
    let period = 1_000_000u64;
    let mut exec = Vec::with_capacity(LATENESS_ROUNDS * WAKES_PER_ROUND);
    let mut bare = Vec::with_capacity(LATENESS_ROUNDS * WAKES_PER_ROUND);
    let stop = StopFlag::new();
    // Timer slack: the executor asks for 1 ns on its thread; give the bare loop the same.
    // SAFETY: plain prctl on the calling thread.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
    for round in 0..LATENESS_ROUNDS {
        // alternate the order, so that neither loop always runs right after the other
        for bare_now in [round % 2 == 0, round % 2 != 0] {
            if bare_now {
                // the same schedule as the executor: deadlines on one grid, missed ones
                // skipped (else one preemption shows up as a run of late catch-up wakes)
                let start = monotonic_ns();
                let mut n = 1u64;
                for _ in 0..WAKES_PER_ROUND {
                    let deadline = start + n * period;
                    sleep_until_ns(deadline);
                    let wake = monotonic_ns();
                    bare.push(wake.saturating_sub(deadline));
                    n = ((wake - start) / period + 1).max(n + 1);
                }
            } else {
                let mut ex = RealtimeExecutor::new(1000.0, WAKES_PER_ROUND);
                ex.run(&stop, |tick, _| {
                    Ok(if tick.k + 1 >= WAKES_PER_ROUND as u64 {
                        Flow::Stop
                    } else {
                        Flow::Continue
                    })
                })
                .expect("executor");
                let lateness = &ex.stats().lateness;
                assert_eq!(lateness.len(), WAKES_PER_ROUND);
                exec.extend_from_slice(lateness.samples());
            }
        }
    }
    let (e, b) = (summary(&mut exec), summary(&mut bare));
    println!("wake-up lateness at 1 kHz (absolute CLOCK_MONOTONIC deadlines):");
    println!("  real-time executor   : {}", fmt(&e));
    println!("  bare clock_nanosleep : {}", fmt(&b));
    println!(
        "  ratio executor/bare: p50 {:.2}x, p99 {:.2}x   (target p99 <= 1.2x)",
        e.p50 as f64 / b.p50 as f64,
        e.p99 as f64 / b.p99 as f64
    );
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else to parse.
    hop_bench();
    lateness_bench();
}
