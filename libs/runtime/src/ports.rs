//! Typed publisher and subscriber ports: publishers never block, subscribers drain to the
//! newest sample the clock mode allows.

use crate::node::Ipc;
use crate::{ClockMode, RuntimeError, Tick};
use handarm_msgs::{Header, Stamped};
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;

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

/// A typed publisher. Stamps and numbers every sample; never blocks (safe overflow).
pub struct Publisher<T: Debug + ZeroCopySend + 'static> {
    service: String,
    inner: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    seq: u64,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Publisher<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("service", &self.service)
            .field("seq", &self.seq)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + Stamped + Copy + 'static> Publisher<T> {
    pub(crate) fn new(
        service: String,
        inner: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    ) -> Self {
        Self {
            service,
            inner,
            seq: 0,
        }
    }

    /// Publishes `value` stamped `stamp_ns` (its header is overwritten with the next sequence
    /// number and the stamp). Returns the number of subscribers reached.
    pub fn publish(&mut self, stamp_ns: u64, mut value: T) -> Result<usize, RuntimeError> {
        *value.header_mut() = Header {
            seq: self.seq,
            stamp_ns,
        };
        let sample = self
            .inner
            .loan_uninit()
            .map_err(|e| RuntimeError::io(&self.service, "loan", e))?;
        let n = sample
            .write_payload(value)
            .send()
            .map_err(|e| RuntimeError::io(&self.service, "send", e))?;
        self.seq += 1;
        Ok(n)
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

/// A typed subscriber that keeps the newest sample it may use.
pub struct Subscriber<T: Debug + ZeroCopySend + 'static> {
    service: String,
    inner: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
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
        inner: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
        kind: InputKind,
    ) -> Self {
        Self {
            service,
            inner,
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
        loop {
            let sample = self
                .inner
                .receive()
                .map_err(|e| RuntimeError::io(&self.service, "receive", e))?;
            let Some(sample) = sample else { break };
            let v = *sample.payload();
            drop(sample);
            self.received += 1;
            if usable(v.header().stamp_ns) {
                Self::take_newer(&mut self.current, v);
            } else {
                self.hold(v);
            }
        }
        Ok(self.current.as_ref())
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
