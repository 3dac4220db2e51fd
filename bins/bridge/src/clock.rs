//! The peer's clock seen from this bridge: heartbeat samples, the offset estimate with its
//! error bound, and the stamp of an imported sample mapped onto this host's clock.
//!
//! Every [`HEARTBEAT_NS`] a bridge pings its peer with its send time `t0`; the peer answers
//! at once with `t0`, the ping's arrival `t1` and its reply's send time `t2` on its own
//! clock; the reply arrives at `t3`. Then (NTP's on-wire calculation):
//!
//! - round trip `rtt = (t3 - t0) - (t2 - t1)` (the peer's time between arrival and reply
//!   taken out),
//! - offset `theta = ((t1 - t0) + (t2 - t3)) / 2`: the peer's clock minus this one.
//!
//! Whatever the two one-way times are, the true offset lies within `rtt / 2` of `theta`
//! (each one-way time is at least 0 and they sum to `rtt`). So of the last
//! [`OFFSET_WINDOW`] samples the one with the smallest bound is kept: its `rtt / 2` plus
//! [`DRIFT_PPM`] of the time since it was taken, since the two crystals drift apart while the
//! sample ages (with every sample a few hundred ms old at most, the round trip dominates on
//! a LAN).
//!
//! The two one-way times need not be alike: a ping leaves a bridge whose Zenoh threads
//! sleep, its answer one whose threads were just woken by the ping, so the ping's way is
//! the slower, by the same amount at both bridges. Each bridge's estimate is then off by
//! half that difference, in the same direction on both clocks, and each pong carries the
//! answering bridge's own estimate: the bridge uses the mean of its own and the peer's
//! (sign turned), in which that error cancels, with the mean of the two bounds as its bound
//! ([`combine`]; both are true bounds, so the mean is one of the mean). That bound is the
//! stated error of every stamp mapped with the estimate.

use std::collections::VecDeque;

/// Heartbeat period, ns.
pub const HEARTBEAT_NS: u64 = 100_000_000;
/// Heartbeat samples the estimate is chosen from (the last ones; 5 s at [`HEARTBEAT_NS`]).
pub const OFFSET_WINDOW: usize = 50;
/// How fast two hosts' monotonic clocks may drift apart, parts per million (two crystals
/// of +-50 ppm): the growth of an estimate's bound with its sample's age.
pub const DRIFT_PPM: u64 = 100;

/// One heartbeat round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// the reply's arrival on this clock, ns
    pub t3_ns: u64,
    /// round trip less the peer's turnaround, ns
    pub rtt_ns: u64,
    /// the peer's clock minus this one, ns
    pub offset_ns: i64,
}

impl Sample {
    /// The sample of a ping sent at `t0` and answered by the pong `(t1, t2)` received at
    /// `t3`; `None` when the times are impossible (a reply before its ping, a turnaround
    /// longer than the round trip: not an answer to this bridge's ping as it is now).
    pub fn new(t0: u64, t1: u64, t2: u64, t3: u64) -> Option<Sample> {
        let round = t3.checked_sub(t0)?;
        let turnaround = t2.checked_sub(t1)?;
        let rtt_ns = round.checked_sub(turnaround)?;
        let offset = ((t1 as i128 - t0 as i128) + (t2 as i128 - t3 as i128)) / 2;
        Some(Sample {
            t3_ns: t3,
            rtt_ns,
            offset_ns: i64::try_from(offset).ok()?,
        })
    }

    /// The bound of this sample's offset at `now_ns`: half its round trip plus the drift
    /// since it was taken.
    pub fn bound_at(&self, now_ns: u64) -> u64 {
        let age = now_ns.saturating_sub(self.t3_ns);
        self.rtt_ns / 2 + age / 1_000_000 * DRIFT_PPM
    }
}

/// The offset estimate in use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Estimate {
    /// the peer's clock minus this one, ns
    pub offset_ns: i64,
    /// the true offset is within this of `offset_ns`, ns
    pub bound_ns: u64,
    /// the round trip of the sample it comes from, ns
    pub rtt_ns: u64,
}

/// The peer's own estimate (this clock minus the peer's), as its last pong carried it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerEstimate {
    /// this clock minus the peer's, ns
    pub offset_ns: i64,
    /// its bound when the pong was sent, ns
    pub bound_ns: u64,
    /// the pong's arrival on this clock, ns
    pub at_ns: u64,
}

impl PeerEstimate {
    /// Its bound at `now_ns`: grown by the drift since it arrived.
    pub fn bound_at(&self, now_ns: u64) -> u64 {
        self.bound_ns + now_ns.saturating_sub(self.at_ns) / 1_000_000 * DRIFT_PPM
    }
}

/// The estimate in use: the mean of this bridge's own (`own`) and the peer's with its sign
/// turned (`peer`), bound by the mean of their bounds, when both exist; else the one that
/// does.
pub fn combine(own: Option<Estimate>, peer: Option<PeerEstimate>, now_ns: u64) -> Option<Estimate> {
    match (own, peer) {
        (Some(o), Some(p)) => {
            let sum = o.offset_ns as i128 - p.offset_ns as i128;
            let bounds = o.bound_ns as u128 + p.bound_at(now_ns) as u128;
            Some(Estimate {
                offset_ns: i64::try_from(sum / 2).ok()?,
                // rounded up: the mean of two integer offsets is off by half a ns at most
                bound_ns: u64::try_from(bounds.div_ceil(2) + 1).ok()?,
                rtt_ns: o.rtt_ns,
            })
        }
        (Some(o), None) => Some(o),
        (None, Some(p)) => Some(Estimate {
            offset_ns: p.offset_ns.checked_neg()?,
            bound_ns: p.bound_at(now_ns),
            rtt_ns: 0,
        }),
        (None, None) => None,
    }
}

/// The last [`OFFSET_WINDOW`] heartbeat samples.
#[derive(Debug, Clone, Default)]
pub struct OffsetFilter {
    samples: VecDeque<Sample>,
}

impl OffsetFilter {
    /// Adds a sample, forgetting the oldest beyond [`OFFSET_WINDOW`].
    pub fn add(&mut self, s: Sample) {
        if self.samples.len() == OFFSET_WINDOW {
            self.samples.pop_front();
        }
        self.samples.push_back(s);
    }

    /// The estimate of the sample with the smallest bound at `now_ns`; `None` before the
    /// first sample.
    pub fn estimate(&self, now_ns: u64) -> Option<Estimate> {
        self.samples
            .iter()
            .min_by_key(|s| s.bound_at(now_ns))
            .map(|s| Estimate {
                offset_ns: s.offset_ns,
                bound_ns: s.bound_at(now_ns),
                rtt_ns: s.rtt_ns,
            })
    }
}

/// The stamp of an imported sample on this host's clock, and the sender's stamp as mapped
/// (`None` before the first offset estimate).
///
/// With an estimate `theta` (the peer's clock minus this one) the sender's send time is
/// `send_ns - theta` here, and the sample's stamp that less its `age_ns`: the sender's stamp
/// mapped onto this clock, within the estimate's bound of the truth. The send time is never
/// taken later than the arrival `arrival_ns` (the transit is at least 0; where the estimate
/// says otherwise the truth is closer to the arrival). Without an estimate the transit is
/// unknown and taken as 0: `arrival_ns - age_ns`, later than the truth by the transit. Either
/// way a stamp at or before the topic's previous stamp `last` becomes `last + 1`, so a
/// topic's stamps never go back.
pub fn restamp(
    arrival_ns: u64,
    send_ns: u64,
    age_ns: u64,
    offset_ns: Option<i64>,
    last: Option<u64>,
) -> (u64, Option<u64>) {
    let mapped = offset_ns.map(|theta| {
        let send_here = (send_ns as i128 - theta as i128).clamp(0, arrival_ns as i128) as u64;
        send_here.saturating_sub(age_ns)
    });
    let s = mapped.unwrap_or_else(|| arrival_ns.saturating_sub(age_ns));
    let stamp = match last {
        Some(l) if s <= l => l + 1,
        _ => s,
    };
    (stamp, mapped)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_round_trip_gives_the_offset_and_its_bound_whatever_the_one_way_times() {
        // the peer's clock is 1000 s ahead; out 30 us, back 70 us, 5 us turnaround
        let off = 1_000_000_000_000i64;
        let t0 = 5_000_000u64;
        let t1 = t0 + off as u64 + 30_000;
        let t2 = t1 + 5_000;
        let t3 = t2 - off as u64 + 70_000;
        let s = Sample::new(t0, t1, t2, t3).unwrap();
        assert_eq!(s.rtt_ns, 100_000);
        // (30 - 70) / 2 = -20 us off, within rtt/2 = 50 us
        assert_eq!(s.offset_ns, off - 20_000);
        assert!((s.offset_ns - off).unsigned_abs() <= s.rtt_ns / 2);
        // a clock behind works the same
        let t0 = 2 * off as u64;
        let s = Sample::new(t0, t0 - off as u64 + 10, t0 - off as u64 + 11, t0 + 30).unwrap();
        assert_eq!((s.rtt_ns, s.offset_ns), (29, -off - 4));
        // impossible times are no sample
        assert_eq!(Sample::new(10, 0, 0, 5), None);
        assert_eq!(Sample::new(0, 10, 5, 20), None);
        assert_eq!(Sample::new(0, 0, 100, 20), None);
    }

    #[test]
    fn the_estimate_is_the_recent_sample_with_the_smallest_bound() {
        let mut f = OffsetFilter::default();
        assert_eq!(f.estimate(0), None);
        let at = |t3_ns, rtt_ns, offset_ns| Sample {
            t3_ns,
            rtt_ns,
            offset_ns,
        };
        f.add(at(1_000_000_000, 400_000, 7));
        f.add(at(1_100_000_000, 100_000, 8));
        f.add(at(1_200_000_000, 300_000, 9));
        let e = f.estimate(1_200_000_000).unwrap();
        // 50 us + 100 ms of drift (10 us) beats 150 us
        assert_eq!((e.offset_ns, e.bound_ns, e.rtt_ns), (8, 60_000, 100_000));
        // a sample falls out of the window after OFFSET_WINDOW newer ones
        for i in 0..OFFSET_WINDOW as u64 - 1 {
            f.add(at(2_000_000_000 + i, 500_000, 1));
        }
        assert_eq!(f.estimate(2_000_000_000).unwrap().offset_ns, 9);
        f.add(at(3_000_000_000, 500_000, 1));
        assert_eq!(f.estimate(3_000_000_000).unwrap().offset_ns, 1);
        // an old sample's bound grows with the drift
        let s = at(0, 0, 0);
        assert_eq!(s.bound_at(10_000_000_000), 10_000 * DRIFT_PPM);
    }

    #[test]
    fn both_bridges_estimates_combined_cancel_an_error_they_share_and_keep_a_true_bound() {
        let off = 1_000_000_000_000i64;
        // both pings 40 us slower than their answers: each estimate 20 us too high
        let own = Estimate {
            offset_ns: off + 20_000,
            bound_ns: 50_000,
            rtt_ns: 100_000,
        };
        let peer = PeerEstimate {
            offset_ns: -off + 20_000,
            bound_ns: 60_000,
            at_ns: 1_000_000_000,
        };
        let c = combine(Some(own), Some(peer), 1_000_000_000).unwrap();
        assert_eq!(c.offset_ns, off);
        assert_eq!(c.bound_ns, 55_001);
        // the peer's bound grows with the drift since its pong
        let later = combine(Some(own), Some(peer), 1_100_000_000).unwrap();
        assert_eq!(later.bound_ns, 60_001);
        // whatever the two errors within their bounds, the truth is within the mean bound
        for (eo, ep) in [
            (50_000, -60_000),
            (-50_000, 60_000),
            (50_000, 60_000),
            (0, 0),
        ] {
            let o = Estimate {
                offset_ns: off + eo,
                ..own
            };
            let p = PeerEstimate {
                offset_ns: -off + ep,
                ..peer
            };
            let c = combine(Some(o), Some(p), peer.at_ns).unwrap();
            assert!(c.offset_ns.abs_diff(off) <= c.bound_ns, "{eo} {ep}: {c:?}");
        }
        // one alone is used alone
        assert_eq!(combine(Some(own), None, 0), Some(own));
        assert_eq!(
            combine(None, Some(peer), peer.at_ns).map(|e| (e.offset_ns, e.bound_ns)),
            Some((off - 20_000, 60_000))
        );
        assert_eq!(combine(None, None, 0), None);
    }

    #[test]
    fn the_stamp_is_the_senders_mapped_onto_this_clock_and_never_goes_back() {
        let off = 1_000_000_000_000i64;
        // sent at 900 us here (= 900 us + 1000 s there), 300 ns old; arrived at 1000 us
        let send = 900_000 + off as u64;
        assert_eq!(
            restamp(1_000_000, send, 300, Some(off), None),
            (899_700, Some(899_700))
        );
        // an estimate putting the send after the arrival: the arrival
        assert_eq!(
            restamp(1_000_000, send, 300, Some(off - 200_000), None),
            (999_700, Some(999_700))
        );
        // no estimate yet: arrival less the age
        assert_eq!(restamp(1_000_000, send, 300, None, None), (999_700, None));
        // never at or before the previous stamp
        assert_eq!(
            restamp(1_000_000, send, 300, Some(off), Some(899_700)),
            (899_701, Some(899_700))
        );
        assert_eq!(
            restamp(1_000_000, send, 300, None, Some(2_000_000)).0,
            2_000_001
        );
        // nothing below 0
        assert_eq!(restamp(100, 0, 300, Some(off), None), (0, Some(0)));
        assert_eq!(restamp(100, send, 300, None, None), (0, None));
    }
}
