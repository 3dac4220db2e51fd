//! The actuators' command watchdog: a command that is missing, older than the freshness
//! bound or not finite is not applied, as amplifiers with a watchdog would refuse it.
//! plant-sim is the world and never goes SAFE, so the watchdog only judges, counts and logs
//! each fresh <-> not-applied transition once; the caller applies zero instead.

/// Freshness and validity of one command input. The verdict of each tick decides whether
/// the command is applied; transitions are logged once, bad ticks counted.
#[derive(Debug, Clone)]
pub struct CommandWatch {
    name: String,
    max_age_ns: u64,
    bad: bool,
    bad_ticks: u64,
    non_finite: u64,
    last_non_finite_seq: Option<u64>,
    transitions: u64,
    seen: bool,
}

/// What a [`CommandWatch`] made of a tick's sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// fresh and finite: applied
    Fresh,
    /// never received
    Missing,
    /// older than the freshness bound
    Stale,
    /// a NaN or infinite value
    NonFinite,
}

impl CommandWatch {
    /// A watch for the input `name` with freshness bound `max_age_ns`.
    pub fn new(name: impl Into<String>, max_age_ns: u64) -> Self {
        Self {
            name: name.into(),
            max_age_ns,
            bad: false,
            bad_ticks: 0,
            non_finite: 0,
            last_non_finite_seq: None,
            transitions: 0,
            seen: false,
        }
    }

    /// Whether a sample was ever received.
    pub fn seen(&self) -> bool {
        self.seen
    }

    /// Judges the sample used at `now_ns`: `(seq, stamp_ns, finite)` of the newest usable
    /// sample, or `None` if none was ever received.
    pub fn check(&mut self, sample: Option<(u64, u64, bool)>, now_ns: u64) -> Verdict {
        self.seen |= sample.is_some();
        let verdict = match sample {
            None => Verdict::Missing,
            Some((_, stamp, _)) if now_ns.saturating_sub(stamp) > self.max_age_ns => Verdict::Stale,
            Some((_, _, false)) => Verdict::NonFinite,
            Some(_) => Verdict::Fresh,
        };
        if verdict == Verdict::NonFinite {
            let seq = sample.map(|s| s.0);
            if self.last_non_finite_seq != seq {
                self.last_non_finite_seq = seq;
                self.non_finite += 1;
            }
        }
        let bad = verdict != Verdict::Fresh;
        if bad {
            self.bad_ticks += 1;
        }
        if bad != self.bad {
            self.bad = bad;
            self.transitions += 1;
            if bad {
                tracing::warn!(input = %self.name, ?verdict, now_ns,
                    "command not applied: zero command (watchdog)");
            } else {
                tracing::info!(input = %self.name, now_ns, "command fresh again");
            }
        }
        verdict
    }

    /// Ticks whose command was not applied (missing, stale or non-finite).
    pub fn bad_ticks(&self) -> u64 {
        self.bad_ticks
    }

    /// Distinct samples with a NaN or infinite value.
    pub fn non_finite(&self) -> u64 {
        self.non_finite
    }

    /// Fresh <-> not-applied transitions.
    pub fn transitions(&self) -> u64 {
        self.transitions
    }

    /// The input's name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watch_judges_missing_stale_nan_and_counts() {
        let mut w = CommandWatch::new("arm", 10);
        assert_eq!(w.check(None, 0), Verdict::Missing);
        assert_eq!(w.check(Some((0, 5, true)), 12), Verdict::Fresh);
        assert_eq!(w.check(Some((0, 5, true)), 15), Verdict::Fresh);
        assert_eq!(w.check(Some((0, 5, true)), 16), Verdict::Stale);
        assert_eq!(w.check(Some((1, 16, false)), 16), Verdict::NonFinite);
        assert_eq!(w.check(Some((1, 16, false)), 17), Verdict::NonFinite);
        assert_eq!(w.check(Some((2, 18, true)), 18), Verdict::Fresh);
        assert_eq!(w.bad_ticks(), 4);
        assert_eq!(w.non_finite(), 1, "one bad sample, seen twice");
        // missing -> fresh -> stale (and NaN) -> fresh
        assert_eq!(w.transitions(), 4);
    }
}
