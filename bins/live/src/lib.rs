//! live: serves a running handarm system over Foxglove's WebSocket protocol (subprotocol
//! `foxglove.websocket.v1`), so that the Foxglove app (or any client of the protocol)
//! watches the robot while it moves: open connection, `ws://HOST:PORT`.
//!
//! What it serves (docs/DESIGN.md, "Live view"):
//! - every data topic of the msgs [`catalog`](handarm_msgs::catalog), named as in the
//!   recording (`/arm/joint_state`, `/status/<process>`, ...), as JSON (the payloads' serde
//!   encoding) with a JSON Schema per payload type ([`schema`]);
//! - the robot view of the recording, built by the recorder's own code
//!   ([`handarm_recorder::view`]): `/tf` (`foxglove.FrameTransform`, forward kinematics of
//!   every URDF joint, and the object), `/scene` (`foxglove.SceneUpdate`) and
//!   `/robot_description` (the URDF for Foxglove's URDF layer), with Foxglove's published
//!   schemas.
//!
//! Each cycle (`--rate`, default [`DEFAULT_RATE_HZ`], on absolute wall-clock deadlines in
//! every clock mode) it drains its taps and sends each topic's newest sample, if it has not
//! sent it yet, to the clients subscribed to it, and `/tf` at the newest joint values and
//! object pose: a viewer's rate, decimated from the controllers' rates (every sample of a
//! run is in the recording). A message's log time is its stamp plus the recording's log-time
//! offset ([`handarm_recorder::log_time_offset_ns`] of `--run-clock`), so a live view and a
//! recording of one run show the same times. `/scene` and `/robot_description` are sent once
//! a second and at once when a client subscribes to them.
//!
//! It never slows a controller:
//! - it reads through taps, which never block a publisher (a tap drained late drops its
//!   oldest samples; only the newest is wanted here);
//! - in lockstep it is not a participant: it runs on the wall clock beside the lockstep
//!   run (the launcher starts it with `--clock realtime`), so simulated time never waits
//!   for it;
//! - every thread of the process serves under `SCHED_IDLE`, as the recorder's do: the
//!   WebSocket server's threads from their start, the main thread once the server is ready
//!   (the start-up runs at normal priority, before the controllers start, so that a busy
//!   machine cannot starve it past the launcher's readiness wait);
//! - JSON is encoded only for topics a client subscribes to;
//! - each client has its own bounded queue of [`BACKLOG`] messages (the Foxglove SDK's
//!   WebSocket server): a client that stalls loses its oldest messages, a client that
//!   disconnects is forgotten; neither holds up the cycle, which only enqueues.
//!
//! Subprotocols: the SDK's server listens on a loopback port behind a [`front`] on the
//! address given, which lets a client that offers only the protocol's original name
//! `foxglove.websocket.v1` (the specification's, and its published client library's) in as
//! well as one that offers the SDK's `foxglove.sdk.v1` (the Foxglove app).
//!
//! Readiness: once the server listens and every tap is open it writes
//! `<run-dir>/live.ready` ([`READY_FILE`]) when given `--run-dir`.

use std::net::{SocketAddr, TcpListener, ToSocketAddrs};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema};
use handarm_msgs::catalog::{AnyMsg, MsgType};
use handarm_recorder::schema::{
    FRAME_TRANSFORM, SCENE_UPDATE, frame_transform_schema, scene_update_schema,
};
use handarm_recorder::view::{
    self, ROBOT_DESCRIPTION_TOPIC, RobotView, SCENE_TOPIC, STRING_SCHEMA, TF_TOPIC,
};
use handarm_recorder::writer::{Priority, lower_priority};
use handarm_runtime::{AnyTap, Args, ClockMode, Flow, LogFormat, Process, Runtime, RuntimeError};

mod error;
pub mod front;
pub mod schema;

pub use error::LiveError;
use schema::{MESSAGE_ENCODING, SCHEMA_ENCODING, payload_schema};

/// Process name: `status/live`, log.
pub const PROCESS_NAME: &str = "live";
/// Default send rate, Hz.
pub const DEFAULT_RATE_HZ: f64 = 30.0;
/// Allowed send rates, Hz.
pub const RATE_HZ: (f64, f64) = (1.0, 1000.0);
/// Default per-client queue, messages (one cycle sends about 90: 60 topics and 24
/// transforms, when a client subscribes to everything).
pub const DEFAULT_BACKLOG: usize = 1024;
/// Allowed per-client queue lengths, messages.
pub const BACKLOG: (usize, usize) = (16, 1 << 20);
/// Written into `--run-dir` once the server listens and every tap is open.
pub const READY_FILE: &str = "live.ready";
/// How often `/scene` and `/robot_description` are sent again, s of the wall clock.
pub const STATIC_PERIOD_S: f64 = 1.0;
/// The WebSocket server's name in its `serverInfo`.
pub const SERVER_NAME: &str = "handarm";

/// The `live` command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "live",
    about = "Serves every topic of a running handarm system over Foxglove's WebSocket protocol"
)]
pub struct Cli {
    /// Where to listen, HOST:PORT (`127.0.0.1:8765`, `0.0.0.0:8765`, `[::1]:8765`).
    #[arg(long)]
    pub listen: String,
    /// Domain of the run.
    #[arg(long, default_value = handarm_msgs::ServiceNames::DEFAULT_DOMAIN)]
    pub domain: String,
    /// This process's own loop clock: always `realtime` (the wall clock), also beside a
    /// lockstep run (`--run-clock` says how the run's stamps read).
    #[arg(long, value_enum, default_value_t = ClockMode::Realtime)]
    pub clock: ClockMode,
    /// Send rate, Hz: each topic's newest sample and `/tf`, this often.
    #[arg(long, default_value_t = DEFAULT_RATE_HZ)]
    pub rate: f64,
    /// The run's clock (how its stamps read, for the log times).
    #[arg(long, value_enum, default_value_t = ClockMode::Realtime)]
    pub run_clock: ClockMode,
    /// Names of the run's processes (one `/status/<name>` channel each), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub processes: Vec<String>,
    /// Robot URDF (the frame tree of `/tf`, the text of `/robot_description`).
    #[arg(long)]
    pub robot_urdf: PathBuf,
    /// Robot tendon and motor TOML (with the URDF, the robot model).
    #[arg(long)]
    pub robot_tendons: PathBuf,
    /// Scene TOML (arm base pose, `/scene`).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Run folder: `live.ready` goes here.
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Each client's queue, messages; a client that does not read loses its oldest.
    #[arg(long, default_value_t = DEFAULT_BACKLOG)]
    pub backlog: usize,
    /// Log format; the filter comes from RUST_LOG (default `info`).
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Load and validate every input (files, rates, the listen address, which must be free
    /// to bind), say so and exit 0 without joining the domain.
    #[arg(long)]
    pub check: bool,
}

/// Parses `HOST:PORT` (an IPv6 host in brackets) and resolves it to the address to listen
/// on; the port must be 1 to 65535.
pub fn parse_listen(value: &str) -> Result<SocketAddr, LiveError> {
    let bad = |what: &str| LiveError::Listen {
        value: value.to_owned(),
        what: what.to_owned(),
    };
    let (host, port) = value.rsplit_once(':').ok_or_else(|| {
        bad("not HOST:PORT (e.g. 127.0.0.1:8765; an IPv6 host in brackets, [::1]:8765)")
    })?;
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    if host.is_empty() {
        return Err(bad("no host before the port (e.g. 127.0.0.1:8765)"));
    }
    let port: u16 = port
        .parse()
        .ok()
        .filter(|p| *p > 0)
        .ok_or_else(|| bad("the port must be a number from 1 to 65535"))?;
    let mut addrs = (host, port)
        .to_socket_addrs()
        .map_err(|e| bad(&format!("host {host:?} does not resolve: {e}")))?;
    addrs
        .next()
        .ok_or_else(|| bad(&format!("host {host:?} resolves to no address")))
}

/// What the live view is made of, loaded and validated before it joins the domain.
struct Inputs {
    addr: SocketAddr,
    view: RobotView,
    urdf: Vec<u8>,
}

fn inputs(cli: &Cli) -> Result<Inputs, LiveError> {
    if !(cli.rate.is_finite() && cli.rate >= RATE_HZ.0 && cli.rate <= RATE_HZ.1) {
        return Err(LiveError::Rate { value: cli.rate });
    }
    if !(BACKLOG.0..=BACKLOG.1).contains(&cli.backlog) {
        return Err(LiveError::Backlog { value: cli.backlog });
    }
    if cli.clock != ClockMode::Realtime {
        return Err(LiveError::Listen {
            value: cli.listen.clone(),
            what: "the live view runs on the wall clock (--clock realtime); a lockstep run's \
                   clock is --run-clock lockstep"
                .into(),
        });
    }
    let addr = parse_listen(&cli.listen)?;
    let (tree, scene) = view::load(&cli.robot_urdf, &cli.robot_tendons, cli.scene.as_deref())?;
    let urdf = std::fs::read(&cli.robot_urdf).map_err(|source| LiveError::Io {
        path: cli.robot_urdf.clone(),
        what: "reading the URDF",
        source,
    })?;
    Ok(Inputs {
        addr,
        view: RobotView::new(tree, scene),
        urdf,
    })
}

/// `--check`: the inputs as [`run`] loads them, and the listen address bound once and let
/// go (an address in use or not of this machine is refused now, before the run starts).
pub fn check(cli: &Cli) -> Result<(), LiveError> {
    let inputs = inputs(cli)?;
    TcpListener::bind(inputs.addr).map_err(|e| LiveError::Listen {
        value: cli.listen.clone(),
        what: format!("cannot listen there: {e}"),
    })?;
    Ok(())
}

/// Takes every sample `tap` holds and returns the newest, if any came.
fn newest(tap: &mut dyn AnyTap) -> Result<Option<AnyMsg>, RuntimeError> {
    let mut last = None;
    tap.drain_any(&mut |m| last = Some(m))?;
    Ok(last)
}

/// Sets a flag when a client subscribes to `/scene` or `/robot_description`, so that the
/// next cycle sends them (they change rarely and are otherwise sent once a second).
struct Subscriptions {
    statics: Arc<AtomicBool>,
}

impl ServerListener for Subscriptions {
    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        if matches!(channel.topic(), SCENE_TOPIC | ROBOT_DESCRIPTION_TOPIC) {
            self.statics.store(true, Ordering::Relaxed);
        }
    }
}

/// One payload channel: its tap, its Foxglove channel, the stamp and sequence number of the
/// sample sent last.
struct Served {
    tap: Box<dyn AnyTap>,
    channel: Arc<RawChannel>,
    msg: MsgType,
    sent: Option<(u64, u64)>,
}

fn server_err(what: impl Into<String>) -> impl FnOnce(foxglove::FoxgloveError) -> LiveError {
    let what = what.into();
    move |source| LiveError::Server { what, source }
}

fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: Vec<u8>,
) -> Result<Arc<RawChannel>, LiveError> {
    ctx.channel_builder(topic)
        .message_encoding(MESSAGE_ENCODING)
        .schema(Schema::new(schema_name, SCHEMA_ENCODING, schema))
        .build_raw()
        .map_err(server_err(format!("channel {topic}")))
}

/// The live view on its taps and its server: [`LiveNode::cycle`] is what its process runs
/// each period ([`run`]).
pub struct LiveNode {
    served: Vec<Served>,
    view: RobotView,
    tf: Arc<RawChannel>,
    scene: Option<Arc<RawChannel>>,
    description: Arc<RawChannel>,
    description_json: Vec<u8>,
    statics: Arc<AtomicBool>,
    next_static_ns: u64,
    /// the stamp of the truth `/tf` was sent for last
    tf_sent: Option<u64>,
    log_offset_ns: u64,
    buf: Vec<u8>,
    server: Option<foxglove::WebSocketServerHandle>,
    /// the channels' context: the server and the channels hold it weakly
    _ctx: Arc<Context>,
    addr: SocketAddr,
    // last: the server's threads end with the runtime
    tokio: Option<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for LiveNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveNode")
            .field("channels", &self.served.len())
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl LiveNode {
    fn open(cli: &Cli, inputs: Inputs, rt: &Runtime) -> Result<Self, LiveError> {
        let Inputs { addr, view, urdf } = inputs;
        let ctx = Context::new();
        let mut procs: Vec<&str> = cli.processes.iter().map(String::as_str).collect();
        if !procs.contains(&PROCESS_NAME) {
            procs.push(PROCESS_NAME);
        }
        let mut served = Vec::new();
        for spec in handarm_recorder::channels(rt.names(), &procs) {
            let schema = serde_json::to_vec(&payload_schema(spec.msg)).unwrap_or_default();
            let channel = json_channel(&ctx, &spec.topic, spec.msg.type_name(), schema)?;
            let tap = rt.any_tap(spec.msg, &spec.service)?;
            served.push(Served {
                tap,
                channel,
                msg: spec.msg,
                sent: None,
            });
        }
        let tf = json_channel(
            &ctx,
            TF_TOPIC,
            FRAME_TRANSFORM,
            frame_transform_schema().as_bytes().to_vec(),
        )?;
        let scene = match view.scene() {
            Some(_) => Some(json_channel(
                &ctx,
                SCENE_TOPIC,
                SCENE_UPDATE,
                scene_update_schema().as_bytes().to_vec(),
            )?),
            None => None,
        };
        let description = json_channel(
            &ctx,
            ROBOT_DESCRIPTION_TOPIC,
            STRING_SCHEMA,
            view::robot_description_schema(),
        )?;
        let description_json = view::robot_description_json(&urdf)?;
        // one worker: the server's tasks only move queued messages to sockets
        let tokio = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("live-ws")
            // the server's threads, from their start (the blocking pool's as well)
            .on_thread_start(|| lower_priority(Priority::Idle))
            .enable_all()
            .build()
            .map_err(|source| LiveError::Io {
                path: PathBuf::from(&cli.listen),
                what: "starting the WebSocket server's runtime for",
                source,
            })?;
        let statics = Arc::new(AtomicBool::new(true));
        let listen_err = |e: std::io::Error| LiveError::Listen {
            value: cli.listen.clone(),
            what: format!("cannot listen there: {e}"),
        };
        let front = tokio
            .block_on(tokio::net::TcpListener::bind(addr))
            .map_err(listen_err)?;
        let server = tokio
            .block_on(
                ctx.websocket_server()
                    .name(SERVER_NAME)
                    .bind("127.0.0.1", 0)
                    .message_backlog_size(cli.backlog)
                    .listener(Arc::new(Subscriptions {
                        statics: statics.clone(),
                    }))
                    .start(),
            )
            .map_err(|e| LiveError::Listen {
                value: cli.listen.clone(),
                what: format!("cannot start the server behind it: {e}"),
            })?;
        tokio.spawn(front::serve(
            front,
            SocketAddr::from(([127, 0, 0, 1], server.port())),
        ));
        if let Some(dir) = &cli.run_dir {
            let path = dir.join(READY_FILE);
            std::fs::write(&path, format!("ws://{addr}\n")).map_err(|source| LiveError::Io {
                path,
                what: "writing",
                source,
            })?;
        }
        tracing::info!(channels = served.len() + 3, rate_hz = cli.rate, url = %format!("ws://{addr}"), "serving live (Foxglove: open connection)");
        Ok(Self {
            served,
            view,
            tf,
            scene,
            description,
            description_json,
            statics,
            next_static_ns: 0,
            tf_sent: None,
            log_offset_ns: handarm_recorder::log_time_offset_ns(cli.run_clock),
            buf: Vec::with_capacity(4096),
            server: Some(server),
            _ctx: ctx,
            addr,
            tokio: Some(tokio),
        })
    }

    /// Where the server listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// One cycle at wall-clock time `now_ns`: each topic's newest sample, `/tf`, and when
    /// due `/scene` and `/robot_description`, to the clients subscribed to them.
    pub fn cycle(&mut self, now_ns: u64) -> Result<Flow, LiveError> {
        let mut truth: Option<u64> = None;
        for s in &mut self.served {
            let Some(msg) = newest(s.tap.as_mut())? else {
                continue;
            };
            let h = *msg.header();
            self.view.observe(&msg);
            if s.msg == MsgType::SimTruth {
                truth = Some(h.stamp_ns);
            }
            if s.sent == Some((h.stamp_ns, h.seq)) || !s.channel.has_sinks() {
                continue;
            }
            s.sent = Some((h.stamp_ns, h.seq));
            self.buf.clear();
            serde_json::to_writer(&mut self.buf, &msg).map_err(|source| {
                handarm_recorder::RecorderError::Json {
                    topic: s.channel.topic().to_owned(),
                    source,
                }
            })?;
            s.channel
                .log_with_meta(&self.buf, meta(h.stamp_ns + self.log_offset_ns));
        }
        if let Some(stamp) = truth
            && self.tf_sent != Some(stamp)
            && self.tf.has_sinks()
        {
            self.tf_sent = Some(stamp);
            let ns = stamp + self.log_offset_ns;
            let tf = &self.tf;
            self.view.for_each_transform(ns, &mut self.buf, |data| {
                tf.log_with_meta(data, meta(ns));
                Ok(())
            })?;
        }
        let asked = self.statics.swap(false, Ordering::Relaxed);
        if asked || now_ns >= self.next_static_ns {
            self.next_static_ns = now_ns + (STATIC_PERIOD_S * 1e9) as u64;
            // the view's time: the newest truth's, or the wall clock's before the first
            let ns = self
                .tf_sent
                .map_or_else(wall_ns, |s| s + self.log_offset_ns);
            if let (Some(ch), Some(data)) = (&self.scene, self.view.scene_json(ns))
                && ch.has_sinks()
            {
                ch.log_with_meta(&data?, meta(ns));
            }
            if self.description.has_sinks() {
                self.description
                    .log_with_meta(&self.description_json, meta(ns));
            }
        }
        Ok(Flow::Continue)
    }

    /// Stops the server (clients see the connection close) and its threads.
    pub fn finish(mut self) {
        if let Some(s) = self.server.take() {
            // the shutdown handle waits for the server's tasks: on its runtime
            let handle = s.stop();
            if let Some(rt) = &self.tokio {
                rt.block_on(handle.wait());
            }
        }
        if let Some(rt) = self.tokio.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}

fn meta(log_time: u64) -> PartialMetadata {
    PartialMetadata {
        log_time: Some(log_time),
    }
}

/// The wall clock, ns since the Unix epoch.
fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Serves the run until SIGINT/SIGTERM.
pub fn run(cli: &Cli) -> Result<(), LiveError> {
    let inputs = inputs(cli)?;
    let mut args = Args::with_domain(&cli.domain);
    args.rate = Some(cli.rate);
    args.log_format = cli.log_format;
    let mut p = Process::new(PROCESS_NAME, &args)?;
    let mut node = LiveNode::open(cli, inputs, p.runtime())?;
    // ready: from now on only CPU time no controller wants
    lower_priority(Priority::Idle);
    let mut failed = None;
    let result = p.run(cli.rate, |tick, _health| match node.cycle(tick.t_ns) {
        Ok(flow) => Ok(flow),
        Err(e) => {
            failed = Some(e);
            Ok(Flow::Stop)
        }
    });
    node.finish();
    drop(p);
    if let Some(e) = failed {
        return Err(e);
    }
    result?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn listen_addresses_are_host_colon_port() {
        assert_eq!(
            parse_listen("127.0.0.1:8765").unwrap(),
            "127.0.0.1:8765".parse().unwrap()
        );
        assert_eq!(
            parse_listen("[::1]:9000").unwrap(),
            "[::1]:9000".parse().unwrap()
        );
        assert_eq!(parse_listen("localhost:8765").unwrap().port(), 8765);
        for bad in [
            "8765",
            "127.0.0.1",
            ":8765",
            "127.0.0.1:0",
            "127.0.0.1:70000",
            "127.0.0.1:x",
        ] {
            let err = parse_listen(bad).unwrap_err().to_string();
            assert!(err.contains(bad), "{bad}: {err}");
        }
    }

    #[test]
    fn a_port_in_use_is_refused_by_the_check_naming_it() {
        let held = TcpListener::bind("127.0.0.1:0").unwrap();
        let value = held.local_addr().unwrap().to_string();
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let cli = Cli::try_parse_from([
            "live",
            "--listen",
            &value,
            "--robot-urdf",
            root.join("robots/handarm.urdf").to_str().unwrap(),
            "--robot-tendons",
            root.join("robots/handarm.toml").to_str().unwrap(),
            "--check",
        ])
        .unwrap();
        let err = check(&cli).unwrap_err().to_string();
        assert!(
            err.contains(&value) && err.contains("cannot listen"),
            "{err}"
        );
        drop(held);
        check(&cli).unwrap();
        let mut slow = cli.clone();
        slow.rate = 0.5;
        assert!(check(&slow).unwrap_err().to_string().contains("--rate 0.5"));
    }
}
