//! Per-cycle timing statistics without per-cycle allocation: fixed-capacity windows of
//! samples, summarized (p50/p99/max) when a status sample is due.

/// p50, p99 and maximum of a set of durations, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    /// Number of samples summarized.
    pub count: usize,
    /// Median, ns.
    pub p50: u64,
    /// 99th percentile (nearest rank), ns.
    pub p99: u64,
    /// Maximum, ns.
    pub max: u64,
}

/// A ring of the last `capacity` samples, ns, with preallocated scratch for the summary.
#[derive(Debug, Clone)]
pub struct Window {
    ring: Vec<u64>,
    scratch: Vec<u64>,
    next: usize,
    len: usize,
}

impl Window {
    /// A window of `capacity` samples (allocated here, never again).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            ring: vec![0; capacity],
            scratch: vec![0; capacity],
            next: 0,
            len: 0,
        }
    }

    /// Adds a sample; the oldest falls out when full.
    pub fn record(&mut self, ns: u64) {
        self.ring[self.next] = ns;
        self.next = (self.next + 1) % self.ring.len();
        self.len = (self.len + 1).min(self.ring.len());
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The samples held, in no particular order.
    pub fn samples(&self) -> &[u64] {
        &self.ring[..self.len]
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }

    /// p50/p99/max of the samples held (nearest-rank percentiles; zeros when empty).
    pub fn summary(&mut self) -> Summary {
        let n = self.len;
        if n == 0 {
            return Summary::default();
        }
        let s = &mut self.scratch[..n];
        s.copy_from_slice(&self.ring[..n]);
        s.sort_unstable();
        let rank = |p: f64| s[((p * n as f64).ceil() as usize).clamp(1, n) - 1];
        Summary {
            count: n,
            p50: rank(0.50),
            p99: rank(0.99),
            max: s[n - 1],
        }
    }
}

/// Timing of the cycles of one executor.
#[derive(Debug, Clone)]
pub struct CycleStats {
    /// Measured wake-to-wake periods.
    pub period: Window,
    /// Wake-up lateness: wake time minus deadline.
    pub lateness: Window,
    /// Time spent in the cycle function.
    pub compute: Window,
    /// Cycles run since start.
    pub cycles: u64,
    /// Deadlines missed since start.
    pub overruns: u64,
}

impl CycleStats {
    /// Windows of `capacity` samples each.
    pub fn new(capacity: usize) -> Self {
        Self {
            period: Window::new(capacity),
            lateness: Window::new(capacity),
            compute: Window::new(capacity),
            cycles: 0,
            overruns: 0,
        }
    }

    /// Starts new windows (after a status sample went out); counters keep running.
    pub fn clear_windows(&mut self) {
        self.period.clear();
        self.lateness.clear();
        self.compute.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_by_nearest_rank() {
        let mut w = Window::new(200);
        for v in 1..=100 {
            w.record(v);
        }
        assert_eq!(
            w.summary(),
            Summary {
                count: 100,
                p50: 50,
                p99: 99,
                max: 100
            }
        );
        w.clear();
        assert!(w.is_empty());
        assert_eq!(w.summary(), Summary::default());
        w.record(7);
        assert_eq!(
            w.summary(),
            Summary {
                count: 1,
                p50: 7,
                p99: 7,
                max: 7
            }
        );
    }

    #[test]
    fn ring_keeps_the_newest() {
        let mut w = Window::new(3);
        for v in [100, 1, 2, 3] {
            w.record(v);
        }
        assert_eq!(w.len(), 3);
        assert_eq!(w.summary().max, 3);
    }
}
