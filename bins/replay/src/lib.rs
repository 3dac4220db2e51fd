//! handarm-replay: publishes the topics of a recording (`run.mcap`, docs/DESIGN.md "The run
//! recording") on a domain, so that a controller, a viewer or a tool runs against a recorded
//! run instead of a live one (docs/DESIGN.md "Replay").
//!
//! - [`Recording::load`] reads the file's data channels (CDR, ros2msg schema, the payload's
//!   versioned type in the channel's `type` metadata), checks the `--topics` selection
//!   against them and decodes the selected samples into payloads, in stamp order.
//! - **Real time** (`--clock realtime`, the default): each sample goes out at its recorded
//!   offset from the first one, on absolute CLOCK_MONOTONIC deadlines
//!   ([`sleep_until_ns`]), stamped with its deadline: the stamps are rewritten onto this
//!   host's clock, so that a controller's freshness checks see fresh samples, and their
//!   spacing is the recorded one exactly. The run ends after the last sample.
//! - **Lockstep** (`--clock lockstep`): the replay is the clock master
//!   ([`LockstepMaster`], plant-less), waits for the `--expect`ed participants, and before it
//!   rings tick k publishes every selected sample stamped at or before t_k, in recorded
//!   order, with its recorded stamp. A participant's cycle at t_k therefore sees what it saw
//!   in the recorded run: the sensor rule takes the sample stamped t_k, the peer rule the
//!   newest one before t_k, and both are in its port before the ring. At the recording's end
//!   the clock holds, as plant-sim's does when a task is over, until every participant has
//!   left or a signal arrives.
//! - In both modes a sample's header gets the replay publisher's own sequence number
//!   (contiguous from 0 per topic, as a recording that lost nothing has them); the rest of
//!   the payload is the recorded bytes' value.
//! - The replay does not publish a topic another process already publishes (checked when it
//!   starts, and in lockstep again once the participants have registered): two publishers
//!   of one topic would interleave two histories.
//! - `--capture FILE` records what the processes under replay publish (every catalog topic
//!   the replay does not publish, status and `/sim/clock` aside) into an MCAP file of the
//!   recording's layout ([`capture`]).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use handarm_msgs::paths;
use handarm_runtime::{
    AnyPublisher, Args, ClockMode, CycleStats, LockstepMaster, Process, RtOptions, Runtime,
    RuntimeError, STATS_WINDOW, Tick, apply_rt, monotonic_ns, sleep_until_ns,
};

pub mod capture;
mod error;
pub mod recording;

pub use capture::{Capture, CaptureStats};
pub use error::ReplayError;
pub use recording::{Channel, Recording, Sample};

/// Process name: `status/replay`, the lockstep master's log.
pub const PROCESS_NAME: &str = "replay";
/// Real time: the longest sleep between two looks at the stop flag, the status and the
/// capture taps, ns.
pub const DRAIN_EVERY_NS: u64 = 10_000_000;

/// The `handarm-replay` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "handarm-replay",
    about = "Publishes the topics of a recording (run.mcap) on a domain, with their recorded \
             timing (--clock realtime) or as a plant-less lockstep clock (--clock lockstep)"
)]
pub struct Cli {
    /// The recording (a run.mcap written by the recorder).
    pub recording: PathBuf,
    /// The shared handarm arguments. `--clock` picks the mode; `--rate` is not used (the
    /// recording sets the timing); `--tick-rate` is the lockstep tick only for a recording
    /// without `/sim/clock` (a lockstep recording ticks at its recorded rate).
    #[command(flatten)]
    pub rt: Args,
    /// Topics to publish, as the recording names them (`/arm/joint_state`; the leading slash
    /// may be left out), space- or comma-separated. Default: every data topic of the
    /// recording except `/status/*` and `/sim/clock`.
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Lockstep: names of the participants to wait for before tick 0 (as plant-sim's
    /// `--expect`).
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub expect: Vec<String>,
    /// Lockstep: how long to wait for the expected participants, ms.
    #[arg(long, default_value_t = 60_000)]
    pub register_timeout_ms: u64,
    /// Record what the processes under replay publish (every catalog topic the replay does
    /// not publish, status and `/sim/clock` aside) into this MCAP file.
    #[arg(long)]
    pub capture: Option<PathBuf>,
}

/// What a replay would publish (`--check`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Plan {
    /// samples
    pub samples: usize,
    /// topics
    pub topics: usize,
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Done {
    /// samples published
    pub published: u64,
    /// the capture: file, messages, lost
    pub capture: Option<(PathBuf, u64, u64)>,
}

/// Checks the command line against the recording and loads it; nothing joins the domain.
fn prepare(cli: &Cli) -> Result<Recording, ReplayError> {
    if let Some(rate) = cli.rt.rate {
        return Err(ReplayError::Rate { rate });
    }
    if cli.rt.clock == ClockMode::Realtime && !cli.expect.is_empty() {
        return Err(ReplayError::ExpectInRealtime {
            names: cli.expect.join(","),
        });
    }
    handarm_msgs::ServiceNames::new(&cli.rt.domain)
        .map_err(|e| RuntimeError::Name {
            name: cli.rt.domain.clone(),
            what: e.to_string(),
        })
        .map_err(ReplayError::from)?;
    let rec = Recording::load(&cli.recording, &cli.topics)?;
    let clock = format!("/{}", paths::SIM_CLOCK);
    if cli.rt.clock == ClockMode::Lockstep && rec.channels.iter().any(|c| c.topic == clock) {
        return Err(ReplayError::ClockTopic);
    }
    Ok(rec)
}

/// `--check`: the command line and the recording, checked and loaded as [`run`] does before
/// it joins the domain; nothing is created.
pub fn check(cli: &Cli) -> Result<Plan, ReplayError> {
    let rec = prepare(cli)?;
    Ok(Plan {
        samples: rec.samples.len(),
        topics: rec.channels.len(),
    })
}

/// The replay's ports: one publisher per selected channel, the capture if asked for.
struct Ports {
    sinks: Vec<Box<dyn AnyPublisher>>,
    capture: Option<Capture>,
}

impl Ports {
    /// Fails if another process publishes one of the replayed topics.
    fn check_alone(&self, rt: &Runtime, rec: &Recording) -> Result<(), ReplayError> {
        for (s, c) in self.sinks.iter().zip(&rec.channels) {
            let others = s.publisher_count(rt)?.saturating_sub(1);
            if others > 0 {
                return Err(ReplayError::AlreadyPublished {
                    topic: c.topic.clone(),
                    others,
                    domain: rt.names().domain().to_owned(),
                });
            }
        }
        Ok(())
    }

    fn drain(&mut self) -> Result<(), ReplayError> {
        if let Some(c) = self.capture.as_mut() {
            c.drain()?;
        }
        Ok(())
    }
}

/// Replays the recording until its end (real time), or until every participant has left
/// after its end or a signal arrives (lockstep).
pub fn run(cli: &Cli) -> Result<Done, ReplayError> {
    let rec = prepare(cli)?;
    let mut p = Process::new(PROCESS_NAME, &cli.rt)?;
    let rt = p.runtime().clone();
    let names = rt.names().clone();
    let mut sinks = Vec::with_capacity(rec.channels.len());
    for c in &rec.channels {
        let service = names.custom(&c.path);
        sinks.push(rt.any_publisher(c.msg, &service)?);
    }
    let capture_offset = match cli.rt.clock {
        // the stamps are the recorded ones less the base: the capture lines up with the file
        ClockMode::Lockstep => rec.log_offset_ns + rec.base_ns(),
        ClockMode::Realtime => handarm_recorder::log_time_offset_ns(ClockMode::Realtime),
    };
    let capture = match &cli.capture {
        None => None,
        Some(path) => {
            let published: Vec<&str> = sinks.iter().map(|s| s.service()).collect();
            let clock = names.sim_clock();
            let specs: Vec<_> = handarm_recorder::channels(&names, &[])
                .into_iter()
                .filter(|s| s.service != clock && !published.contains(&s.service.as_str()))
                .collect();
            let run = BTreeMap::from([
                (
                    "clock".to_owned(),
                    format!("{:?}", cli.rt.clock).to_lowercase(),
                ),
                ("domain".to_owned(), names.domain().to_owned()),
                ("replay_of".to_owned(), rec.path.display().to_string()),
            ]);
            Some(Capture::open(&rt, path, &specs, capture_offset, run)?)
        }
    };
    let mut ports = Ports { sinks, capture };
    ports.check_alone(&rt, &rec)?;
    if cli.rt.rt {
        let granted = apply_rt(RtOptions {
            priority: cli.rt.rt_priority,
            cpu: cli.rt.cpu,
        });
        tracing::info!(?granted, "--rt applied");
    }
    tracing::info!(
        file = %rec.path.display(),
        topics = rec.channels.len(),
        samples = rec.samples.len(),
        clock = ?cli.rt.clock,
        "replaying"
    );
    let result = match cli.rt.clock {
        ClockMode::Realtime => realtime(&mut p, &rec, &mut ports),
        ClockMode::Lockstep => lockstep(cli, &mut p, &rec, &mut ports),
    };
    // the capture is completed whatever ended the replay
    let captured = ports.capture.take().map(Capture::finish).transpose();
    let published = result?;
    let captured = captured?;
    p.finish(
        DRAIN_EVERY_NS,
        handarm_runtime::RunSummary {
            cycles: published,
            overruns: 0,
            safe: None,
        },
    )?;
    Ok(Done {
        published,
        capture: captured.map(|c| (c.path, c.written, c.lost)),
    })
}

/// Real time: every sample at its recorded offset from the first, on absolute deadlines,
/// stamped with its deadline. Returns the samples published.
fn realtime(p: &mut Process, rec: &Recording, ports: &mut Ports) -> Result<u64, ReplayError> {
    let stop = p.stop_flag().clone();
    let base = rec.samples[0].stamp_ns;
    let start = monotonic_ns();
    let mut stats = CycleStats::new(STATS_WINDOW);
    let mut published = 0;
    for s in &rec.samples {
        let deadline = start + (s.stamp_ns - base);
        loop {
            if stop.is_set() {
                return Ok(published);
            }
            let now = monotonic_ns();
            if now >= deadline {
                break;
            }
            sleep_until_ns(deadline.min(now + DRAIN_EVERY_NS));
            ports.drain()?;
            let tick = Tick {
                k: published,
                t_ns: monotonic_ns(),
                dt_ns: DRAIN_EVERY_NS,
                mode: ClockMode::Realtime,
            };
            p.supervise(&tick, &mut stats, DRAIN_EVERY_NS)?;
        }
        stats
            .lateness
            .record(monotonic_ns().saturating_sub(deadline));
        ports.sinks[s.ch].publish_any(deadline, &s.msg)?;
        published += 1;
        stats.cycles = published;
    }
    // what the processes under replay answered to the last samples
    sleep_until_ns(monotonic_ns() + DRAIN_EVERY_NS);
    ports.drain()?;
    Ok(published)
}

/// Lockstep: the replay as the plant-less clock master (module docs). Returns the samples
/// published.
fn lockstep(
    cli: &Cli,
    p: &mut Process,
    rec: &Recording,
    ports: &mut Ports,
) -> Result<u64, ReplayError> {
    let stop = p.stop_flag().clone();
    let rt = p.runtime().clone();
    let dt = rec.tick_ns.unwrap_or_else(|| cli.rt.tick_ns());
    let timeout = cli.rt.lockstep_timeout();
    let mut master = LockstepMaster::new(&rt, dt, timeout)?;
    let expect: Vec<&str> = cli.expect.iter().map(String::as_str).collect();
    master.wait_for(
        &expect,
        Duration::from_millis(cli.register_timeout_ms),
        &stop,
    )?;
    // the participants created their publishers before they registered
    ports.check_alone(&rt, rec)?;
    let had_participants = master.participant_count() > 0;
    let base = rec.base_ns();
    let last = rec.samples.last().map_or(0, |s| s.stamp_ns - base);
    let last_tick = last.div_ceil(dt);
    let mut stats = CycleStats::new(STATS_WINDOW);
    let mut next = 0;
    let mut published = 0;
    while !stop.is_set() {
        let tick = master.tick();
        if tick.k > last_tick {
            break;
        }
        let started = monotonic_ns();
        while let Some(s) = rec.samples.get(next)
            && s.stamp_ns - base <= tick.t_ns
        {
            ports.sinks[s.ch].publish_any(s.stamp_ns - base, &s.msg)?;
            next += 1;
            published += 1;
        }
        master.step()?;
        ports.drain()?;
        stats.compute.record(monotonic_ns() - started);
        stats.cycles += 1;
        p.supervise(&tick, &mut stats, dt)?;
        master.poll()?;
        if had_participants && master.participant_count() == 0 {
            tracing::warn!(
                tick = tick.k,
                "every participant left before the recording's end"
            );
            return Ok(published);
        }
    }
    if !stop.is_set() {
        handarm_runtime::println_quiet!(
            "handarm-replay: end of the recording at tick {last_tick}; the clock holds until \
             every participant has left (SIGINT/SIGTERM ends it)"
        );
    }
    // Hold the clock, as plant-sim does when a task is over; keep draining the acks so that
    // byes are seen.
    while !stop.is_set() && master.participant_count() > 0 {
        master.wait_for(&[], timeout, &stop)?;
        ports.drain()?;
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(published)
}
