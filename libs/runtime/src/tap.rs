//! A tap: a subscriber that sees every sample of a topic, in order, for recorders and tools.
//!
//! Controllers read through [`Subscriber`](crate::Subscriber) (buffer
//! [`SUBSCRIBER_BUFFER`](crate::SUBSCRIBER_BUFFER), newest wins). A tap has a deeper buffer
//! ([`TAP_BUFFER`]) and hands out every received sample, oldest first, to a closure; it
//! never blocks a publisher (safe overflow still drops the oldest when the tap is drained
//! too late) and counts what it lost by the gaps of `header.seq`, per publisher (a topic
//! may have several publishers, e.g. `system/estop`). Samples published before the tap
//! connected count as lost too (the first sequence number seen of a publisher is the number
//! of its samples missed), so "lost 0" means every sample since the publisher's first.

use crate::RuntimeError;
use crate::node::Ipc;
use crate::ports::{LocalTopic, Origin as From, Source};
use handarm_msgs::Stamped;
use handarm_msgs::catalog::{AnyMsg, MsgVisitor, Payload};
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;
use std::rc::Rc;

/// Buffer of a tap, samples. A recorder draining at 50 Hz (every 20 lockstep ticks, acking
/// each tick as it begins) sees up to 41 samples of a 1 kHz topic per drain; 64 leaves room
/// for a late real-time drain. It is also every service's `subscriber_max_buffer_size`.
pub const TAP_BUFFER: usize = 64;

/// Per-publisher sequence bookkeeping.
#[derive(Debug, Clone, Copy)]
struct Origin {
    id: From,
    /// the sequence number expected next
    next_seq: u64,
}

/// A subscriber that sees every sample (see the module docs).
pub struct Tap<T: Debug + ZeroCopySend + 'static> {
    service: String,
    source: Source<T>,
    origins: Vec<Origin>,
    received: u64,
    lost: u64,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Tap<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tap")
            .field("service", &self.service)
            .field("received", &self.received)
            .field("lost", &self.lost)
            .finish()
    }
}

impl<T: Debug + ZeroCopySend + 'static> Drop for Tap<T> {
    fn drop(&mut self) {
        self.source.leave();
    }
}

impl<T: Debug + ZeroCopySend + Stamped + Copy + 'static> Tap<T> {
    pub(crate) fn new(
        service: String,
        inner: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    ) -> Self {
        Self::with_source(service, Source::iceoryx(inner))
    }

    /// A tap with in-process delivery on `topic` (a queue of [`TAP_BUFFER`] samples; see
    /// [`crate::Runtime::deliver_in_process`]).
    pub(crate) fn on_topic(service: String, topic: Rc<LocalTopic<T>>) -> Self {
        Self::with_source(service, Source::on_topic(topic, TAP_BUFFER))
    }

    fn with_source(service: String, source: Source<T>) -> Self {
        Self {
            service,
            source,
            // a handful of publishers per topic at most; grown once, not per cycle
            origins: Vec::with_capacity(4),
            received: 0,
            lost: 0,
        }
    }

    /// Takes every sample out of the port, oldest first, and hands each to `f`. Returns the
    /// number of samples taken.
    pub fn drain(&mut self, mut f: impl FnMut(&T)) -> Result<usize, RuntimeError> {
        let mut n = 0;
        while let Some((v, origin)) = self.source.next(&self.service, TAP_BUFFER)? {
            self.count(origin, v.header().seq);
            self.received += 1;
            n += 1;
            f(&v);
        }
        Ok(n)
    }

    fn count(&mut self, id: From, seq: u64) {
        match self.origins.iter_mut().find(|o| o.id == id) {
            Some(o) => {
                self.lost += seq.saturating_sub(o.next_seq);
                o.next_seq = o.next_seq.max(seq + 1);
            }
            None => {
                self.lost += seq;
                self.origins.push(Origin {
                    id,
                    next_seq: seq + 1,
                });
            }
        }
    }

    /// Samples taken out of the port so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Samples lost so far (sequence gaps, including those before the tap connected).
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Number of distinct publishers seen so far.
    pub fn publishers_seen(&self) -> usize {
        self.origins.len()
    }

    /// The full service name.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// A [`Tap`] of any catalog payload with its type erased, for tools that tap the topics of
/// a run chosen at run time (the recorder, the live view, the replay's capture), opened by
/// [`Runtime::any_tap`](crate::Runtime::any_tap).
pub trait AnyTap {
    /// Takes every sample out of the port, oldest first, and hands each to `f` as an
    /// [`AnyMsg`]. Returns the number of samples taken.
    fn drain_any(&mut self, f: &mut dyn FnMut(AnyMsg)) -> Result<usize, RuntimeError>;
    /// Samples lost so far ([`Tap::lost`]).
    fn lost(&self) -> u64;
    /// The full service name.
    fn service(&self) -> &str;
}

impl<T: Payload> AnyTap for Tap<T> {
    fn drain_any(&mut self, f: &mut dyn FnMut(AnyMsg)) -> Result<usize, RuntimeError> {
        self.drain(|v| f((*v).into()))
    }

    fn lost(&self) -> u64 {
        Tap::lost(self)
    }

    fn service(&self) -> &str {
        Tap::service(self)
    }
}

/// A [`Publisher`](crate::Publisher) of any catalog payload with its type erased, for tools
/// that publish topics chosen at run time (the replay, the bridge across hosts), opened by
/// [`Runtime::any_publisher`](crate::Runtime::any_publisher).
pub trait AnyPublisher {
    /// Publishes `msg` stamped `stamp_ns` if it is of the publisher's type; returns whether
    /// it was.
    fn publish_any(&mut self, stamp_ns: u64, msg: &AnyMsg) -> Result<bool, RuntimeError>;
    /// How many publishers its service has now, in every process of the domain, this one
    /// included.
    fn publisher_count(&self, rt: &crate::Runtime) -> Result<usize, RuntimeError>;
    /// The full service name.
    fn service(&self) -> &str;
}

impl<T: Payload> AnyPublisher for crate::Publisher<T> {
    fn publish_any(&mut self, stamp_ns: u64, msg: &AnyMsg) -> Result<bool, RuntimeError> {
        match T::from_any(msg) {
            Some(v) => self.publish(stamp_ns, v).map(|_| true),
            None => Ok(false),
        }
    }

    fn publisher_count(&self, rt: &crate::Runtime) -> Result<usize, RuntimeError> {
        rt.publisher_count::<T>(crate::Publisher::service(self))
    }

    fn service(&self) -> &str {
        crate::Publisher::service(self)
    }
}

/// Opens the [`AnyPublisher`] of the payload type visited.
pub(crate) struct OpenAnyPublisher<'a> {
    pub(crate) rt: &'a crate::Runtime,
    pub(crate) service: &'a str,
}

impl MsgVisitor for OpenAnyPublisher<'_> {
    type Output = Result<Box<dyn AnyPublisher>, RuntimeError>;
    fn visit<T: Payload>(self) -> Self::Output {
        Ok(Box::new(self.rt.publisher::<T>(self.service)?))
    }
}

/// Opens the [`AnyTap`] of the payload type visited
/// ([`MsgType::visit`](handarm_msgs::catalog::MsgType::visit)).
pub(crate) struct OpenAnyTap<'a> {
    pub(crate) rt: &'a crate::Runtime,
    pub(crate) service: &'a str,
}

impl MsgVisitor for OpenAnyTap<'_> {
    type Output = Result<Box<dyn AnyTap>, RuntimeError>;
    fn visit<T: Payload>(self) -> Self::Output {
        Ok(Box::new(self.rt.tap::<T>(self.service)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Runtime, SUBSCRIBER_BUFFER};
    use handarm_msgs::ArmJointState;
    use handarm_msgs::catalog::MsgType;

    fn domain(tag: &str) -> String {
        format!("tap-{tag}-{}", std::process::id())
    }

    #[test]
    fn every_sample_in_order_and_overflow_counted() {
        let rt = Runtime::new(&domain("order"), "t").unwrap();
        let s = rt.names().custom("x");
        let mut tap = rt.tap::<ArmJointState>(&s).unwrap();
        // a controller's subscriber on the same service still works with its small buffer
        let mut sub = rt
            .subscriber::<ArmJointState>(&s, crate::InputKind::Sensor)
            .unwrap();
        let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
        let n = (TAP_BUFFER - 1) as u64;
        for i in 0..n {
            publ.publish(100 + i, ArmJointState::default()).unwrap();
        }
        let mut seen = Vec::new();
        assert_eq!(tap.drain(|v| seen.push(v.header.seq)).unwrap(), n as usize);
        assert_eq!(seen, (0..n).collect::<Vec<_>>());
        assert_eq!(tap.lost(), 0);
        assert!(sub.latest().unwrap().is_some());
        assert!(sub.received() <= SUBSCRIBER_BUFFER as u64);
        // overflow: the oldest are dropped, the gap is counted, the publisher never blocks
        let extra = 3 * TAP_BUFFER as u64;
        for i in 0..extra {
            publ.publish(1000 + i, ArmJointState::default()).unwrap();
        }
        seen.clear();
        let got = tap.drain(|v| seen.push(v.header.seq)).unwrap() as u64;
        assert_eq!(got + tap.lost(), extra);
        assert!(tap.lost() > 0);
        assert_eq!(*seen.last().unwrap(), n + extra - 1);
        assert!(seen.windows(2).all(|w| w[1] == w[0] + 1));
        assert_eq!(tap.received(), n + got);
        assert_eq!(tap.publishers_seen(), 1);
    }

    #[test]
    fn samples_before_the_tap_count_as_lost_per_publisher() {
        let rt = Runtime::new(&domain("late"), "t").unwrap();
        let s = rt.names().custom("y");
        let mut a = rt.publisher::<ArmJointState>(&s).unwrap();
        let mut b = rt.publisher::<ArmJointState>(&s).unwrap();
        for i in 0..5 {
            a.publish(i, ArmJointState::default()).unwrap();
        }
        let mut tap = rt.tap::<ArmJointState>(&s).unwrap();
        for i in 0..3 {
            b.publish(10 + i, ArmJointState::default()).unwrap();
            a.publish(20 + i, ArmJointState::default()).unwrap();
        }
        let mut n = 0;
        tap.drain(|_| n += 1).unwrap();
        // history 1 delivers a's seq 4: a missed 0..=3; b missed nothing
        assert_eq!(tap.publishers_seen(), 2);
        assert_eq!(n + tap.lost(), 3 + 8);
        assert_eq!(tap.lost(), 8 - (n - 3));
    }

    #[test]
    fn a_tap_opened_by_type_hands_out_every_sample_of_that_type_in_order() {
        let rt = Runtime::new(&domain("any"), "t").unwrap();
        let s = rt.names().custom("z");
        let mut tap = rt.any_tap(MsgType::ArmJointState, &s).unwrap();
        assert_eq!(tap.service(), s);
        let mut publ = rt.publisher::<ArmJointState>(&s).unwrap();
        for i in 0..5 {
            let mut v = ArmJointState::default();
            v.q[0] = i as f64;
            publ.publish(100 + i, v).unwrap();
        }
        let mut seen = Vec::new();
        let n = tap
            .drain_any(&mut |m| match m {
                AnyMsg::ArmJointState(v) => seen.push((v.header.seq, v.header.stamp_ns, v.q[0])),
                other => panic!("a tap of ArmJointState gave {other:?}"),
            })
            .unwrap();
        assert_eq!(n, 5);
        let want: Vec<(u64, u64, f64)> = (0..5).map(|i| (i, 100 + i, i as f64)).collect();
        assert_eq!(seen, want);
        assert_eq!(tap.lost(), 0);
        // a publisher opened by type takes a sample of its type and refuses another
        let mut any = rt.any_publisher(MsgType::ArmJointState, &s).unwrap();
        assert_eq!(any.service(), s);
        assert_eq!(any.publisher_count(&rt).unwrap(), 2);
        let sample = AnyMsg::ArmJointState(ArmJointState::default());
        assert!(any.publish_any(200, &sample).unwrap());
        let other = MsgType::SimClock.default_sample();
        assert!(!any.publish_any(201, &other).unwrap());
        let mut stamps = Vec::new();
        tap.drain_any(&mut |m| stamps.push(m.header().stamp_ns))
            .unwrap();
        assert_eq!(stamps, [200]);
    }
}
