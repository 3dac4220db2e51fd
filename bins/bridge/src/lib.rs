//! handarm-bridge: carries catalog topics between the iceoryx2 domains of two hosts over
//! Zenoh, one bridge process per host (docs/DESIGN.md "Across hosts").
//!
//! - `--export TOPIC...`: the bridge taps each topic on this host ([`Tap`]: every sample, in
//!   order, never blocking the publisher) and puts each sample on the Zenoh key
//!   `handarm/<domain>/<path>` ([`Crossing::key`]).
//! - `--import TOPIC...`: the bridge subscribes to those keys and publishes each arriving
//!   sample on this host's topic through the runtime's [`Publisher`] (its own sequence
//!   numbers, from 0).
//! - `--exchange TOPIC...`: both on one topic (`system/estop`, which either host may raise).
//!   What the bridge published itself on the topic is never sent back (see [`Echoes`]).
//! - Topics are the catalog's ([`handarm_msgs::catalog::TOPICS`]), each named once over the
//!   three options.
//! - Zenoh: peer mode, TCP only (`--zenoh-listen tcp/ADDR:PORT` on one host,
//!   `--zenoh-connect tcp/ADDR:PORT` on the other), multicast scouting and gossip off, so a
//!   bridge meets exactly the peer it is told of; a silent peer is dropped after the lease
//!   ([`LEASE_MS`]). Samples go at real-time priority, with Zenoh's adaptive batching
//!   (messages share a batch only while the link or its send thread lags, so a late send
//!   thread delays samples instead of dropping them) and the priority's send queue at its
//!   largest; a link congested beyond that drops rather than blocks the bridge: newest
//!   wins, as in a subscriber's buffer. A bridge's own puts never reach its own subscribers
//!   (Zenoh locality `Remote` both ways).
//! - On the wire each sample is a [`wire`] frame: its CDR bytes with the payload's versioned
//!   type name, checked on arrival (a peer with another message version stops the bridge with
//!   an error naming the topic and both types), its age and the sender's send time.
//!
//! **The peer.** Every [`HEARTBEAT_NS`] a bridge pings on its control key
//! `handarm/<domain>/@bridge/<name>` and answers the peer's pings at once ([`clock`]). The
//! peer is the first other bridge heard there. Once heard, it must stay heard: silent for
//! [`LEASE_MS`] (no ping, no pong; Zenoh drops a silent peer after the same lease), the
//! bridge stops with [`BridgeError::PeerLost`] (exit code [`EXIT_PEER_LOST`]). Stopped by
//! SIGTERM/SIGINT, a bridge sends a bye on its control key before it leaves; a bridge that
//! receives its peer's bye ends its run too, with success ([`End::PeerEnded`]). A bridge
//! that never heard its peer keeps waiting (its launcher has its own timeout).
//!
//! **Time across hosts.** A stamp is CLOCK_MONOTONIC of the host that made it, and two hosts'
//! monotonic clocks share no origin. The heartbeats estimate the peer's clock offset with an
//! error bound (half the round trip of the best recent sample, both bridges' combined,
//! [`clock`]); the sending bridge puts into each frame its send time and the sample's age
//! (`send - stamp`, both on its clock), and the receiving bridge rewrites the stamp to the
//! sender's stamp mapped onto its own clock, `send - offset - age` ([`clock::restamp`]),
//! never later than the arrival less the age, never at or before the topic's previous stamp.
//! Before the first estimate the transit is unknown and the stamp is `arrival - age`. Every
//! stamp a process reads is on its own host's clock, and no freshness watchdog
//! ([`handarm_runtime::Input`]) compares two hosts' clocks.
//!
//! The loop: taps are drained every poll period (`--rate`, default [`POLL_HZ`]) on absolute
//! deadlines; between two polls the bridge waits on the arrivals, so an import is published
//! as soon as it arrives. Every [`CHECK_EVERY_NS`] it looks at the peer (logging one that
//! comes or goes) and publishes `status/<name>`. `--ready-file` is written once every export
//! has a subscriber on the peer and, if it imports, an offset estimate exists.
//! `--stats-file` gets what the bridge measured ([`stats`]) when it ends, however it ends.
//!
//! In lockstep (`--clock lockstep`) the bridges carry the tick barrier as well, and samples
//! keep their simulated stamps: see [`lockstep`].

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::time::Duration;

use clap::Parser;
use handarm_msgs::catalog::{AnyMsg, MsgType, MsgVisitor, Payload};
use handarm_msgs::{Header, ServiceNames, ros2};
use handarm_runtime::{
    AnyPublisher, AnyTap, Args, ClockMode, CycleStats, Process, RunSummary, Runtime, RuntimeError,
    TAP_BUFFER, Tick, monotonic_ns, sleep_until_ns,
};
use serde_json::json;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Locality;

pub mod clock;
mod error;
pub mod lockstep;
pub mod stats;
pub mod topics;
pub mod wire;

pub use clock::{Estimate, HEARTBEAT_NS, OffsetFilter, PeerEstimate};
pub use error::BridgeError;
pub use stats::Histogram;
pub use topics::{Crossing, KEY_PREFIX};
use wire::Control;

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
/// Zenoh lease, and the longest a heard peer may stay silent: ms (Zenoh's default is 10 s).
pub const LEASE_MS: u64 = 1_000;
/// How long a bridge that sent its bye waits for its peer to leave, ns: the bye is on the
/// wire before this bridge closes its session.
pub const BYE_LINGER_NS: u64 = 200_000_000;
/// Exit code of a bridge whose peer was lost ([`BridgeError::PeerLost`]); other errors exit
/// 1, bad command lines 2 (clap), an end by signal or by the peer's bye 0.
pub const EXIT_PEER_LOST: u8 = 3;
/// Longest `--name`, bytes (a process name's capacity).
pub const MAX_NAME: usize = handarm_msgs::FixedName::CAPACITY;

/// The `bridge` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "bridge",
    about = "Carries catalog topics between this host's handarm domain and a peer bridge's, \
             over Zenoh (TCP), restamping them onto the receiving host's clock",
    after_help = "Exit codes: 0 stopped by SIGTERM/SIGINT (a bye sent to the peer) or by the \
                  peer's bye; 1 an error; 2 a bad command line; 3 the peer was lost (heard, \
                  then silent for the 1 s lease without a bye)."
)]
pub struct Cli {
    /// The shared handarm arguments (`--rate`: the taps' poll rate, default 5000 Hz;
    /// `--clock realtime` only).
    #[command(flatten)]
    pub rt: Args,
    /// Process name (`status/<name>`, the control key `handarm/<domain>/@bridge/<name>`);
    /// give each host's bridge its own. 1..=32 of A-Z a-z 0-9 - _.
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
    /// Topics carried both ways (`system/estop`): tapped and sent, and received and
    /// published, never sending back what this bridge published. Space- or comma-separated.
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub exchange: Vec<String>,
    /// Written once every export has a subscriber on the peer and, if the bridge imports,
    /// the peer's clock offset is estimated.
    #[arg(long)]
    pub ready_file: Option<PathBuf>,
    /// JSON file written when the bridge ends (however it ends): per topic what crossed and
    /// its times, the heartbeat's round trips, the offset estimate and its bound, the peer.
    /// Its folder must exist.
    #[arg(long)]
    pub stats_file: Option<PathBuf>,
    /// Lockstep only: this host has no clock master, so the bridge is its board's master
    /// for these participants (names, comma- or space-separated), waiting for them before
    /// tick 0 and relaying the peer's ticks; without it, the bridge joins this host's
    /// lockstep run as one participant due every tick, standing in for the peer's.
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub expect: Vec<String>,
}

/// What a bridge carries (`--check`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    /// the topics sent to the peer
    pub exports: Vec<Crossing>,
    /// the topics received from the peer
    pub imports: Vec<Crossing>,
    /// the topics carried both ways
    pub exchanges: Vec<Crossing>,
    /// the domain's names
    pub names: ServiceNames,
    /// the poll period, ns
    pub period_ns: u64,
}

/// What a bridge carried, per direction (an exchanged topic counts in both).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Done {
    /// samples sent to the peer
    pub exported: u64,
    /// samples of exported topics the taps lost (drained too late, or published before the
    /// tap connected)
    pub tap_lost: u64,
    /// samples of exchanged topics not sent back: this bridge had published them
    pub echoes: u64,
    /// samples received and published here
    pub imported: u64,
    /// frames the peer sent before this bridge received its first of the key (start-up)
    pub before_first: u64,
    /// frames lost between the first received one and the last (gaps in frame numbers)
    pub wire_lost: u64,
    /// arrivals dropped because the bridge's queue was full
    pub overflow: u64,
}

/// How a run that did not fail ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum End {
    /// SIGTERM/SIGINT: the bridge sent its bye.
    Stopped,
    /// The peer, named, sent its bye.
    PeerEnded(String),
}

/// What [`run`] returns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// what was carried
    pub done: Done,
    /// how it ended
    pub end: End,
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

fn check_stats_file(path: &Path) -> Result<(), BridgeError> {
    let err = |why: String| BridgeError::StatsFile {
        path: path.to_owned(),
        why,
    };
    if path.file_name().is_none() {
        return Err(err(
            "names no file (give a file in an existing folder)".into()
        ));
    }
    if path.is_dir() {
        return Err(err("is a folder; give a file in an existing folder".into()));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(err(format!(
            "its folder {} does not exist; the file is written at exit into an existing folder",
            dir.display()
        )));
    }
    Ok(())
}

/// Checks the command line and resolves the topics; nothing joins the domain.
pub fn check(cli: &Cli) -> Result<Plan, BridgeError> {
    let rate = cli.rt.rate_or(POLL_HZ);
    if cli.rt.clock == ClockMode::Lockstep {
        // the proxy is due every tick and the relay's board ticks with the peer's
        let tick_hz = 1e9 / cli.rt.tick_ns() as f64;
        if (rate - tick_hz).abs() > 1e-9 * tick_hz {
            return Err(BridgeError::LockstepRate { rate, tick_hz });
        }
    } else if !cli.expect.is_empty() {
        return Err(BridgeError::ExpectInRealTime {
            value: cli.expect.join(","),
        });
    }
    if !(MIN_POLL_HZ..=MAX_POLL_HZ).contains(&rate) {
        return Err(BridgeError::Rate {
            rate,
            min: MIN_POLL_HZ,
            max: MAX_POLL_HZ,
        });
    }
    let names = ServiceNames::new(&cli.rt.domain).map_err(RuntimeError::from)?;
    let n = &cli.name;
    if n.is_empty()
        || n.len() > MAX_NAME
        || !n
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(BridgeError::Name { value: n.clone() });
    }
    if cli.zenoh_listen.is_empty() && cli.zenoh_connect.is_empty() {
        return Err(BridgeError::NoEndpoint);
    }
    for v in &cli.zenoh_listen {
        endpoint("zenoh-listen", v)?;
    }
    for v in &cli.zenoh_connect {
        endpoint("zenoh-connect", v)?;
    }
    if let Some(path) = &cli.stats_file {
        check_stats_file(path)?;
    }
    let t = topics::resolve_all(&cli.export, &cli.import, &cli.exchange)?;
    if t.exports.is_empty() && t.imports.is_empty() && t.exchanges.is_empty() {
        return Err(BridgeError::NothingToCarry);
    }
    Ok(Plan {
        exports: t.exports,
        imports: t.imports,
        exchanges: t.exchanges,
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

/// The samples a bridge published on an exchanged topic that its tap has not handed back
/// yet, as CDR bytes with the header the publisher gave them.
///
/// The bridge taps the topic it publishes on, so its tap sees its own samples too, and
/// must not send them back to the host they came from. iceoryx2's sample header knows the
/// publishing port, but the runtime's [`AnyTap`] hands out the payload only; so the bridge
/// remembers what it published: the payload with the header its publisher stamped on it
/// (`seq`, the publisher's count from 0, and the stamp), byte for byte. A tapped sample
/// equal to one of them is the bridge's own: another publisher's sample would need the same
/// sequence number, the same stamp to the ns and the same payload. Bytes, not `PartialEq`, so
/// a NaN in a payload still matches itself. [`TAP_BUFFER`] of them at most: the tap holds no
/// more, so an older one can no longer come back.
#[derive(Debug, Default)]
pub struct Echoes {
    published: VecDeque<Vec<u8>>,
}

impl Echoes {
    /// Remembers a published sample's CDR bytes.
    pub fn remember(&mut self, cdr: Vec<u8>) {
        if self.published.len() == TAP_BUFFER {
            self.published.pop_front();
        }
        self.published.push_back(cdr);
    }

    /// Whether `cdr` is a sample this bridge published (then it is forgotten: it comes back
    /// once).
    pub fn take(&mut self, cdr: &[u8]) -> bool {
        match self.published.iter().position(|p| p == cdr) {
            Some(i) => {
                self.published.remove(i);
                true
            }
            None => false,
        }
    }
}

/// `msg` with its header replaced, as a publisher writes it.
pub(crate) struct WithHeader(pub(crate) AnyMsg, pub(crate) Header);

impl MsgVisitor for WithHeader {
    type Output = Option<AnyMsg>;
    fn visit<T: Payload>(self) -> Option<AnyMsg> {
        let mut v = T::from_any(&self.0)?;
        *v.header_mut() = self.1;
        Some(v.into())
    }
}

/// An exported topic: its tap and its Zenoh publisher.
struct Export {
    path: String,
    key: String,
    tap: Box<dyn AnyTap>,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// the import of the same topic, if it is exchanged
    exchanged_with: Option<usize>,
    sent: u64,
    echoes: u64,
    /// the tap's `now - stamp` at send: publisher to bridge on this host
    local_age: Histogram,
}

impl Export {
    /// Sends every sample the tap holds, oldest first, but those in `echoes`.
    fn send(
        &mut self,
        cdr: &mut Vec<u8>,
        frame: &mut Vec<u8>,
        mut echoes: Option<&mut Echoes>,
    ) -> Result<usize, BridgeError> {
        let mut failed = None;
        let (key, publisher) = (&self.key, &self.publisher);
        let (sent, skipped, local_age) = (&mut self.sent, &mut self.echoes, &mut self.local_age);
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
            if let Some(e) = echoes.as_deref_mut()
                && e.take(cdr)
            {
                *skipped += 1;
                return;
            }
            let send_ns = monotonic_ns();
            let age = send_ns.saturating_sub(m.header().stamp_ns);
            local_age.record(age);
            wire::encode(*sent, send_ns, age, m.msg_type().type_name(), cdr, frame);
            match publisher.put(frame.as_slice()).wait() {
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
    path: String,
    key: String,
    msg: MsgType,
    sink: Box<dyn AnyPublisher>,
    /// what it published, if the topic is exchanged
    echoes: Option<Echoes>,
    /// the frame number expected next (None before the first)
    next: Option<u64>,
    last_stamp: Option<u64>,
    /// samples published so far: the next sample's `seq`
    received: u64,
    before_first: u64,
    lost: u64,
    /// samples restamped before the first offset estimate
    before_offset: u64,
    /// arrival - the sender's stamp mapped onto this clock
    hop: Histogram,
}

/// What arrived.
enum What {
    /// a frame of the import of this index
    Data(usize),
    /// a control frame of the bridge of this name
    Control(String),
}

/// One frame as Zenoh's receiving thread handed it over.
struct Arrival {
    what: What,
    at_ns: u64,
    bytes: Vec<u8>,
}

impl Import {
    fn publish(
        &mut self,
        at_ns: u64,
        bytes: &[u8],
        estimate: Option<Estimate>,
        bound_max: &mut u64,
    ) -> Result<(), BridgeError> {
        let f = wire::decode(bytes).map_err(|why| BridgeError::Frame {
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
        let (stamp, mapped) = clock::restamp(
            at_ns,
            f.send_ns,
            f.age_ns,
            estimate.map(|e| e.offset_ns),
            self.last_stamp,
        );
        match (mapped, estimate) {
            (Some(m), Some(e)) => {
                self.hop.record(at_ns - m);
                *bound_max = (*bound_max).max(e.bound_ns);
            }
            _ => self.before_offset += 1,
        }
        self.last_stamp = Some(stamp);
        self.sink.publish_any(stamp, &msg)?;
        if let Some(echoes) = &mut self.echoes {
            let header = Header {
                seq: self.received,
                stamp_ns: stamp,
            };
            let as_published = self.msg.visit(WithHeader(msg, header));
            let mut cdr = Vec::with_capacity(f.cdr.len());
            if let Some(m) = as_published
                && ros2::encode(&m, &mut cdr).is_ok()
            {
                echoes.remember(cdr);
            }
        }
        self.received += 1;
        Ok(())
    }
}

/// The peer bridge, once heard.
struct Peer {
    name: String,
    last_heard_ns: u64,
}

/// The bridge's ports and session.
struct Bridge {
    name: String,
    names: ServiceNames,
    exports: Vec<Export>,
    imports: Vec<Import>,
    arrivals: Receiver<Arrival>,
    overflow: Arc<AtomicU64>,
    // the subscribers stay declared while the bridge lives
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    control_key: String,
    control: zenoh::pubsub::Publisher<'static>,
    session: zenoh::Session,
    zenoh_peers: Vec<zenoh::session::ZenohId>,
    peer: Option<Peer>,
    /// other bridges heard on the domain's control keys (ignored, logged once)
    strangers: Vec<String>,
    clock: OffsetFilter,
    /// the peer's own estimate, from its last pong
    peer_estimate: Option<PeerEstimate>,
    pings: u64,
    rtt: Histogram,
    /// the largest bound of an estimate a stamp was mapped with
    bound_max: u64,
    ready: bool,
    control_buf: Vec<u8>,
}

impl Bridge {
    fn open(rt: &Runtime, plan: &Plan, cli: &Cli) -> Result<Self, BridgeError> {
        let names = &plan.names;
        let exported: Vec<&Crossing> = plan.exports.iter().chain(&plan.exchanges).collect();
        let imported: Vec<&Crossing> = plan.imports.iter().chain(&plan.exchanges).collect();
        // the iceoryx2 side first: a bad domain fails before any network port opens
        let mut taps = Vec::with_capacity(exported.len());
        for c in &exported {
            let service = names.custom(&c.path);
            taps.push(rt.any_tap(c.msg, &service)?);
        }
        let mut sinks = Vec::with_capacity(imported.len());
        for c in &imported {
            let service = names.custom(&c.path);
            sinks.push(rt.any_publisher(c.msg, &service)?);
        }
        let session = zenoh::open(zenoh_config(cli)?)
            .wait()
            .map_err(zenoh_err("opening the session"))?;
        let mut exports = Vec::with_capacity(taps.len());
        for (c, tap) in exported.iter().zip(taps) {
            let key = c.key(names);
            let publisher = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .allowed_destination(Locality::Remote)
                .wait()
                .map_err(zenoh_err(format!("publisher on {key}")))?;
            let exchanged_with = imported.iter().position(|i| i.path == c.path);
            exports.push(Export {
                path: c.path.clone(),
                key,
                tap,
                publisher,
                exchanged_with,
                sent: 0,
                echoes: 0,
                local_age: Histogram::default(),
            });
        }
        let overflow = Arc::new(AtomicU64::new(0));
        let (tx, rx) = std::sync::mpsc::sync_channel::<Arrival>(ARRIVAL_QUEUE);
        let mut imports = Vec::with_capacity(sinks.len());
        let mut subscribers = Vec::with_capacity(sinks.len() + 1);
        for (i, (c, sink)) in imported.iter().zip(sinks).enumerate() {
            let key = c.key(names);
            let (tx, overflow): (SyncSender<Arrival>, _) = (tx.clone(), overflow.clone());
            let sub = session
                .declare_subscriber(key.clone())
                .allowed_origin(Locality::Remote)
                .callback(move |sample| {
                    let a = Arrival {
                        what: What::Data(i),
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
            let exchanged = plan.exchanges.iter().any(|x| x.path == c.path);
            imports.push(Import {
                path: c.path.clone(),
                key,
                msg: c.msg,
                sink,
                echoes: exchanged.then(Echoes::default),
                next: None,
                last_stamp: None,
                received: 0,
                before_first: 0,
                lost: 0,
                before_offset: 0,
                hop: Histogram::default(),
            });
        }
        // the control frames of every bridge of the domain (but this one's)
        let controls = topics::control_keys(names);
        let ctl_names = names.clone();
        let (ctl_tx, ctl_overflow) = (tx, overflow.clone());
        let sub = session
            .declare_subscriber(controls.clone())
            .allowed_origin(Locality::Remote)
            .callback(move |sample| {
                let at_ns = monotonic_ns();
                let Some(sender) = topics::control_sender(&ctl_names, sample.key_expr().as_str())
                else {
                    return;
                };
                let a = Arrival {
                    what: What::Control(sender.to_owned()),
                    at_ns,
                    bytes: sample.payload().to_bytes().into_owned(),
                };
                if ctl_tx.try_send(a).is_err() {
                    ctl_overflow.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(zenoh_err(format!("subscriber on {controls}")))?;
        subscribers.push(sub);
        let control_key = topics::control_key(names, &cli.name);
        let control = session
            .declare_publisher(control_key.clone())
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::RealTime)
            .express(true)
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(zenoh_err(format!("publisher on {control_key}")))?;
        Ok(Self {
            name: cli.name.clone(),
            names: names.clone(),
            exports,
            arrivals: rx,
            imports,
            overflow,
            _subscribers: subscribers,
            control_key,
            control,
            session,
            zenoh_peers: Vec::new(),
            peer: None,
            strangers: Vec::new(),
            clock: OffsetFilter::default(),
            peer_estimate: None,
            pings: 0,
            rtt: Histogram::default(),
            bound_max: 0,
            ready: false,
            control_buf: Vec::with_capacity(64),
        })
    }

    fn send_all(&mut self, cdr: &mut Vec<u8>, frame: &mut Vec<u8>) -> Result<(), BridgeError> {
        for e in &mut self.exports {
            let echoes = e
                .exchanged_with
                .and_then(|i| self.imports[i].echoes.as_mut());
            e.send(cdr, frame, echoes)?;
        }
        Ok(())
    }

    fn put_control(&mut self, c: &Control) -> Result<(), BridgeError> {
        c.encode(&mut self.control_buf);
        self.control
            .put(self.control_buf.as_slice())
            .wait()
            .map_err(zenoh_err(format!("put on {}", self.control_key)))
    }

    /// The offset estimate in use at `now_ns`: this bridge's and the peer's combined
    /// ([`clock::combine`]).
    fn estimate(&self, now_ns: u64) -> Option<Estimate> {
        clock::combine(self.clock.estimate(now_ns), self.peer_estimate, now_ns)
    }

    /// Sends a heartbeat.
    fn ping(&mut self) -> Result<(), BridgeError> {
        self.pings += 1;
        self.put_control(&Control::Ping { t0: monotonic_ns() })
    }

    /// Handles one arrival; `Some` when the peer said bye.
    fn handle(&mut self, a: Arrival) -> Result<Option<End>, BridgeError> {
        let sender = match a.what {
            What::Data(i) => {
                let estimate = self.estimate(a.at_ns);
                self.imports[i].publish(a.at_ns, &a.bytes, estimate, &mut self.bound_max)?;
                return Ok(None);
            }
            What::Control(sender) => sender,
        };
        let c = Control::decode(&a.bytes).map_err(|why| BridgeError::Frame {
            key: topics::control_key(&self.names, &sender),
            why,
        })?;
        if sender == self.name {
            return Err(BridgeError::SameName { name: sender });
        }
        match &mut self.peer {
            None => {
                tracing::info!(peer = sender, "peer bridge {sender} heard");
                self.peer = Some(Peer {
                    name: sender.clone(),
                    last_heard_ns: a.at_ns,
                });
            }
            Some(p) if p.name == sender => p.last_heard_ns = p.last_heard_ns.max(a.at_ns),
            Some(p) => {
                if !self.strangers.contains(&sender) {
                    tracing::warn!(
                        peer = p.name,
                        other = sender,
                        "another bridge {sender} in the domain, ignored: this bridge's peer is {}",
                        p.name
                    );
                    self.strangers.push(sender);
                }
                return Ok(None);
            }
        }
        match c {
            Control::Ping { t0 } => {
                let t1 = a.at_ns;
                // its own estimate only: the peer combines it with its own
                let estimate = self.clock.estimate(t1).map(|e| (e.offset_ns, e.bound_ns));
                let t2 = monotonic_ns();
                self.put_control(&Control::Pong {
                    t0,
                    t1,
                    t2,
                    estimate,
                    to: sender,
                })?;
            }
            Control::Pong {
                t0,
                t1,
                t2,
                estimate,
                to,
            } if to == self.name => {
                if let Some(s) = clock::Sample::new(t0, t1, t2, a.at_ns) {
                    self.rtt.record(s.rtt_ns);
                    self.clock.add(s);
                }
                if let Some((offset_ns, bound_ns)) = estimate {
                    self.peer_estimate = Some(PeerEstimate {
                        offset_ns,
                        bound_ns,
                        at_ns: a.at_ns,
                    });
                }
            }
            Control::Pong { .. } => {}
            Control::Bye => {
                tracing::info!(peer = sender, "peer {sender} ended the run");
                return Ok(Some(End::PeerEnded(sender)));
            }
        }
        Ok(None)
    }

    /// Handles what arrives until `deadline_ns` (CLOCK_MONOTONIC); `Some` when the peer said
    /// bye.
    fn receive_until(&mut self, deadline_ns: u64) -> Result<Option<End>, BridgeError> {
        loop {
            let now = monotonic_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            match self
                .arrivals
                .recv_timeout(Duration::from_nanos(deadline_ns - now))
            {
                Ok(a) => {
                    if let Some(end) = self.handle(a)? {
                        return Ok(Some(end));
                    }
                }
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                // the senders live in the subscribers' callbacks, which live as long as self
                Err(RecvTimeoutError::Disconnected) => {
                    sleep_until_ns(deadline_ns);
                    return Ok(None);
                }
            }
        }
    }

    /// Handles what already arrived, then fails if the peer, once heard, was silent for
    /// [`LEASE_MS`].
    fn check_peer(&mut self) -> Result<Option<End>, BridgeError> {
        while let Ok(a) = self.arrivals.try_recv() {
            if let Some(end) = self.handle(a)? {
                return Ok(Some(end));
            }
        }
        let now = monotonic_ns();
        if let Some(p) = &self.peer {
            let silent_ms = now.saturating_sub(p.last_heard_ns) / 1_000_000;
            if silent_ms >= LEASE_MS {
                tracing::error!(peer = p.name, silent_ms, "peer {} lost", p.name);
                return Err(BridgeError::PeerLost {
                    peer: p.name.clone(),
                    how: format!("no heartbeat for {silent_ms} ms"),
                    silent_ms,
                });
            }
            // a connection closed by the peer's host (its process died, its machine went
            // down cleanly) is known at once; a silent link only after the lease
            let connected = self.session.info().peers_zid().wait().next().is_some();
            if !connected {
                tracing::error!(
                    peer = p.name,
                    silent_ms,
                    "peer {} lost: connection closed",
                    p.name
                );
                return Err(BridgeError::PeerLost {
                    peer: p.name.clone(),
                    how: "its connection closed".into(),
                    silent_ms,
                });
            }
        }
        Ok(None)
    }

    /// Logs Zenoh peers that came or went; writes the ready file when the bridge first is
    /// ready.
    fn look_at_peers(&mut self, ready_file: Option<&PathBuf>) -> Result<(), BridgeError> {
        let now: Vec<_> = self.session.info().peers_zid().wait().collect();
        for p in now.iter().filter(|p| !self.zenoh_peers.contains(p)) {
            tracing::info!(zid = %p, "peer connected");
        }
        for p in self.zenoh_peers.iter().filter(|p| !now.contains(p)) {
            tracing::warn!(zid = %p, "peer disconnected");
        }
        self.zenoh_peers = now;
        if self.ready {
            return Ok(());
        }
        let mut ready = self.imports.is_empty() || self.clock.estimate(monotonic_ns()).is_some();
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
            tracing::info!(peers = self.zenoh_peers.len(), "bridge ready");
            if let Some(path) = ready_file {
                std::fs::write(path, "ready\n").map_err(|source| BridgeError::Ready {
                    path: path.clone(),
                    source,
                })?;
            }
        }
        Ok(())
    }

    /// Sends the bye, then waits up to [`BYE_LINGER_NS`] for a heard peer to leave.
    fn bye(&mut self) -> Result<(), BridgeError> {
        let mut bytes = Vec::new();
        Control::Bye.encode(&mut bytes);
        self.session
            .put(self.control_key.clone(), bytes)
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(zenoh_err(format!("bye on {}", self.control_key)))?;
        tracing::info!("bye sent");
        if self.peer.is_none() {
            return Ok(());
        }
        let deadline = monotonic_ns() + BYE_LINGER_NS;
        let mut next = monotonic_ns();
        while next < deadline {
            if self.session.info().peers_zid().wait().next().is_none() {
                break;
            }
            next += 10_000_000;
            sleep_until_ns(next.min(deadline));
        }
        Ok(())
    }

    fn done(&self) -> Done {
        Done {
            exported: self.exports.iter().map(|e| e.sent).sum(),
            tap_lost: self.exports.iter().map(|e| e.tap.lost()).sum(),
            echoes: self.exports.iter().map(|e| e.echoes).sum(),
            imported: self.imports.iter().map(|i| i.received).sum(),
            before_first: self.imports.iter().map(|i| i.before_first).sum(),
            wire_lost: self.imports.iter().map(|i| i.lost).sum(),
            overflow: self.overflow.load(Ordering::Relaxed),
        }
    }

    /// The `--stats-file` document.
    fn stats(&self, ended: &str) -> serde_json::Value {
        let now = monotonic_ns();
        let estimate = self.estimate(now);
        let own = self.clock.estimate(now);
        let peer = self.peer_estimate;
        let exchanged = |path: &str| {
            self.exports
                .iter()
                .any(|e| e.exchanged_with.is_some() && e.path == path)
        };
        json!({
            "bridge": self.name,
            "peer": self.peer.as_ref().map(|p| p.name.as_str()),
            "ended": ended,
            "heartbeat": {
                "period_ms": HEARTBEAT_NS / 1_000_000,
                "pings_sent": self.pings,
                "rtt_us": self.rtt.json_us(),
                "offset_ns": estimate.map(|e| e.offset_ns),
                "offset_bound_ns": estimate.map(|e| e.bound_ns),
                "own_offset_ns": own.map(|e| e.offset_ns),
                "own_offset_bound_ns": own.map(|e| e.bound_ns),
                "peer_offset_ns": peer.map(|e| e.offset_ns),
                "peer_offset_bound_ns": peer.map(|e| e.bound_at(now)),
                "restamp_bound_max_ns": self.bound_max,
            },
            "exports": self.exports.iter().map(|e| json!({
                "topic": e.path,
                "exchanged": e.exchanged_with.is_some(),
                "sent": e.sent,
                "tap_lost": e.tap.lost(),
                "echoes_not_sent": e.echoes,
                "local_age_us": e.local_age.json_us(),
            })).collect::<Vec<_>>(),
            "imports": self.imports.iter().map(|i| json!({
                "topic": i.path,
                "exchanged": exchanged(&i.path),
                "received": i.received,
                "lost": i.lost,
                "before_first": i.before_first,
                "before_offset": i.before_offset,
                "hop_us": i.hop.json_us(),
            })).collect::<Vec<_>>(),
            "overflow": self.overflow.load(Ordering::Relaxed),
        })
    }
}

/// How a bridge ended, as its statistics file says (`ended`).
pub(crate) fn ended_word(result: &Result<End, BridgeError>) -> &'static str {
    match result {
        Ok(End::Stopped) => "stopped",
        Ok(End::PeerEnded(_)) => "peer_ended",
        Err(BridgeError::PeerLost { .. }) => "peer_lost",
        Err(_) => "error",
    }
}

/// Writes `--stats-file`, if given, however the bridge ended.
pub(crate) fn write_stats(cli: &Cli, report: &serde_json::Value) -> Result<(), BridgeError> {
    let Some(path) = &cli.stats_file else {
        return Ok(());
    };
    let text = serde_json::to_string_pretty(report).unwrap_or_default() + "\n";
    std::fs::write(path, text).map_err(|e| BridgeError::StatsFile {
        path: path.clone(),
        why: format!("cannot be written: {e}"),
    })
}

/// Runs the bridge until SIGINT/SIGTERM (then it sends its bye), the peer's bye, or the
/// peer's loss ([`BridgeError::PeerLost`]).
pub fn run(cli: &Cli) -> Result<Outcome, BridgeError> {
    let plan = check(cli)?;
    if cli.rt.clock == ClockMode::Lockstep {
        let role = if cli.expect.is_empty() {
            lockstep::Role::Proxy
        } else {
            lockstep::Role::Relay {
                expect: cli.expect.clone(),
            }
        };
        return lockstep::run(cli, &plan, &role);
    }
    let mut p = Process::new(&cli.name, &cli.rt)?;
    let rt = p.runtime().clone();
    let mut bridge = Bridge::open(&rt, &plan, cli)?;
    let paths = |v: &[Crossing]| v.iter().map(|c| c.path.clone()).collect::<Vec<_>>();
    tracing::info!(
        exports = ?paths(&plan.exports),
        imports = ?paths(&plan.imports),
        exchanges = ?paths(&plan.exchanges),
        listen = ?cli.zenoh_listen,
        connect = ?cli.zenoh_connect,
        "bridge running"
    );
    let stop = p.stop_flag().clone();
    let period = plan.period_ns;
    let mut stats = CycleStats::new(handarm_runtime::STATS_WINDOW);
    let mut cdr = Vec::with_capacity(4096);
    let mut frame = Vec::with_capacity(4096);
    let start = monotonic_ns();
    let mut next_poll = start;
    let mut next_check = start;
    let mut next_ping = start;
    let result = (|| {
        while !stop.is_set() {
            let now = monotonic_ns();
            if now >= next_poll {
                stats.lateness.record(now - next_poll);
                bridge.send_all(&mut cdr, &mut frame)?;
                stats.cycles += 1;
                next_poll += period;
                if next_poll <= now {
                    // polls missed while descheduled are not made up
                    next_poll = now + period;
                }
            }
            if now >= next_ping {
                bridge.ping()?;
                next_ping += HEARTBEAT_NS;
                if next_ping <= now {
                    next_ping = now + HEARTBEAT_NS;
                }
            }
            if now >= next_check {
                if let Some(end) = bridge.check_peer()? {
                    return Ok(end);
                }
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
            if let Some(end) = bridge.receive_until(next_poll.min(next_check).min(next_ping))? {
                return Ok(end);
            }
        }
        bridge.bye()?;
        Ok::<_, BridgeError>(End::Stopped)
    })();
    let done = bridge.done();
    let report = bridge.stats(ended_word(&result));
    let cycles = stats.cycles;
    drop(bridge);
    let written = write_stats(cli, &report);
    let end = result?;
    written?;
    p.finish(
        period,
        RunSummary {
            cycles,
            overruns: 0,
            safe: None,
        },
    )?;
    Ok(Outcome { done, end })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cli(args: &[&str]) -> Cli {
        Cli::parse_from(std::iter::once("bridge").chain(args.iter().copied()))
    }

    #[test]
    fn a_bridge_knows_its_own_samples_by_their_bytes_and_each_comes_back_once() {
        let mut e = Echoes::default();
        let m = handarm_msgs::EStop {
            cause: 1,
            ..Default::default()
        };
        let mine = |seq, stamp_ns| {
            let mut cdr = Vec::new();
            let any = MsgType::EStop
                .visit(WithHeader(m.into(), Header { seq, stamp_ns }))
                .unwrap();
            ros2::encode(&any, &mut cdr).unwrap();
            cdr
        };
        e.remember(mine(0, 100));
        e.remember(mine(1, 200));
        // another publisher's sample: same payload, its own seq or stamp
        assert!(!e.take(&mine(0, 101)));
        assert!(!e.take(&mine(5, 200)));
        assert!(e.take(&mine(1, 200)));
        assert!(!e.take(&mine(1, 200)), "comes back once");
        assert!(e.take(&mine(0, 100)));
        // a NaN payload still matches itself
        let mut js = handarm_msgs::ArmJointState::default();
        js.q[0] = f64::NAN;
        let mut cdr = Vec::new();
        ros2::encode(&AnyMsg::from(js), &mut cdr).unwrap();
        e.remember(cdr.clone());
        assert!(e.take(&cdr));
        // no more than the tap can hold
        for i in 0..TAP_BUFFER as u64 + 1 {
            e.remember(mine(i, i));
        }
        assert!(!e.take(&mine(0, 0)));
        assert!(e.take(&mine(1, 1)));
    }

    #[test]
    fn the_help_states_the_exit_codes_and_the_lease_the_bridge_uses() {
        use clap::CommandFactory;
        let help = Cli::command().get_after_help().unwrap().to_string();
        assert!(
            help.contains(&format!("{EXIT_PEER_LOST} the peer was lost")),
            "{help}"
        );
        assert!(
            help.contains(&format!("for the {} s lease", LEASE_MS / 1000)),
            "{help}"
        );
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
            "--exchange",
            "system/estop",
            "--stats-file",
            "/tmp/bridge-stats.json",
        ]);
        let plan = check(&c).unwrap();
        assert_eq!(plan.exports.len(), 2);
        assert_eq!(plan.exchanges[0].msg, MsgType::EStop);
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
                    "--name",
                    "a/b",
                    "--export",
                    "sim/truth",
                ],
                "--name \"a/b\": a bridge's name is 1..=32 characters of A-Z a-z 0-9 - _",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--stats-file",
                    "/nonexistent-folder/s.json",
                    "--export",
                    "sim/truth",
                ],
                "--stats-file /nonexistent-folder/s.json: its folder /nonexistent-folder does \
                 not exist",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--stats-file",
                    "/tmp",
                    "--export",
                    "sim/truth",
                ],
                "--stats-file /tmp: is a folder",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--exchange",
                    "system/estop",
                    "--export",
                    "system/estop",
                ],
                "--exchange system/estop: already given with --export",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--clock",
                    "lockstep",
                    "--export",
                    "sim/truth",
                ],
                "--rate 5000: in lockstep the bridge runs at the tick rate (10000 Hz)",
            ),
            (
                &[
                    "--zenoh-connect",
                    "tcp/h:1",
                    "--expect",
                    "llc-arm",
                    "--export",
                    "sim/truth",
                ],
                "--expect llc-arm: a real-time bridge has no lockstep participants",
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
