//! `runtime-probe`: small roles over the runtime for the process tests and the benchmark.
//!
//! Every role prints machine-readable lines on stdout (`READY`, `SAMPLE ...`, `SAFE ...`,
//! `TICK ...`) and logs on stderr.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use handarm_msgs::codes::EstopCause;
use handarm_msgs::{ArmJointState, ArmJointVelRef};
use handarm_runtime::*;
use std::io::Write;
use std::time::Duration;

#[derive(Parser)]
#[command(about = "Roles over handarm-runtime for process tests")]
struct Cli {
    #[command(subcommand)]
    role: Role,
}

#[derive(Subcommand)]
enum Role {
    /// Publishes ArmJointState on `<domain>/probe/data` (`q[0]` = marker, `q[1]` = index).
    Pub {
        #[command(flatten)]
        rt: Args,
        /// Value of `q[0]` in every sample.
        #[arg(long, default_value_t = 1.0)]
        marker: f64,
        /// Stop after this many samples (0: until a signal).
        #[arg(long, default_value_t = 0)]
        count: u64,
    },
    /// Subscribes to `<domain>/probe/data` through a watchdog; prints `SAMPLE seq stamp q0 q1`
    /// per new sample and `SAFE reason input now_ns last_stamp_ns` when SAFE latches.
    Sub {
        #[command(flatten)]
        rt: Args,
        /// Freshness bound, ms.
        #[arg(long, default_value_t = 50)]
        max_age_ms: u64,
        /// How long a never-seen input is tolerated after the first cycle, ms.
        #[arg(long, default_value_t = 1000)]
        startup_grace_ms: u64,
        /// Stop after this many samples (0: until a signal).
        #[arg(long, default_value_t = 0)]
        count: u64,
        /// Stop once SAFE latched.
        #[arg(long)]
        exit_on_safe: bool,
    },
    /// Lockstep clock master: per tick publishes `probe/sensor`, runs the tick, reads
    /// `probe/cmd`, integrates q += q_dot dt, prints `TICK k q0-bits cmd-stamp cmd-seq`.
    Master {
        #[command(flatten)]
        rt: Args,
        /// Ticks to run.
        #[arg(long, default_value_t = 100)]
        ticks: u64,
        /// Participants to wait for before tick 0 (comma separated).
        #[arg(long, value_delimiter = ',')]
        participants: Vec<String>,
    },
    /// Planner: reads `probe/sensor`, publishes `probe/goal` (q0 = 0.5 sensor q0 + 1e-3 k).
    Planner {
        #[command(flatten)]
        rt: Args,
        /// Process name (and lockstep participant name).
        #[arg(long, default_value = "planner")]
        name: String,
    },
    /// Follower: reads `probe/sensor` and the peer `probe/goal`, publishes `probe/cmd`
    /// (q_dot0 = 20 (goal - q0)).
    Follower {
        #[command(flatten)]
        rt: Args,
        /// Process name (and lockstep participant name).
        #[arg(long, default_value = "follower")]
        name: String,
    },
    /// Opens the domain with a publisher and a subscriber, prints READY, waits for a signal.
    Hold {
        #[command(flatten)]
        rt: Args,
    },
    /// Opens the domain (cleaning up dead nodes), prints `CLEANED removed failed`, exits.
    Start {
        #[command(flatten)]
        rt: Args,
    },
    /// Echoes `probe/ping` to `probe/pong` through the runtime ports and `probe/raw_ping` to
    /// `probe/raw_pong` through plain iceoryx2 ports (the benchmark's baseline), polling both
    /// in one loop.
    Echo {
        #[command(flatten)]
        rt: Args,
    },
    /// Raises `system/estop` once.
    Estop {
        #[command(flatten)]
        rt: Args,
    },
}

fn out(line: std::fmt::Arguments<'_>) {
    let mut o = std::io::stdout().lock();
    let _ = o.write_fmt(line);
    let _ = o.write_all(b"\n");
    let _ = o.flush();
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.role {
        Role::Pub { rt, marker, count } => {
            init_tracing(rt.log_format)?;
            let mut p = Process::new("probe-pub", &rt)?;
            let mut publ = p
                .runtime()
                .publisher::<ArmJointState>(&p.runtime().names().custom("probe/data"))?;
            out(format_args!("READY"));
            let mut i = 0u64;
            p.run(rt.rate_or(1000.0), |tick, _| {
                let mut s = ArmJointState::default();
                s.q[0] = marker;
                s.q[1] = i as f64;
                publ.publish_at(tick, s)?;
                i += 1;
                Ok(if count > 0 && i >= count {
                    Flow::Stop
                } else {
                    Flow::Continue
                })
            })?;
        }
        Role::Sub {
            rt,
            max_age_ms,
            startup_grace_ms,
            count,
            exit_on_safe,
        } => {
            init_tracing(rt.log_format)?;
            let mut p = Process::new("probe-sub", &rt)?;
            let names = p.runtime().names().clone();
            let sub = p
                .runtime()
                .subscriber::<ArmJointState>(&names.custom("probe/data"), InputKind::Peer)?;
            let mut input = Input::new(sub, 0, max_age_ms * 1_000_000)
                .with_startup_grace(startup_grace_ms * 1_000_000);
            out(format_args!("READY"));
            let mut last_seq = None;
            let mut last_stamp = 0;
            let mut n = 0u64;
            let mut reported = false;
            p.run(rt.rate_or(1000.0), |tick, health| {
                if let Some(s) = input.read(tick, health)?
                    && last_seq != Some(s.header.seq)
                {
                    last_seq = Some(s.header.seq);
                    last_stamp = s.header.stamp_ns;
                    n += 1;
                    out(format_args!(
                        "SAMPLE {} {} {} {}",
                        s.header.seq, s.header.stamp_ns, s.q[0], s.q[1]
                    ));
                }
                if let Some((reason, idx)) = health.safe_reason()
                    && !reported
                {
                    reported = true;
                    out(format_args!(
                        "SAFE {reason:?} {idx} {} {last_stamp}",
                        tick.t_ns
                    ));
                    if exit_on_safe {
                        return Ok(Flow::Stop);
                    }
                }
                Ok(if count > 0 && n >= count {
                    Flow::Stop
                } else {
                    Flow::Continue
                })
            })?;
        }
        Role::Master {
            rt,
            ticks,
            participants,
        } => {
            init_tracing(rt.log_format)?;
            let mut process = Process::new("plant-probe", &rt)?;
            let stop = process.stop_flag().clone();
            let runtime = process.runtime().clone();
            let names = runtime.names().clone();
            let mut stats = CycleStats::new(16);
            let mut sensor = runtime.publisher::<ArmJointState>(&names.custom("probe/sensor"))?;
            let mut cmd = runtime
                .subscriber::<ArmJointVelRef>(&names.custom("probe/cmd"), InputKind::Sensor)?;
            let mut master = LockstepMaster::new(&runtime, rt.tick_ns(), rt.lockstep_timeout())?;
            out(format_args!("READY"));
            let expected: Vec<&str> = participants.iter().map(String::as_str).collect();
            master.wait_for(&expected, rt.lockstep_timeout(), &stop)?;
            let mut q0 = 1.0f64;
            while master.tick().k < ticks && !stop.is_set() {
                let tick = master.tick();
                let mut s = ArmJointState::default();
                s.q[0] = q0;
                sensor.publish_at(&tick, s)?;
                if let Err(e) = master.step() {
                    out(format_args!("FAULT {e}"));
                    return Err(e.into());
                }
                let (qd, stamp, seq) = match cmd.read(&tick)? {
                    Some(c) => (c.q_dot_ref[0], c.header.stamp_ns, c.header.seq as i64),
                    None => (0.0, 0, -1),
                };
                q0 += qd * tick.dt_s();
                stats.cycles += 1;
                process.supervise(&tick, &mut stats, tick.dt_ns)?;
                out(format_args!(
                    "TICK {} {:016x} {stamp} {seq}",
                    tick.k,
                    q0.to_bits()
                ));
            }
        }
        Role::Planner { rt, name } => {
            init_tracing(rt.log_format)?;
            let mut p = Process::new(&name, &rt)?;
            let names = p.runtime().names().clone();
            let mut sensor = p
                .runtime()
                .subscriber::<ArmJointState>(&names.custom("probe/sensor"), InputKind::Sensor)?;
            let mut goal = p
                .runtime()
                .publisher::<ArmJointState>(&names.custom("probe/goal"))?;
            out(format_args!("READY"));
            p.run(rt.rate_or(500.0), |tick, _| {
                let q0 = sensor.read(tick)?.map_or(0.0, |s| s.q[0]);
                let mut g = ArmJointState::default();
                g.q[0] = 0.5 * q0 + 1e-3 * tick.k as f64;
                goal.publish_at(tick, g)?;
                Ok(Flow::Continue)
            })?;
        }
        Role::Follower { rt, name } => {
            init_tracing(rt.log_format)?;
            let mut p = Process::new(&name, &rt)?;
            let names = p.runtime().names().clone();
            let mut sensor = p
                .runtime()
                .subscriber::<ArmJointState>(&names.custom("probe/sensor"), InputKind::Sensor)?;
            let mut goal = p
                .runtime()
                .subscriber::<ArmJointState>(&names.custom("probe/goal"), InputKind::Peer)?;
            let mut cmd = p
                .runtime()
                .publisher::<ArmJointVelRef>(&names.custom("probe/cmd"))?;
            out(format_args!("READY"));
            p.run(rt.rate_or(250.0), |tick, _| {
                let q0 = sensor.read(tick)?.map_or(0.0, |s| s.q[0]);
                let g = goal.read(tick)?.map_or(0.0, |s| s.q[0]);
                let mut c = ArmJointVelRef::default();
                c.q_dot_ref[0] = 20.0 * (g - q0);
                cmd.publish_at(tick, c)?;
                Ok(Flow::Continue)
            })?;
        }
        Role::Hold { rt } => {
            let runtime = Runtime::new(&rt.domain, "probe-hold")?;
            let s = runtime.names().custom("probe/data");
            let mut publ = runtime.publisher::<ArmJointState>(&s)?;
            let _sub = runtime.subscriber::<ArmJointState>(&s, InputKind::Sensor)?;
            publ.publish(monotonic_ns(), ArmJointState::default())?;
            let stop = StopFlag::from_signals()?;
            out(format_args!("READY"));
            while !stop.is_set() {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        Role::Start { rt } => {
            let runtime = Runtime::new(&rt.domain, "probe-start")?;
            let c = runtime.cleanup();
            out(format_args!("CLEANED {} {}", c.removed, c.failed));
        }
        Role::Echo { rt } => {
            let runtime = Runtime::new(&rt.domain, "probe-echo")?;
            let stop = StopFlag::from_signals()?;
            let names = runtime.names().clone();
            let raw_service = |path: &str| -> Result<_> {
                let name = names.custom(path);
                runtime
                    .node()
                    .service_builder(
                        &name
                            .as_str()
                            .try_into()
                            .map_err(|e| anyhow::anyhow!("{e:?}"))?,
                    )
                    .publish_subscribe::<ArmJointState>()
                    .enable_safe_overflow(true)
                    .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
                    .history_size(HISTORY)
                    .open_or_create()
                    .map_err(|e| anyhow::anyhow!("{name}: {e:?}"))
            };
            let raw_ping = raw_service("probe/raw_ping")?
                .subscriber_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let raw_pong = raw_service("probe/raw_pong")?
                .publisher_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let mut ping = runtime
                .subscriber::<ArmJointState>(&names.custom("probe/ping"), InputKind::Sensor)?;
            let mut pong = runtime.publisher::<ArmJointState>(&names.custom("probe/pong"))?;
            out(format_args!("READY"));
            let mut last = None;
            let mut raw_first = false;
            while !stop.is_set() {
                // alternate which path is polled first, so that neither waits on the other
                raw_first = !raw_first;
                for raw in [raw_first, !raw_first] {
                    if raw {
                        while let Some(sample) =
                            raw_ping.receive().map_err(|e| anyhow::anyhow!("{e:?}"))?
                        {
                            let v = *sample.payload();
                            drop(sample);
                            raw_pong
                                .send_copy(v)
                                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
                        }
                    } else if let Some(v) = ping.latest()?.copied()
                        && last != Some(v.header.seq)
                    {
                        last = Some(v.header.seq);
                        pong.publish(v.header.stamp_ns, v)?;
                    }
                }
                // SAFETY: plain syscall; lets other processes run on a loaded machine.
                unsafe { libc::sched_yield() };
            }
        }
        Role::Estop { rt } => {
            let mut p = Process::new("probe-estop", &rt)?;
            p.raise_estop(EstopCause::Operator, monotonic_ns())
                .context("raising estop")?;
            // keep the publisher alive briefly so that every subscriber is connected and served
            std::thread::sleep(Duration::from_millis(200));
        }
    }
    Ok(())
}
