//! Lockstep across hosts: the tick barrier carried over the bridge (docs/DESIGN.md "Across
//! hosts").
//!
//! The doorbell board is shared memory of one host, so the clock master (plant-sim) cannot
//! ring a participant on another host. The two bridges stand in for the missing half:
//!
//! - **Proxy** (the host with the master): the bridge is one lockstep participant of its
//!   host, due every tick (period 1), registered once the relay says its participants are
//!   all there. When rung at tick k it sends every sample its taps hold (the master's sensors
//!   of t_k, the peers' outputs of earlier ticks), then `Tick k`; it publishes what comes back
//!   with the stamps it carries, and acks k on its board when `Ack k` arrives.
//! - **Relay** (the other host): the bridge is the lockstep master of its host's board
//!   ([`LockstepMaster`]), waiting before tick 0 for the participants it is given
//!   (`--expect`). On `Tick k` (everything sent before it has been published by then) it runs
//!   tick k on its board (rings the participants due, waits for their acks), sends every
//!   sample its taps hold (their outputs of t_k) and then `Ack k`.
//!
//! Both directions are one Zenoh key each, reliable, blocking rather than dropping on
//! congestion, at one priority: the frames of a direction arrive in the order they were
//! sent, so a tick never overtakes the samples it needs and an ack never overtakes the
//! outputs. Stamps are simulated time and cross unchanged. With every sample a participant
//! may use in its port when it is rung, and the same input rules (`InputKind`), a run split
//! across two hosts computes what the one-host run computes.
//!
//! Topics carried both ways (`--exchange`, estop) are sent at the same points; a sample
//! the bridge published itself is recognised by its stamp and its bytes with the sequence
//! number left out (its own publisher numbers it anew), and not sent back.
//!
//! Frames (`HDLS`, version [`VERSION`]): a kind byte, then for data the topic's path, the
//! stamp, the versioned type name and the CDR bytes; for the others one u64 (the tick, or
//! the tick length for `Ready`).

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use handarm_msgs::catalog::AnyMsg;
use handarm_msgs::{Header, ros2};
use handarm_runtime::{
    AnyPublisher, AnyTap, CycleStats, LockstepMaster, LockstepParticipant, Process, RunSummary,
    Runtime, StopFlag,
};
use serde_json::json;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

use crate::{
    BridgeError, Cli, Crossing, Done, End, Histogram, KEY_PREFIX, Outcome, Plan, WithHeader,
    ended_word, write_stats, zenoh_config, zenoh_err,
};

/// The first bytes of every lockstep frame.
pub const MAGIC: &[u8; 4] = b"HDLS";
/// The lockstep frame layout's version.
pub const VERSION: u8 = 1;
/// How often the relay repeats `Ready` until the first tick comes (the proxy's subscriber
/// may not be there yet when the first goes out).
const READY_EVERY: Duration = Duration::from_millis(100);
/// How often a waiting side looks at the stop flag and its peer.
const LOOK_EVERY: Duration = Duration::from_millis(20);
/// How long a bridge keeps its publishers after the peer's bye ([`linger`]).
const LINGER: Duration = Duration::from_millis(300);
/// How long the relay waits for its participants before tick 0 (plant-sim's default).
const REGISTER_TIMEOUT: Duration = Duration::from_secs(60);
/// Samples a bridge remembers having published on an exchanged topic, to not send them back.
const OWN_SAMPLES: usize = 16;

/// Which side of the barrier a bridge is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Role {
    /// this host has the clock master: the bridge is a participant of it
    Proxy,
    /// this host has none: the bridge is its master, for these participants
    Relay {
        /// the participants to wait for before tick 0
        expect: Vec<String>,
    },
}

/// One lockstep frame, borrowing the received bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame<'a> {
    /// a sample of `path`, stamped `stamp_ns`
    Data {
        /// catalog path (`finger/2/tip_ref`)
        path: &'a str,
        /// its stamp, simulated ns
        stamp_ns: u64,
        /// versioned type name
        type_name: &'a str,
        /// CDR bytes
        cdr: &'a [u8],
    },
    /// relay to proxy: every participant of the relay's host is registered
    Ready {
        /// the relay's tick length, ns
        dt_ns: u64,
    },
    /// proxy to relay: run tick k
    Tick(u64),
    /// relay to proxy: tick k ran
    Ack(u64),
    /// the sender, named, leaves (its host ended its run)
    Bye(&'a str),
}

const DATA: u8 = 1;
const READY: u8 = 2;
const TICK: u8 = 3;
const ACK: u8 = 4;
const BYE: u8 = 5;

impl Frame<'_> {
    /// Writes the frame into `out` (cleared first).
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(MAGIC);
        out.push(VERSION);
        match *self {
            Frame::Data {
                path,
                stamp_ns,
                type_name,
                cdr,
            } => {
                out.push(DATA);
                out.push(path.len() as u8);
                out.extend_from_slice(path.as_bytes());
                out.extend_from_slice(&stamp_ns.to_le_bytes());
                out.push(type_name.len() as u8);
                out.extend_from_slice(type_name.as_bytes());
                out.extend_from_slice(cdr);
            }
            Frame::Ready { dt_ns } => {
                out.push(READY);
                out.extend_from_slice(&dt_ns.to_le_bytes());
            }
            Frame::Tick(k) => {
                out.push(TICK);
                out.extend_from_slice(&k.to_le_bytes());
            }
            Frame::Ack(k) => {
                out.push(ACK);
                out.extend_from_slice(&k.to_le_bytes());
            }
            Frame::Bye(name) => {
                out.push(BYE);
                out.push(name.len() as u8);
                out.extend_from_slice(name.as_bytes());
            }
        }
    }
}

/// Reads a lockstep frame; the error says what is wrong with the bytes.
pub fn decode(bytes: &[u8]) -> Result<Frame<'_>, String> {
    if bytes.len() < 6 || &bytes[..4] != MAGIC {
        return Err(format!(
            "not a lockstep frame (it starts with {:?})",
            &bytes[..bytes.len().min(4)]
        ));
    }
    if bytes[4] != VERSION {
        return Err(format!(
            "lockstep frame version {}, this bridge speaks {VERSION}",
            bytes[4]
        ));
    }
    let mut rest = &bytes[6..];
    let mut take = |n: usize| -> Result<&[u8], String> {
        if rest.len() < n {
            return Err(format!("cut short ({} bytes)", bytes.len()));
        }
        let (a, b) = rest.split_at(n);
        rest = b;
        Ok(a)
    };
    let u64_of = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap_or_default());
    Ok(match bytes[5] {
        DATA => {
            let n = take(1)?[0] as usize;
            let path = text(take(n)?)?;
            let stamp_ns = u64_of(take(8)?);
            let n = take(1)?[0] as usize;
            let type_name = text(take(n)?)?;
            Frame::Data {
                path,
                stamp_ns,
                type_name,
                cdr: rest,
            }
        }
        READY => Frame::Ready {
            dt_ns: u64_of(take(8)?),
        },
        TICK => Frame::Tick(u64_of(take(8)?)),
        ACK => Frame::Ack(u64_of(take(8)?)),
        BYE => {
            let n = take(1)?[0] as usize;
            Frame::Bye(text(take(n)?)?)
        }
        k => return Err(format!("unknown lockstep frame kind {k}")),
    })
}

/// The CDR bytes of `m` with its sequence number 0 (its stamp kept).
fn unnumbered(m: &AnyMsg) -> Option<Vec<u8>> {
    let header = Header {
        seq: 0,
        stamp_ns: m.header().stamp_ns,
    };
    let plain = m.msg_type().visit(WithHeader(*m, header))?;
    let mut out = Vec::new();
    ros2::encode(&plain, &mut out).ok()?;
    Some(out)
}

fn text(b: &[u8]) -> Result<&str, String> {
    std::str::from_utf8(b).map_err(|_| "a name is not UTF-8".to_owned())
}

/// A control frame as the waiting side sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Ctl {
    Ready(u64),
    Tick(u64),
    Ack(u64),
    Bye(String),
}

struct Outgoing {
    crossing: Crossing,
    tap: Box<dyn AnyTap>,
    /// exchanged both ways: skip what this bridge published itself
    both_ways: bool,
}

struct Incoming {
    crossing: Crossing,
    sink: Box<dyn AnyPublisher>,
}

/// One bridge's end of the barrier: its taps and publishers, and the two Zenoh keys.
struct Link {
    outgoing: Vec<Outgoing>,
    incoming: Vec<Incoming>,
    /// (path, CDR with the sequence number 0) of the last samples published on exchanged
    /// topics
    own: VecDeque<(String, Vec<u8>)>,
    tx: zenoh::pubsub::Publisher<'static>,
    rx: Receiver<Vec<u8>>,
    _sub: zenoh::pubsub::Subscriber<()>,
    session: zenoh::Session,
    frame: Vec<u8>,
    cdr: Vec<u8>,
    done: Done,
}

/// The key a side sends on: `handarm/<domain>/_lockstep/<proxy|relay>`.
fn key(domain: &str, from_proxy: bool) -> String {
    let side = if from_proxy { "proxy" } else { "relay" };
    format!("{KEY_PREFIX}/{domain}/_lockstep/{side}")
}

impl Link {
    fn open(rt: &Runtime, plan: &Plan, cli: &Cli, proxy: bool) -> Result<Self, BridgeError> {
        let names = &plan.names;
        let mut outgoing = Vec::new();
        for (c, both_ways) in plan
            .exports
            .iter()
            .map(|c| (c, false))
            .chain(plan.exchanges.iter().map(|c| (c, true)))
        {
            outgoing.push(Outgoing {
                crossing: c.clone(),
                tap: rt.any_tap(c.msg, &names.custom(&c.path))?,
                both_ways,
            });
        }
        let mut incoming = Vec::new();
        for c in plan.imports.iter().chain(&plan.exchanges) {
            incoming.push(Incoming {
                crossing: c.clone(),
                sink: rt.any_publisher(c.msg, &names.custom(&c.path))?,
            });
        }
        let session = zenoh::open(zenoh_config(cli)?)
            .wait()
            .map_err(zenoh_err("opening the session"))?;
        let domain = names.domain();
        let out_key = key(domain, proxy);
        let tx = session
            .declare_publisher(out_key.clone())
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .wait()
            .map_err(zenoh_err(format!("publisher on {out_key}")))?;
        // never dropped: the barrier needs every frame
        let (sender, rx) = std::sync::mpsc::channel::<Vec<u8>>();
        let in_key = key(domain, !proxy);
        let sub = session
            .declare_subscriber(in_key.clone())
            .callback(move |s| {
                let _ = sender.send(s.payload().to_bytes().into_owned());
            })
            .wait()
            .map_err(zenoh_err(format!("subscriber on {in_key}")))?;
        Ok(Link {
            outgoing,
            incoming,
            own: VecDeque::new(),
            tx,
            rx,
            _sub: sub,
            session,
            frame: Vec::with_capacity(4096),
            cdr: Vec::with_capacity(4096),
            done: Done::default(),
        })
    }

    fn put(&self) -> Result<(), BridgeError> {
        self.tx
            .put(self.frame.as_slice())
            .wait()
            .map_err(zenoh_err("put of a lockstep frame"))
    }

    fn send_ctl(&mut self, f: Frame<'_>) -> Result<(), BridgeError> {
        f.encode(&mut self.frame);
        self.put()
    }

    /// Sends every sample the taps hold, oldest first per topic.
    fn send_samples(&mut self) -> Result<(), BridgeError> {
        let mut failed = None;
        let (tx, cdr, frame, own) = (&self.tx, &mut self.cdr, &mut self.frame, &self.own);
        let sent = &mut self.done.exported;
        for o in &mut self.outgoing {
            let path = &o.crossing.path;
            o.tap.drain_any(&mut |m| {
                if failed.is_some() {
                    return;
                }
                cdr.clear();
                if let Err(what) = ros2::encode(&m, cdr) {
                    failed = Some(BridgeError::Encoding {
                        key: path.clone(),
                        what,
                    });
                    return;
                }
                if o.both_ways {
                    let plain = unnumbered(&m);
                    if own
                        .iter()
                        .any(|(p, b)| p == path && Some(b) == plain.as_ref())
                    {
                        return;
                    }
                }
                Frame::Data {
                    path,
                    stamp_ns: m.header().stamp_ns,
                    type_name: m.msg_type().type_name(),
                    cdr,
                }
                .encode(frame);
                match tx.put(frame.as_slice()).wait() {
                    Ok(()) => *sent += 1,
                    Err(e) => failed = Some(zenoh_err("put of a lockstep sample")(e)),
                }
            })?;
            if let Some(e) = failed.take() {
                return Err(e);
            }
        }
        Ok(())
    }

    fn publish(&mut self, bytes: &[u8]) -> Result<Option<Ctl>, BridgeError> {
        let f = decode(bytes).map_err(|why| BridgeError::Frame {
            key: "lockstep".into(),
            why,
        })?;
        Ok(match f {
            Frame::Data {
                path,
                stamp_ns,
                type_name,
                cdr,
            } => {
                let Some(i) = self.incoming.iter_mut().find(|i| i.crossing.path == path) else {
                    return Err(BridgeError::Frame {
                        key: path.to_owned(),
                        why: "a topic this bridge does not import".into(),
                    });
                };
                let want = i.crossing.msg.type_name();
                if type_name != want {
                    return Err(BridgeError::TypeMismatch {
                        key: path.to_owned(),
                        got: type_name.to_owned(),
                        want,
                    });
                }
                let msg = i
                    .crossing
                    .msg
                    .decode_cdr(cdr)
                    .map_err(|what| BridgeError::Encoding {
                        key: path.to_owned(),
                        what,
                    })?;
                i.sink.publish_any(stamp_ns, &msg)?;
                if self
                    .outgoing
                    .iter()
                    .any(|o| o.both_ways && o.crossing.path == path)
                    && let Some(plain) = unnumbered(&msg)
                {
                    if self.own.len() == OWN_SAMPLES {
                        self.own.pop_front();
                    }
                    self.own.push_back((path.to_owned(), plain));
                }
                self.done.imported += 1;
                None
            }
            Frame::Ready { dt_ns } => Some(Ctl::Ready(dt_ns)),
            Frame::Tick(k) => Some(Ctl::Tick(k)),
            Frame::Ack(k) => Some(Ctl::Ack(k)),
            Frame::Bye(name) => Some(Ctl::Bye(name.to_owned())),
        })
    }

    /// Publishes arriving samples until a control frame comes (returned), `stop` is set, the
    /// peer is gone, or `timeout` passes (`None` for the last three, with `lost` set when
    /// the peer went away).
    fn until_ctl(
        &mut self,
        stop: &StopFlag,
        timeout: Option<Duration>,
    ) -> Result<Option<Ctl>, BridgeError> {
        let start = Instant::now();
        let mut last_look = Instant::now();
        loop {
            match self.rx.recv_timeout(LOOK_EVERY) {
                Ok(bytes) => {
                    if let Some(c) = self.publish(&bytes)? {
                        return Ok(Some(c));
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(None),
            }
            if stop.is_set() || timeout.is_some_and(|t| start.elapsed() > t) {
                return Ok(None);
            }
            if last_look.elapsed() >= LOOK_EVERY * 5 {
                last_look = Instant::now();
                if self.peer_gone()? {
                    return Err(BridgeError::PeerLost {
                        peer: "the peer bridge".into(),
                        how: "its connection closed".into(),
                        silent_ms: start.elapsed().as_millis() as u64,
                    });
                }
            }
        }
    }

    fn peer_gone(&self) -> Result<bool, BridgeError> {
        Ok(self.session.info().peers_zid().wait().next().is_none())
    }

    /// Whether the peer is connected and listens to what this side sends.
    fn peer_listens(&self) -> Result<bool, BridgeError> {
        let matching = self
            .tx
            .matching_status()
            .wait()
            .map_err(zenoh_err("matching status of the lockstep key"))?
            .matching();
        Ok(matching && !self.peer_gone()?)
    }
}

/// After the peer's bye: the last samples it sent stay published a moment longer, so that
/// this host's readers (its launcher, following `task/state`) see them before the bridge and
/// its publishers go.
fn linger(link: &mut Link, stop: &StopFlag) -> Result<(), BridgeError> {
    let end = Instant::now() + LINGER;
    while Instant::now() < end && !stop.is_set() {
        match link.until_ctl(stop, Some(LOOK_EVERY)) {
            // the peer closes its session after its bye
            Err(BridgeError::PeerLost { .. }) => break,
            r => {
                r?;
            }
        }
    }
    Ok(())
}

/// Waits until the peer bridge listens, then writes the ready file.
fn wait_for_peer(link: &mut Link, cli: &Cli, stop: &StopFlag) -> Result<bool, BridgeError> {
    while !link.peer_listens()? {
        if stop.is_set() {
            return Ok(false);
        }
        std::thread::sleep(LOOK_EVERY);
    }
    tracing::info!("bridge ready (lockstep)");
    if let Some(path) = &cli.ready_file {
        std::fs::write(path, "ready\n").map_err(|source| BridgeError::Ready {
            path: path.clone(),
            source,
        })?;
    }
    Ok(true)
}

/// What a lockstep bridge measured, for `--stats-file`.
#[derive(Default)]
struct Measured {
    /// proxy: `Tick k` sent to `Ack k` received; relay: the tick's run on the board, ns
    tick: Histogram,
    ticks: u64,
}

/// Runs a lockstep bridge to the end of the run; see the module docs.
pub fn run(cli: &Cli, plan: &Plan, role: &Role) -> Result<Outcome, BridgeError> {
    let mut p = Process::new(&cli.name, &cli.rt)?;
    let rt = p.runtime().clone();
    let proxy = *role == Role::Proxy;
    let mut link = Link::open(&rt, plan, cli, proxy)?;
    tracing::info!(
        role = if proxy { "proxy" } else { "relay" },
        exports = ?plan.exports.iter().map(|c| c.path.as_str()).collect::<Vec<_>>(),
        imports = ?plan.imports.iter().map(|c| c.path.as_str()).collect::<Vec<_>>(),
        exchanges = ?plan.exchanges.iter().map(|c| c.path.as_str()).collect::<Vec<_>>(),
        "lockstep bridge running"
    );
    let stop = p.stop_flag().clone();
    let dt_ns = cli.rt.tick_ns();
    let timeout = cli.rt.lockstep_timeout();
    let mut stats = CycleStats::new(handarm_runtime::STATS_WINDOW);
    let mut measured = Measured::default();
    let result = (|| {
        if !wait_for_peer(&mut link, cli, &stop)? {
            return Ok(End::Stopped);
        }
        match role {
            Role::Proxy => proxy_loop(
                &mut p,
                &mut link,
                &stop,
                dt_ns,
                timeout,
                &mut stats,
                &mut measured,
            ),
            Role::Relay { expect } => relay_loop(
                &mut p,
                &rt,
                &mut link,
                &stop,
                expect,
                dt_ns,
                timeout,
                &mut stats,
                &mut measured,
            ),
        }
    })();
    // a bye on every way out but a lost peer, after what the taps still hold (mlc-master's
    // last task/state, sent after the master's last tick): the other side then ends at once
    if !matches!(result, Err(BridgeError::PeerLost { .. })) {
        let _ = link.send_samples();
        let _ = link.send_ctl(Frame::Bye(&cli.name));
    }
    let ended = ended_word(&result);
    let done = link.done;
    let report = json!({
        "bridge": cli.name,
        "clock": "lockstep",
        "role": if proxy { "proxy" } else { "relay" },
        "ended": ended,
        "ticks": measured.ticks,
        "tick_us": measured.tick.json_us(),
        "exported": done.exported,
        "imported": done.imported,
        "echoes": done.echoes,
    });
    drop(link);
    let written = write_stats(cli, &report);
    let end = result?;
    written?;
    p.finish(
        dt_ns,
        RunSummary {
            cycles: stats.cycles,
            overruns: 0,
            safe: None,
        },
    )?;
    Ok(Outcome { done, end })
}

fn proxy_loop(
    p: &mut Process,
    link: &mut Link,
    stop: &StopFlag,
    dt_ns: u64,
    timeout: Duration,
    stats: &mut CycleStats,
    measured: &mut Measured,
) -> Result<End, BridgeError> {
    // the relay says when its participants are all there (or the peer ends first)
    match link.until_ctl(stop, None)? {
        Some(Ctl::Ready(d)) if d == dt_ns => {}
        Some(Ctl::Ready(d)) => {
            return Err(BridgeError::Barrier {
                what: format!("the peer ticks every {d} ns, this host every {dt_ns} ns"),
            });
        }
        Some(Ctl::Bye(peer)) => {
            tracing::info!(peer, "peer ended the run before it started");
            return Ok(End::PeerEnded(peer));
        }
        Some(other) => {
            return Err(BridgeError::Barrier {
                what: format!("{other:?} before the peer was ready"),
            });
        }
        None => return Ok(End::Stopped),
    }
    let mut part = LockstepParticipant::new(p.runtime(), 1, timeout)?;
    part.expect_tick_ns(dt_ns);
    tracing::info!("the peer's participants are registered; joined the run as one");
    let result = (|| {
        while let Some(clock) = part.next_tick(stop)? {
            let k = clock.tick;
            link.send_samples()?;
            let sent = Instant::now();
            link.send_ctl(Frame::Tick(k))?;
            loop {
                match link.until_ctl(stop, Some(timeout))? {
                    Some(Ctl::Ack(a)) if a == k => break,
                    Some(Ctl::Ready(_)) => continue,
                    Some(Ctl::Bye(peer)) => {
                        tracing::info!(tick = k, peer, "peer ended the run");
                        linger(link, stop)?;
                        return Ok(End::PeerEnded(peer));
                    }
                    Some(other) => {
                        return Err(BridgeError::Barrier {
                            what: format!("{other:?} while waiting for the ack of tick {k}"),
                        });
                    }
                    None if stop.is_set() => return Ok(End::Stopped),
                    None => {
                        return Err(BridgeError::Barrier {
                            what: format!(
                                "the peer bridge did not ack tick {k} within {timeout:?}"
                            ),
                        });
                    }
                }
            }
            measured.tick.record(sent.elapsed().as_nanos() as u64);
            measured.ticks += 1;
            part.ack(&clock)?;
            stats.cycles += 1;
            p.supervise(&part.tick_of(&clock), stats, dt_ns)?;
        }
        Ok(End::Stopped)
    })();
    let _ = part.bye();
    result
}

#[allow(clippy::too_many_arguments)]
fn relay_loop(
    p: &mut Process,
    rt: &Runtime,
    link: &mut Link,
    stop: &StopFlag,
    expect: &[String],
    dt_ns: u64,
    timeout: Duration,
    stats: &mut CycleStats,
    measured: &mut Measured,
) -> Result<End, BridgeError> {
    let mut master = LockstepMaster::new(rt, dt_ns, timeout)?;
    let names: Vec<&str> = expect.iter().map(String::as_str).collect();
    master.wait_for(&names, REGISTER_TIMEOUT, stop)?;
    if stop.is_set() {
        return Ok(End::Stopped);
    }
    tracing::info!(participants = ?names, "this host's participants are registered");
    let mut first = true;
    let mut last_ready = None::<Instant>;
    loop {
        if first && last_ready.is_none_or(|t| t.elapsed() >= READY_EVERY) {
            link.send_ctl(Frame::Ready { dt_ns })?;
            last_ready = Some(Instant::now());
        }
        let wait = if first { Some(READY_EVERY) } else { None };
        match link.until_ctl(stop, wait)? {
            Some(Ctl::Tick(k)) => {
                first = false;
                let due = master.tick().k;
                if k != due {
                    return Err(BridgeError::Barrier {
                        what: format!("the peer sent tick {k}, this host's board is at {due}"),
                    });
                }
                let started = Instant::now();
                let tick = master.step()?;
                link.send_samples()?;
                link.send_ctl(Frame::Ack(k))?;
                measured.tick.record(started.elapsed().as_nanos() as u64);
                measured.ticks += 1;
                stats.cycles += 1;
                p.supervise(&tick, stats, dt_ns)?;
            }
            Some(Ctl::Bye(peer)) => {
                tracing::info!(peer, "peer ended the run");
                linger(link, stop)?;
                return Ok(End::PeerEnded(peer));
            }
            Some(other) => {
                return Err(BridgeError::Barrier {
                    what: format!("{other:?} from the peer, which should send ticks"),
                });
            }
            None if stop.is_set() => return Ok(End::Stopped),
            None => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handarm_msgs::catalog::MsgType;

    #[test]
    fn every_lockstep_frame_reads_back_as_written() {
        let frames = [
            Frame::Data {
                path: "finger/2/tip_ref",
                stamp_ns: 123_000_000,
                type_name: MsgType::FingertipRef.type_name(),
                cdr: &[0, 1, 0, 0, 9, 8, 7],
            },
            Frame::Ready { dt_ns: 1_000_000 },
            Frame::Tick(42),
            Frame::Ack(u64::MAX),
            Frame::Bye("bridge-arm"),
        ];
        let mut buf = Vec::new();
        for f in frames {
            f.encode(&mut buf);
            assert_eq!(decode(&buf).unwrap(), f);
        }
        Frame::Tick(1).encode(&mut buf);
        assert!(
            decode(&buf[..buf.len() - 1])
                .unwrap_err()
                .contains("cut short")
        );
        buf[4] = VERSION + 1;
        assert!(decode(&buf).unwrap_err().contains("version"));
        assert!(
            decode(b"hdmb\x01\x03")
                .unwrap_err()
                .contains("not a lockstep frame")
        );
    }
}
