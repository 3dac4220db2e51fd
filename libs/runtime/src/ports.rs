//! Typed publisher and subscriber ports: publishers never block, subscribers drain to the
//! newest sample the clock mode allows.
//!
//! **In-process delivery** ([`Runtime::deliver_in_process`](crate::Runtime::deliver_in_process),
//! for a process that runs several nodes on one runtime, [`crate::fused`]): a publisher also
//! hands each sample straight to the subscribers of its service in the same process, and
//! sends it on iceoryx2 only while another process subscribes (the launcher, a recorder),
//! the sample it did not send kept as the one a late subscriber gets first, as iceoryx2's
//! history would give it. A subscriber of such a runtime settles at its first read: when
//! every publisher of its service is in this process it reads only what they hand it (its
//! iceoryx2 port closed), otherwise only its iceoryx2 port. The samples, their order, the
//! buffer of [`SUBSCRIBER_BUFFER`](crate::SUBSCRIBER_BUFFER) with the oldest dropped on
//! overflow, and so the pick rules, are those of iceoryx2; only the copies through shared
//! memory are saved. `system/estop`, which other processes raise, always goes through
//! iceoryx2.

use crate::node::Ipc;
use crate::{ClockMode, RuntimeError, SUBSCRIBER_BUFFER, Tick};
use handarm_msgs::{Header, Stamped};
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::fmt::Debug;
use std::rc::Rc;

/// How a lockstep cycle at t_k picks among received samples (docs/DESIGN.md, lockstep). In
/// real-time mode both kinds take the newest sample received.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// Produced by the clock master (plant-sim sensors) or read by the master after the acks
    /// of tick k (commands): the newest sample stamped **at or before** t_k.
    Sensor,
    /// Controller-to-controller: the newest sample stamped **strictly before** t_k, so it
    /// does not matter whether the producer, due at the same tick, has already published.
    Peer,
}

/// Samples held back because they are too new for the current tick. At most one sample per
/// producer can be ahead of t_k (the master waits for the acks of tick k before k+1).
const HELD: usize = 4;

/// The in-process side of one service of a runtime with in-process delivery (module docs):
/// its publishers in this process, the queues of its subscribers here, and the service, to
/// count the ports of every process and to open iceoryx2 ports when they are needed.
pub(crate) struct LocalTopic<T: Debug + ZeroCopySend + 'static> {
    service: String,
    factory: PortFactory<Ipc, T, ()>,
    queues: RefCell<Vec<Rc<LocalQueue<T>>>>,
    /// publishers here
    publishers: Cell<usize>,
    /// publishers here that have opened their iceoryx2 port
    with_port: Cell<usize>,
    /// the newest sample a publisher here sent (what iceoryx2's history of one holds)
    last: Cell<Option<(T, u32)>>,
    /// publishers here numbered so far
    origins: Cell<u32>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LocalTopic<T> {
    pub(crate) fn new(service: String, factory: PortFactory<Ipc, T, ()>) -> Self {
        Self {
            service,
            factory,
            queues: RefCell::new(Vec::new()),
            publishers: Cell::new(0),
            with_port: Cell::new(0),
            last: Cell::new(None),
            origins: Cell::new(0),
        }
    }

    /// Hands `v`, from the publisher here numbered `origin`, to every subscriber here;
    /// returns how many.
    fn deliver(&self, v: T, origin: u32) -> usize {
        self.last.set(Some((v, origin)));
        let queues = self.queues.borrow();
        for q in queues.iter() {
            q.push(v, origin);
        }
        queues.len()
    }

    /// A new subscriber's queue of `capacity` samples, holding the last sample sent here
    /// (iceoryx2's history of one).
    fn attach(&self, capacity: usize) -> Rc<LocalQueue<T>> {
        let q = Rc::new(LocalQueue {
            buf: RefCell::new(VecDeque::with_capacity(capacity)),
            capacity,
        });
        if let Some((v, origin)) = self.last.get() {
            q.push(v, origin);
        }
        self.queues.borrow_mut().push(Rc::clone(&q));
        q
    }

    /// A number for the next publisher here (told apart by a tap's loss count).
    fn next_origin(&self) -> u32 {
        let n = self.origins.get();
        self.origins.set(n.wrapping_add(1));
        n
    }

    fn detach(&self, q: &Rc<LocalQueue<T>>) {
        self.queues.borrow_mut().retain(|x| !Rc::ptr_eq(x, q));
    }

    /// Whether the service has publishers and every one of them is here.
    fn published_only_here(&self) -> bool {
        let elsewhere = self
            .factory
            .dynamic_config()
            .number_of_publishers()
            .saturating_sub(self.with_port.get());
        self.publishers.get() > 0 && elsewhere == 0
    }

    /// Whether an iceoryx2 subscriber exists (of another process, or one here that reads
    /// iceoryx2).
    fn iceoryx_subscribed(&self) -> bool {
        self.factory.dynamic_config().number_of_subscribers() > 0
    }

    fn publisher_port(
        &self,
    ) -> Result<iceoryx2::port::publisher::Publisher<Ipc, T, ()>, RuntimeError> {
        let port = self
            .factory
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| RuntimeError::port(&self.service, "publisher", e))?;
        self.with_port.set(self.with_port.get() + 1);
        Ok(port)
    }

    fn subscriber_port(
        &self,
        buffer: usize,
    ) -> Result<iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>, RuntimeError> {
        self.factory
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| RuntimeError::port(&self.service, "subscriber", e))
    }
}

/// One in-process subscriber's buffer (a subscriber's [`SUBSCRIBER_BUFFER`] samples, a
/// tap's [`TAP_BUFFER`](crate::TAP_BUFFER)), the oldest dropped on overflow (iceoryx2's safe
/// overflow); each sample with the number of its publisher here.
pub(crate) struct LocalQueue<T> {
    buf: RefCell<VecDeque<(T, u32)>>,
    capacity: usize,
}

impl<T: Copy> LocalQueue<T> {
    fn push(&self, v: T, origin: u32) {
        let mut b = self.buf.borrow_mut();
        if b.len() >= self.capacity {
            b.pop_front();
        }
        b.push_back((v, origin));
    }

    fn pop(&self) -> Option<(T, u32)> {
        self.buf.borrow_mut().pop_front()
    }
}

/// A publisher's in-process side.
struct LocalPublisher<T: Debug + ZeroCopySend + 'static> {
    topic: Rc<LocalTopic<T>>,
    /// its number among the publishers here
    origin: u32,
    /// the newest sample not sent on iceoryx2 for want of a subscriber there: a late
    /// subscriber gets it first, as it would get iceoryx2's history
    unsent: Option<T>,
}

/// A typed publisher. Stamps and numbers every sample; never blocks (safe overflow).
pub struct Publisher<T: Debug + ZeroCopySend + 'static> {
    service: String,
    /// its iceoryx2 port; with in-process delivery, opened once an iceoryx2 subscriber exists
    port: Option<iceoryx2::port::publisher::Publisher<Ipc, T, ()>>,
    seq: u64,
    local: Option<LocalPublisher<T>>,
}

impl<T: Debug + ZeroCopySend + 'static> Drop for Publisher<T> {
    fn drop(&mut self) {
        if let Some(l) = &self.local {
            let t = &l.topic;
            t.publishers.set(t.publishers.get().saturating_sub(1));
            if self.port.is_some() {
                t.with_port.set(t.with_port.get().saturating_sub(1));
            }
        }
    }
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Publisher<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("service", &self.service)
            .field("seq", &self.seq)
            .field("in_process", &self.local.is_some())
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Stamped + Copy + 'static> Publisher<T> {
    pub(crate) fn new(
        service: String,
        port: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    ) -> Self {
        Self {
            service,
            port: Some(port),
            seq: 0,
            local: None,
        }
    }

    /// A publisher with in-process delivery on `topic` (no iceoryx2 port yet).
    pub(crate) fn on_topic(service: String, topic: Rc<LocalTopic<T>>) -> Self {
        topic.publishers.set(topic.publishers.get() + 1);
        Self {
            service,
            port: None,
            seq: 0,
            local: Some(LocalPublisher {
                origin: topic.next_origin(),
                topic,
                unsent: None,
            }),
        }
    }

    /// Publishes `value` stamped `stamp_ns` (its header is overwritten with the next sequence
    /// number and the stamp). Returns the number of subscribers reached.
    pub fn publish(&mut self, stamp_ns: u64, mut value: T) -> Result<usize, RuntimeError> {
        *value.header_mut() = Header {
            seq: self.seq,
            stamp_ns,
        };
        self.seq += 1;
        let Some(local) = self.local.as_mut() else {
            return self.send(value);
        };
        let here = local.topic.deliver(value, local.origin);
        if !local.topic.iceoryx_subscribed() {
            local.unsent = Some(value);
            return Ok(here);
        }
        if self.port.is_none() {
            self.port = Some(local.topic.publisher_port()?);
        }
        if let Some(v) = local.unsent.take() {
            self.send(v)?;
        }
        Ok(here + self.send(value)?)
    }

    fn send(&mut self, value: T) -> Result<usize, RuntimeError> {
        let Some(port) = self.port.as_ref() else {
            return Ok(0);
        };
        let sample = port
            .loan_uninit()
            .map_err(|e| RuntimeError::io(&self.service, "loan", e))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| RuntimeError::io(&self.service, "send", e))
    }

    /// Publishes `value` stamped with the time of `tick`.
    pub fn publish_at(&mut self, tick: &Tick, value: T) -> Result<usize, RuntimeError> {
        self.publish(tick.t_ns, value)
    }

    /// Sequence number the next sample will carry.
    pub fn next_seq(&self) -> u64 {
        self.seq
    }

    /// The full service name.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Who published a sample: an iceoryx2 publisher, or a publisher here by its number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Origin {
    Iceoryx(iceoryx2::identifiers::UniquePublisherId),
    Here(u32),
}

/// Where a subscriber's (or a tap's) samples come from.
pub(crate) enum Source<T: Debug + ZeroCopySend + 'static> {
    /// its iceoryx2 port, after what an in-process queue still held when it settled
    Iceoryx {
        port: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
        before: Option<Rc<LocalQueue<T>>>,
    },
    /// the publishers of its own process, every publisher of the service being there
    Local {
        queue: Rc<LocalQueue<T>>,
        topic: Rc<LocalTopic<T>>,
    },
    /// in-process delivery before the first read settles the source (module docs)
    Unsettled {
        queue: Rc<LocalQueue<T>>,
        topic: Rc<LocalTopic<T>>,
    },
    /// only while settling
    Gone,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Source<T> {
    pub(crate) fn iceoryx(port: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>) -> Self {
        Source::Iceoryx { port, before: None }
    }

    /// In-process delivery on `topic`, a queue of `capacity` samples.
    pub(crate) fn on_topic(topic: Rc<LocalTopic<T>>, capacity: usize) -> Self {
        Source::Unsettled {
            queue: topic.attach(capacity),
            topic,
        }
    }

    /// The next sample, oldest first, and its publisher; an unsettled source settles
    /// first (module docs): its in-process queue when every publisher of the service is in
    /// this process, else an iceoryx2 port of `buffer` samples opened now, after what the
    /// queue holds.
    pub(crate) fn next(
        &mut self,
        service: &str,
        buffer: usize,
    ) -> Result<Option<(T, Origin)>, RuntimeError> {
        if matches!(self, Source::Unsettled { .. }) {
            self.settle(buffer)?;
        }
        match self {
            Source::Local { queue, .. } | Source::Unsettled { queue, .. } => {
                Ok(queue.pop().map(|(v, o)| (v, Origin::Here(o))))
            }
            Source::Iceoryx { port, before } => {
                if let Some(q) = before {
                    match q.pop() {
                        Some((v, o)) => return Ok(Some((v, Origin::Here(o)))),
                        None => *before = None,
                    }
                }
                let sample = port
                    .receive()
                    .map_err(|e| RuntimeError::io(service, "receive", e))?;
                Ok(sample.map(|s| (*s.payload(), Origin::Iceoryx(s.header().publisher_id()))))
            }
            Source::Gone => Ok(None),
        }
    }

    fn settle(&mut self, buffer: usize) -> Result<(), RuntimeError> {
        let Source::Unsettled { queue, topic } = std::mem::replace(self, Source::Gone) else {
            return Ok(());
        };
        if topic.published_only_here() {
            *self = Source::Local { queue, topic };
            return Ok(());
        }
        topic.detach(&queue);
        match topic.subscriber_port(buffer) {
            Ok(port) => {
                *self = Source::Iceoryx {
                    port,
                    before: Some(queue),
                };
                Ok(())
            }
            Err(e) => {
                // stays unsettled: the next read tries again
                topic.queues.borrow_mut().push(Rc::clone(&queue));
                *self = Source::Unsettled { queue, topic };
                Err(e)
            }
        }
    }

    /// Whether the source is the in-process queue (settled so).
    pub(crate) fn is_local(&self) -> bool {
        matches!(self, Source::Local { .. })
    }
}

impl<T: Debug + ZeroCopySend + 'static> Source<T> {
    /// Takes its queue off the in-process side (its owner's drop).
    pub(crate) fn leave(&self) {
        if let Source::Local { queue, topic } | Source::Unsettled { queue, topic } = self {
            topic.queues.borrow_mut().retain(|x| !Rc::ptr_eq(x, queue));
        }
    }
}

impl<T: Debug + ZeroCopySend + 'static> Drop for Subscriber<T> {
    fn drop(&mut self) {
        self.source.leave();
    }
}

/// A typed subscriber that keeps the newest sample it may use.
pub struct Subscriber<T: Debug + ZeroCopySend + 'static> {
    service: String,
    source: Source<T>,
    kind: InputKind,
    current: Option<T>,
    held: [Option<T>; HELD],
    received: u64,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Subscriber<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscriber")
            .field("service", &self.service)
            .field("kind", &self.kind)
            .field("received", &self.received)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Stamped + Copy + 'static> Subscriber<T> {
    pub(crate) fn new(
        service: String,
        port: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
        kind: InputKind,
    ) -> Self {
        Self::with_source(service, Source::iceoryx(port), kind)
    }

    /// A subscriber with in-process delivery on `topic` (no iceoryx2 port yet).
    pub(crate) fn on_topic(service: String, topic: Rc<LocalTopic<T>>, kind: InputKind) -> Self {
        Self::with_source(service, Source::on_topic(topic, SUBSCRIBER_BUFFER), kind)
    }

    fn with_source(service: String, source: Source<T>, kind: InputKind) -> Self {
        Self {
            service,
            source,
            kind,
            current: None,
            held: [None; HELD],
            received: 0,
        }
    }

    /// Drains the port and returns the newest sample usable at `tick` (see [`InputKind`]),
    /// or the last one used before if nothing newer is usable, or `None` if none ever was.
    pub fn read(&mut self, tick: &Tick) -> Result<Option<&T>, RuntimeError> {
        let t = tick.t_ns;
        let kind = self.kind;
        let usable = move |stamp: u64| match (tick.mode, kind) {
            (ClockMode::Realtime, _) => true,
            (ClockMode::Lockstep, InputKind::Sensor) => stamp <= t,
            (ClockMode::Lockstep, InputKind::Peer) => stamp < t,
        };
        // Samples held back earlier come first: they are older than anything in the port.
        for slot in self.held.iter_mut().filter(|s| s.is_some()) {
            if let Some(v) = slot
                && usable(v.header().stamp_ns)
            {
                Self::take_newer(&mut self.current, *v);
                *slot = None;
            }
        }
        while let Some((v, _)) = self.source.next(&self.service, SUBSCRIBER_BUFFER)? {
            self.received += 1;
            if usable(v.header().stamp_ns) {
                Self::take_newer(&mut self.current, v);
            } else {
                self.hold(v);
            }
        }
        Ok(self.current.as_ref())
    }

    /// Whether this subscriber reads from publishers of its own process only (in-process
    /// delivery, settled at the first read).
    pub fn reads_in_process(&self) -> bool {
        self.source.is_local()
    }

    /// Drains the port and returns the newest sample received, whatever its stamp.
    pub fn latest(&mut self) -> Result<Option<&T>, RuntimeError> {
        let now = Tick {
            k: 0,
            t_ns: u64::MAX,
            dt_ns: 0,
            mode: ClockMode::Realtime,
        };
        self.read(&now)
    }

    /// The sample returned by the last read, without touching the port.
    pub fn current(&self) -> Option<&T> {
        self.current.as_ref()
    }

    /// Samples taken out of the port so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// The full service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// The pick rule of this port.
    pub fn kind(&self) -> InputKind {
        self.kind
    }

    fn take_newer(current: &mut Option<T>, v: T) {
        // Newest by stamp (several publishers may share a topic, e.g. `system/estop`); an
        // equal stamp arriving later replaces the earlier sample.
        if current.is_none_or(|c| v.header().stamp_ns >= c.header().stamp_ns) {
            *current = Some(v);
        }
    }

    fn hold(&mut self, v: T) {
        if let Some(slot) = self.held.iter_mut().find(|s| s.is_none()) {
            *slot = Some(v);
            return;
        }
        // Full: drop the oldest held sample (smallest stamp), keep order by stamp.
        let oldest = (0..HELD)
            .min_by_key(|&i| self.held[i].map_or(u64::MAX, |s| s.header().stamp_ns))
            .unwrap_or(0);
        self.held[oldest] = Some(v);
    }
}

#[cfg(test)]
mod tests {
    use crate::{ClockMode, InputKind, Runtime, Tick};
    use handarm_msgs::ArmJointState;

    fn domain(tag: &str) -> String {
        format!("local-{tag}-{}", std::process::id())
    }

    fn at(k: u64) -> Tick {
        Tick {
            k,
            t_ns: k * 1_000_000,
            dt_ns: 1_000_000,
            mode: ClockMode::Lockstep,
        }
    }

    fn q0(s: &ArmJointState) -> f64 {
        s.q[0]
    }

    fn sample(v: f64) -> ArmJointState {
        let mut s = ArmJointState::default();
        s.q[0] = v;
        s
    }

    #[test]
    fn in_process_delivery_gives_each_read_what_iceoryx2_gives_it() {
        // the same publishing pattern through a runtime that delivers in process and one
        // that does not: the same sample and the same count at every read, also when the
        // subscriber's buffer overflows
        let run = |local: bool| {
            let d = domain(if local { "same-l" } else { "same-i" });
            let rt = Runtime::new(&d, "t").unwrap();
            if local {
                rt.deliver_in_process();
            }
            let s = rt.names().custom("x");
            let mut sensor = rt
                .subscriber::<ArmJointState>(&s, InputKind::Sensor)
                .unwrap();
            let mut peer = rt.subscriber::<ArmJointState>(&s, InputKind::Peer).unwrap();
            let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
            let mut seen = Vec::new();
            for k in 0..12u64 {
                // bursts of one to three samples, stamped at and after the tick
                for j in 0..(k % 3 + 1) {
                    publ.publish(at(k + j).t_ns, sample((10 * k + j) as f64))
                        .unwrap();
                }
                let a = sensor.read(&at(k)).unwrap().map(q0);
                let b = peer.read(&at(k)).unwrap().map(q0);
                seen.push((a, b, sensor.received(), peer.received()));
            }
            assert_eq!(sensor.reads_in_process(), local);
            seen
        };
        assert_eq!(run(true), run(false));
    }

    #[test]
    fn another_process_gets_every_sample_from_its_subscription_on_and_the_newest_before() {
        let d = domain("ext");
        let rt = Runtime::new(&d, "fused").unwrap();
        rt.deliver_in_process();
        let s = rt.names().custom("y");
        let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
        let mut here = rt
            .subscriber::<ArmJointState>(&s, InputKind::Sensor)
            .unwrap();
        // no subscriber elsewhere: nothing goes through iceoryx2
        assert_eq!(publ.publish(1, sample(1.0)).unwrap(), 1);
        assert_eq!(publ.publish(2, sample(2.0)).unwrap(), 1);
        // another process subscribes (a runtime without in-process delivery)
        let other = Runtime::guest(&d, "observer").unwrap();
        let mut tap = other.tap::<ArmJointState>(&s).unwrap();
        publ.publish(3, sample(3.0)).unwrap();
        publ.publish(4, sample(4.0)).unwrap();
        let mut got = Vec::new();
        tap.drain(|v| got.push((v.header.seq, q0(v)))).unwrap();
        // the newest unsent one first, as iceoryx2's history of one would give it
        assert_eq!(got, [(1, 2.0), (2, 3.0), (3, 4.0)]);
        assert_eq!(tap.lost(), 1, "seq 0 went out before it subscribed");
        assert_eq!(here.latest().unwrap().map(q0), Some(4.0));
        assert!(here.reads_in_process());
    }

    #[test]
    fn a_subscriber_whose_publisher_is_in_another_process_reads_iceoryx2() {
        let d = domain("in");
        let rt = Runtime::new(&d, "fused").unwrap();
        rt.deliver_in_process();
        let other = Runtime::guest(&d, "producer").unwrap();
        let s = rt.names().custom("z");
        let mut publ = other.publisher::<ArmJointState>(&s).unwrap();
        let mut sub = rt
            .subscriber::<ArmJointState>(&s, InputKind::Sensor)
            .unwrap();
        // the first read settles: the only publisher is elsewhere
        assert_eq!(sub.latest().unwrap().map(q0), None);
        assert!(!sub.reads_in_process());
        publ.publish(5, sample(5.0)).unwrap();
        assert_eq!(sub.latest().unwrap().map(q0), Some(5.0));
        // a publisher here opens its iceoryx2 port for it
        let mut mine = rt.publisher::<ArmJointState>(&s).unwrap();
        mine.publish(6, sample(6.0)).unwrap();
        assert_eq!(sub.latest().unwrap().map(q0), Some(6.0));
    }
}
