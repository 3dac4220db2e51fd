//! handarm-bridge: carries catalog topics between the iceoryx2 domains of two hosts over
//! Zenoh, one bridge process per host (docs/DESIGN.md "Across hosts").
//!
//! - `--export TOPIC...`: the bridge taps each topic on this host ([`Tap`]: every sample, in
//!   order, never blocking the publisher) and puts each sample on the Zenoh key
//!   `handarm/<domain>/<path>` ([`Crossing::key`]).
//! - `--import TOPIC...`: the bridge subscribes to those keys and publishes each arriving
//!   sample on this host's topic through the runtime's [`Publisher`] (its own sequence
//!   numbers, from 0).
//! - Topics are the catalog's ([`handarm_msgs::catalog::TOPICS`]); a topic crosses once, in
//!   one direction, so nothing comes back to the host it left.
//! - Zenoh: peer mode, TCP only (`--zenoh-listen tcp/ADDR:PORT` on one host,
//!   `--zenoh-connect tcp/ADDR:PORT` on the other), multicast scouting and gossip off, so a
//!   bridge meets exactly the peer it is told of; a silent peer is dropped after the lease
//!   ([`LEASE_MS`]). Samples go at real-time priority, with Zenoh's adaptive batching
//!   (messages share a batch only while the link or its send thread lags, so a late send
//!   thread delays samples instead of dropping them) and the priority's send queue at its
//!   largest; a link congested beyond that drops rather than blocks the bridge: newest
//!   wins, as in a subscriber's buffer.
//! - On the wire each sample is a [`wire`] frame: its CDR bytes with the payload's versioned
//!   type name, checked on arrival (a peer with another message version stops the bridge with
//!   an error naming the topic and both types).
//!
//! **Time across hosts.** A stamp is CLOCK_MONOTONIC of the host that made it, and two hosts'
//! monotonic clocks share no origin. So the sending bridge puts into each frame the sample's
//! age on its own clock (`age = now_sender - stamp`, at send time), and the receiving bridge
//! rewrites the stamp on arrival to `now_receiver - age` ([`restamp`]): every stamp a process
//! reads is on its own host's clock, and the freshness watchdogs ([`handarm_runtime::Input`])
//! never compare two hosts' clocks. The transit time itself is not in the age (the new stamp
//! is later than the sample's true age by the one-way hop); stamps of a topic never go back
//! (a stamp at or before the previous one becomes the previous one plus 1 ns).
//!
//! The loop: taps are drained every poll period (`--rate`, default [`POLL_HZ`]) on absolute
//! deadlines; between two polls the bridge waits on the arrivals, so an import is published
//! as soon as it arrives. Every [`CHECK_EVERY_NS`] it looks at the peers (logging one that
//! comes or goes) and publishes `status/<name>`. `--ready-file` is written once every export
//! has a subscriber on the peer and, if it imports, a peer is connected. Real-time runs only:
//! the lockstep barrier across hosts is still to come.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::time::Duration;

use clap::Parser;
use handarm_msgs::ServiceNames;
use handarm_msgs::catalog::MsgType;
use handarm_msgs::ros2;
use handarm_runtime::{
    AnyPublisher, AnyTap, Args, ClockMode, CycleStats, Process, RunSummary, Runtime, RuntimeError,
    Tick, monotonic_ns, sleep_until_ns,
};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

mod error;
pub mod topics;
pub mod wire;

pub use error::BridgeError;
pub use topics::{Crossing, KEY_PREFIX};

/// Process name (`status/<name>`) unless `--name` is given.
pub const PROCESS_NAME: &str = "bridge";
/// Default poll rate of the taps, Hz.
pub const POLL_HZ: f64 = 5_000.0;
/// Lowest `--rate`, Hz.
pub const MIN_POLL_HZ: f64 = 10.0;
/// Highest `--rate`, Hz.
pub const MAX_POLL_HZ: f64 = 100_000.0;
/// How often the peers and readiness are looked at and status is published, ns.
pub const CHECK_EVERY_NS: u64 = 100_000_000;
/// Arrivals that may wait between Zenoh's receiving thread and the bridge's loop; one more is
/// dropped (and counted), never blocking Zenoh.
pub const ARRIVAL_QUEUE: usize = 1024;
/// Zenoh lease: a peer silent this long is dropped, ms (Zenoh's default is 10 s).
pub const LEASE_MS: u64 = 1_000;

/// The `bridge` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "bridge",
    about = "Carries catalog topics between this host's handarm domain and a peer bridge's, \
             over Zenoh (TCP), restamping them onto the receiving host's clock"
)]
pub struct Cli {
    /// The shared handarm arguments (`--rate`: the taps' poll rate, default 5000 Hz;
    /// `--clock realtime` only).
    #[command(flatten)]
    pub rt: Args,
    /// Process name (`status/<name>`); give each host's bridge its own.
    #[arg(long, default_value = PROCESS_NAME)]
    pub name: String,
    /// Zenoh endpoint this bridge listens on for its peer, `tcp/ADDR:PORT`.
    #[arg(long, value_name = "tcp/ADDR:PORT")]
    pub zenoh_listen: Vec<String>,
    /// Zenoh endpoint of the peer bridge to connect to, `tcp/ADDR:PORT` (retried until the
    /// peer is up).
    #[arg(long, value_name = "tcp/ADDR:PORT")]
    pub zenoh_connect: Vec<String>,
    /// Topics of this host to send to the peer (catalog paths: `arm/joint_state`,
    /// `finger/2/tip_ref`), space- or comma-separated.
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub export: Vec<String>,
    /// Topics to receive from the peer and publish on this host, space- or comma-separated.
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub import: Vec<String>,
    /// Written once every export has a subscriber on the peer and, if the bridge imports, a
    /// peer is connected.
    #[arg(long)]
    pub ready_file: Option<PathBuf>,
}

/// What a bridge carries (`--check`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    /// the topics sent to the peer
    pub exports: Vec<Crossing>,
    /// the topics received from the peer
    pub imports: Vec<Crossing>,
    /// the domain's names
    pub names: ServiceNames,
    /// the poll period, ns
    pub period_ns: u64,
}

/// What a bridge carried, per direction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Done {
    /// samples sent to the peer
    pub exported: u64,
    /// samples of exported topics the taps lost (drained too late, or published before the
    /// tap connected)
    pub tap_lost: u64,
    /// samples received and published here
    pub imported: u64,
    /// frames the peer sent before this bridge received its first of the key (start-up)
    pub before_first: u64,
    /// frames lost between the first received one and the last (gaps in frame numbers)
    pub wire_lost: u64,
    /// arrivals dropped because the bridge's queue was full
    pub overflow: u64,
}

fn endpoint(option: &'static str, value: &str) -> Result<String, BridgeError> {
    let err = |why| BridgeError::Endpoint {
        option,
        value: value.to_owned(),
        why,
    };
    let addr = value
        .strip_prefix("tcp/")
        .ok_or_else(|| err("it does not start with tcp/"))?;
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| err("no :PORT after the address"))?;
    if host.is_empty() {
        return Err(err("no address before :PORT"));
    }
    if host.contains(['/', '#', '?', ',', ' ']) {
        return Err(err("the address holds one of / # ? , or a space"));
    }
    port.parse::<u16>()
        .map_err(|_| err("the port is not a number 0..=65535"))?;
    Ok(value.to_owned())
}

/// Checks the command line and resolves the topics; nothing joins the domain.
pub fn check(cli: &Cli) -> Result<Plan, BridgeError> {
    if cli.rt.clock == ClockMode::Lockstep {
        return Err(BridgeError::Lockstep);
    }
    let rate = cli.rt.rate_or(POLL_HZ);
    if !(MIN_POLL_HZ..=MAX_POLL_HZ).contains(&rate) {
        return Err(BridgeError::Rate {
            rate,
            min: MIN_POLL_HZ,
            max: MAX_POLL_HZ,
        });
    }
    let names = ServiceNames::new(&cli.rt.domain).map_err(RuntimeError::from)?;
    if cli.zenoh_listen.is_empty() && cli.zenoh_connect.is_empty() {
        return Err(BridgeError::NoEndpoint);
    }
    for v in &cli.zenoh_listen {
        endpoint("zenoh-listen", v)?;
    }
    for v in &cli.zenoh_connect {
        endpoint("zenoh-connect", v)?;
    }
    let (exports, imports) = topics::resolve_all(&cli.export, &cli.import)?;
    if exports.is_empty() && imports.is_empty() {
        return Err(BridgeError::NothingToCarry);
    }
    Ok(Plan {
        exports,
        imports,
        names,
        period_ns: (1e9 / rate).round() as u64,
    })
}

fn zenoh_err(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> BridgeError {
    let what = what.into();
    move |e| BridgeError::Zenoh {
        what,
        why: e.to_string(),
    }
}

/// The Zenoh session's config: peer mode, the given TCP endpoints, no multicast scouting, no
/// gossip, a short lease, connect retries from 50 ms.
pub fn zenoh_config(cli: &Cli) -> Result<zenoh::Config, BridgeError> {
    let list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
        format!("[{}]", quoted.join(","))
    };
    let mut c = zenoh::Config::default();
    let lease = LEASE_MS.to_string();
    let listen = list(&cli.zenoh_listen);
    let connect = list(&cli.zenoh_connect);
    for (key, value) in [
        ("mode", r#""peer""#),
        ("scouting/multicast/enabled", "false"),
        ("scouting/gossip/enabled", "false"),
        ("listen/endpoints", listen.as_str()),
        ("connect/endpoints", connect.as_str()),
        (
            "connect/retry",
            "{ period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2 }",
        ),
        ("transport/link/tx/lease", lease.as_str()),
        ("transport/link/tx/keep_alive", "4"),
        // the real-time priority's queue at its largest (16 batches, allocated as needed):
        // a descheduled send thread must not make Zenoh drop samples of a quiet link
        ("transport/link/tx/queue/size/real_time", "16"),
    ] {
        c.insert_json5(key, value)
            .map_err(zenoh_err(format!("config {key} = {value}")))?;
    }
    Ok(c)
}

/// The stamp of an imported sample on the receiving host's clock: its arrival time less
/// the age the sender measured, but never at or before the topic's previous stamp `last`.
pub fn restamp(arrival_ns: u64, age_ns: u64, last: Option<u64>) -> u64 {
    let s = arrival_ns.saturating_sub(age_ns);
    match last {
        Some(l) if s <= l => l + 1,
        _ => s,
    }
}

/// An exported topic: its tap and its Zenoh publisher.
struct Export {
    key: String,
    tap: Box<dyn AnyTap>,
    publisher: zenoh::pubsub::Publisher<'static>,
    sent: u64,
}

impl Export {
    /// Sends every sample the tap holds, oldest first.
    fn send(&mut self, cdr: &mut Vec<u8>) -> Result<usize, BridgeError> {
        let mut failed = None;
        let (key, publisher, sent) = (&self.key, &self.publisher, &mut self.sent);
        let n = self.tap.drain_any(&mut |m| {
            let m = &m;
            if failed.is_some() {
                return;
            }
            cdr.clear();
            if let Err(what) = ros2::encode(m, cdr) {
                failed = Some(BridgeError::Encoding {
                    key: key.clone(),
                    what,
                });
                return;
            }
            let mut frame = Vec::new();
            let age = monotonic_ns().saturating_sub(m.header().stamp_ns);
            wire::encode(*sent, age, m.msg_type().type_name(), cdr, &mut frame);
            match publisher.put(frame).wait() {
                Ok(()) => *sent += 1,
                Err(e) => failed = Some(zenoh_err(format!("put on {key}"))(e)),
            }
        })?;
        match failed {
            Some(e) => Err(e),
            None => Ok(n),
        }
    }
}

/// An imported topic: its local publisher and what arrived so far.
struct Import {
    key: String,
    msg: MsgType,
    sink: Box<dyn AnyPublisher>,
    /// the frame number expected next (None before the first)
    next: Option<u64>,
    last_stamp: Option<u64>,
    received: u64,
    before_first: u64,
    lost: u64,
}

/// One frame as Zenoh's receiving thread handed it over.
struct Arrival {
    import: usize,
    at_ns: u64,
    bytes: Vec<u8>,
}

impl Import {
    fn publish(&mut self, a: &Arrival) -> Result<(), BridgeError> {
        let f = wire::decode(&a.bytes).map_err(|why| BridgeError::Frame {
            key: self.key.clone(),
            why,
        })?;
        let want = self.msg.type_name();
        if f.type_name != want {
            return Err(BridgeError::TypeMismatch {
                key: self.key.clone(),
                got: f.type_name.to_owned(),
                want,
            });
        }
        let msg = self
            .msg
            .decode_cdr(f.cdr)
            .map_err(|what| BridgeError::Encoding {
                key: self.key.clone(),
                what,
            })?;
        match self.next {
            None => self.before_first = f.number,
            Some(n) if f.number >= n => self.lost += f.number - n,
            Some(_) => tracing::warn!(
                key = self.key,
                frame = f.number,
                "frame numbers restarted: the peer bridge was restarted"
            ),
        }
        self.next = Some(f.number + 1);
        let stamp = restamp(a.at_ns, f.age_ns, self.last_stamp);
        self.last_stamp = Some(stamp);
        self.sink.publish_any(stamp, &msg)?;
        self.received += 1;
        Ok(())
    }
}

/// The bridge's ports and session.
struct Bridge {
    exports: Vec<Export>,
    imports: Vec<Import>,
    arrivals: Option<Receiver<Arrival>>,
    overflow: Arc<AtomicU64>,
    // the subscribers stay declared while the bridge lives
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    session: zenoh::Session,
    peers: Vec<zenoh::session::ZenohId>,
    ready: bool,
}

impl Bridge {
    fn open(rt: &Runtime, plan: &Plan, cli: &Cli) -> Result<Self, BridgeError> {
        let names = &plan.names;
        // the iceoryx2 side first: a bad domain fails before any network port opens
        let mut taps = Vec::with_capacity(plan.exports.len());
        for c in &plan.exports {
            let service = names.custom(&c.path);
            taps.push(rt.any_tap(c.msg, &service)?);
        }
        let mut sinks = Vec::with_capacity(plan.imports.len());
        for c in &plan.imports {
            let service = names.custom(&c.path);
            sinks.push(rt.any_publisher(c.msg, &service)?);
        }
        let session = zenoh::open(zenoh_config(cli)?)
            .wait()
            .map_err(zenoh_err("opening the session"))?;
        let mut exports = Vec::with_capacity(taps.len());
        for (c, tap) in plan.exports.iter().zip(taps) {
            let key = c.key(names);
            let publisher = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .wait()
                .map_err(zenoh_err(format!("publisher on {key}")))?;
            exports.push(Export {
                key,
                tap,
                publisher,
                sent: 0,
            });
        }
        let overflow = Arc::new(AtomicU64::new(0));
        let (tx, rx) = std::sync::mpsc::sync_channel::<Arrival>(ARRIVAL_QUEUE);
        let mut imports = Vec::with_capacity(sinks.len());
        let mut subscribers = Vec::with_capacity(sinks.len());
        for (i, (c, sink)) in plan.imports.iter().zip(sinks).enumerate() {
            let key = c.key(names);
            let (tx, overflow): (SyncSender<Arrival>, _) = (tx.clone(), overflow.clone());
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let a = Arrival {
                        import: i,
                        at_ns: monotonic_ns(),
                        bytes: sample.payload().to_bytes().into_owned(),
                    };
                    if tx.try_send(a).is_err() {
                        overflow.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(zenoh_err(format!("subscriber on {key}")))?;
            subscribers.push(sub);
            imports.push(Import {
                key,
                msg: c.msg,
                sink,
                next: None,
                last_stamp: None,
                received: 0,
                before_first: 0,
                lost: 0,
            });
        }
        Ok(Self {
            exports,
            arrivals: (!imports.is_empty()).then_some(rx),
            imports,
            overflow,
            _subscribers: subscribers,
            session,
            peers: Vec::new(),
            ready: false,
        })
    }

    fn send_all(&mut self, cdr: &mut Vec<u8>) -> Result<(), BridgeError> {
        for e in &mut self.exports {
            e.send(cdr)?;
        }
        Ok(())
    }

    /// Publishes what arrives until `deadline_ns` (CLOCK_MONOTONIC); without imports, sleeps.
    fn receive_until(&mut self, deadline_ns: u64) -> Result<(), BridgeError> {
        let Some(rx) = &self.arrivals else {
            sleep_until_ns(deadline_ns);
            return Ok(());
        };
        loop {
            let now = monotonic_ns();
            if now >= deadline_ns {
                return Ok(());
            }
            match rx.recv_timeout(Duration::from_nanos(deadline_ns - now)) {
                Ok(a) => self.imports[a.import].publish(&a)?,
                Err(RecvTimeoutError::Timeout) => return Ok(()),
                // the senders live in the subscribers' callbacks, which live as long as self
                Err(RecvTimeoutError::Disconnected) => {
                    sleep_until_ns(deadline_ns);
                    return Ok(());
                }
            }
        }
    }

    /// Logs peers that came or went; writes the ready file when the bridge first is ready.
    fn look_at_peers(&mut self, ready_file: Option<&PathBuf>) -> Result<(), BridgeError> {
        let now: Vec<_> = self.session.info().peers_zid().wait().collect();
        for p in now.iter().filter(|p| !self.peers.contains(p)) {
            tracing::info!(peer = %p, "peer bridge connected");
        }
        for p in self.peers.iter().filter(|p| !now.contains(p)) {
            tracing::warn!(peer = %p, "peer bridge lost");
        }
        self.peers = now;
        if self.ready {
            return Ok(());
        }
        let mut ready = self.imports.is_empty() || !self.peers.is_empty();
        for e in &self.exports {
            let matching = e
                .publisher
                .matching_status()
                .wait()
                .map_err(zenoh_err(format!("matching status of {}", e.key)))?
                .matching();
            ready &= matching;
        }
        if ready {
            self.ready = true;
            tracing::info!(peers = self.peers.len(), "bridge ready");
            if let Some(path) = ready_file {
                std::fs::write(path, "ready\n").map_err(|source| BridgeError::Ready {
                    path: path.clone(),
                    source,
                })?;
            }
        }
        Ok(())
    }

    fn done(&self) -> Done {
        Done {
            exported: self.exports.iter().map(|e| e.sent).sum(),
            tap_lost: self.exports.iter().map(|e| e.tap.lost()).sum(),
            imported: self.imports.iter().map(|i| i.received).sum(),
            before_first: self.imports.iter().map(|i| i.before_first).sum(),
            wire_lost: self.imports.iter().map(|i| i.lost).sum(),
            overflow: self.overflow.load(Ordering::Relaxed),
        }
    }
}

/// Runs the bridge until SIGINT/SIGTERM.
pub fn run(cli: &Cli) -> Result<Done, BridgeError> {
    let plan = check(cli)?;
    let mut p = Process::new(&cli.name, &cli.rt)?;
    let rt = p.runtime().clone();
    let mut bridge = Bridge::open(&rt, &plan, cli)?;
    tracing::info!(
        exports = ?plan.exports.iter().map(|c| c.path.as_str()).collect::<Vec<_>>(),
        imports = ?plan.imports.iter().map(|c| c.path.as_str()).collect::<Vec<_>>(),
        listen = ?cli.zenoh_listen,
        connect = ?cli.zenoh_connect,
        "bridge running"
    );
    let stop = p.stop_flag().clone();
    let period = plan.period_ns;
    let mut stats = CycleStats::new(handarm_runtime::STATS_WINDOW);
    let mut cdr = Vec::with_capacity(4096);
    let start = monotonic_ns();
    let mut next_poll = start;
    let mut next_check = start;
    let result = (|| {
        while !stop.is_set() {
            let now = monotonic_ns();
            if now >= next_poll {
                stats.lateness.record(now - next_poll);
                bridge.send_all(&mut cdr)?;
                stats.cycles += 1;
                next_poll += period;
                if next_poll <= now {
                    // polls missed while descheduled are not made up
                    next_poll = now + period;
                }
            }
            if now >= next_check {
                bridge.look_at_peers(cli.ready_file.as_ref())?;
                let tick = Tick {
                    k: stats.cycles,
                    t_ns: now,
                    dt_ns: period,
                    mode: ClockMode::Realtime,
                };
                p.supervise(&tick, &mut stats, period)?;
                next_check += CHECK_EVERY_NS;
            }
            bridge.receive_until(next_poll.min(next_check))?;
        }
        Ok::<_, BridgeError>(())
    })();
    let done = bridge.done();
    let cycles = stats.cycles;
    drop(bridge);
    result?;
    p.finish(
        period,
        RunSummary {
            cycles,
            overruns: 0,
            safe: None,
        },
    )?;
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cli(args: &[&str]) -> Cli {
        Cli::parse_from(std::iter::once("bridge").chain(args.iter().copied()))
    }

    #[test]
    fn the_stamp_is_the_arrival_less_the_senders_age_and_never_goes_back() {
        assert_eq!(restamp(1_000_000, 300, None), 999_700);
        assert_eq!(restamp(1_000_000, 300, Some(999_000)), 999_700);
        assert_eq!(restamp(1_000_000, 300, Some(999_700)), 999_701);
        assert_eq!(restamp(1_000_000, 300, Some(2_000_000)), 2_000_001);
        assert_eq!(restamp(100, 300, None), 0);
    }

    #[test]
    fn a_valid_command_line_resolves_and_makes_a_zenoh_config() {
        let c = cli(&[
            "--domain",
            "d1",
            "--zenoh-listen",
            "tcp/10.0.0.1:7447",
            "--export",
            "arm/joint_state,finger/1/tip_ref",
            "--import",
            "finger/1/tip_state",
        ]);
        let plan = check(&c).unwrap();
        assert_eq!(plan.exports.len(), 2);
        assert_eq!(plan.imports[0].msg, MsgType::FingertipState);
        assert_eq!(plan.period_ns, 200_000);
        // every key exists in Zenoh's config (insert_json5 refuses unknown ones)
        zenoh_config(&c).unwrap();
    }

    #[test]
    fn bad_command_lines_are_refused_naming_the_option_and_value() {
        let cases: &[(&[&str], &str)] = &[
            (&["--export", "arm/joint_state"], "no Zenoh endpoint"),
            (
                &[
                    "--zenoh-listen",
                    "udp/1.2.3.4:7447",
                    "--export",
                    "arm/joint_state",
                ],
                "--zenoh-listen udp/1.2.3.4:7447: not an endpoint",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/1.2.3.4",
                    "--export",
                    "arm/joint_state",
                ],
                "no :PORT",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/1.2.3.4:99999",
                    "--export",
                    "arm/joint_state",
                ],
                "the port is not a number",
            ),
            (&["--zenoh-connect", "tcp/h:1"], "nothing to carry"),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--clock",
                    "lockstep",
                    "--export",
                    "sim/truth",
                ],
                "--clock lockstep",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--rate",
                    "5",
                    "--export",
                    "sim/truth",
                ],
                "--rate 5",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--domain",
                    "a.b",
                    "--export",
                    "sim/truth",
                ],
                "a.b",
            ),
        ];
        for (args, want) in cases {
            let e = check(&cli(args)).unwrap_err().to_string();
            assert!(e.contains(want), "{args:?}: {e}");
        }
    }
}
