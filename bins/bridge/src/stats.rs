//! What a bridge measured over its run, in bounded memory: log-bucketed histograms of
//! nanosecond times, and the `--stats-file` JSON.

use serde_json::{Value, json};

/// Sub-buckets per power of two: a quantile is read within 1/32 (3 %) of the true value.
const SUB_BITS: u32 = 5;
const SUB: usize = 1 << SUB_BITS;
/// Buckets: values below [`SUB`] exactly, then [`SUB`] per power of two up to 2^64.
const BUCKETS: usize = (64 - SUB_BITS as usize + 1) * SUB;

/// A histogram of nanosecond times over a whole run: a fixed 15 KiB however long the run,
/// every value counted, quantiles read within 1/32 of the true value, the maximum exact.
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Vec<u64>,
    n: u64,
    max: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            counts: vec![0; BUCKETS],
            n: 0,
            max: 0,
        }
    }
}

fn index(v: u64) -> usize {
    if v < SUB as u64 {
        return v as usize;
    }
    let shift = 63 - v.leading_zeros() - SUB_BITS;
    (shift as usize + 1) * SUB + ((v >> shift) as usize & (SUB - 1))
}

/// The largest value of bucket `i`.
fn upper(i: usize) -> u64 {
    if i < SUB {
        return i as u64;
    }
    let shift = (i / SUB - 1) as u32;
    let lower = ((SUB + i % SUB) as u64) << shift;
    lower + ((1u64 << shift) - 1)
}

impl Histogram {
    /// Counts one value.
    pub fn record(&mut self, v: u64) {
        self.counts[index(v)] += 1;
        self.n += 1;
        self.max = self.max.max(v);
    }

    /// Values counted.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// The largest value counted (0 if none).
    pub fn max(&self) -> u64 {
        self.max
    }

    /// The `q` quantile (0..=1): the upper end of the bucket holding the value of rank
    /// `ceil(q n)`, at most the maximum; `None` if nothing was counted.
    pub fn quantile(&self, q: f64) -> Option<u64> {
        if self.n == 0 {
            return None;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(upper(i).min(self.max));
            }
        }
        Some(self.max)
    }

    /// `{"count", "p50_us", "p99_us", "max_us"}` (the quantiles null if nothing was counted).
    pub fn json_us(&self) -> Value {
        let us = |v: Option<u64>| v.map(|ns| ns as f64 / 1e3);
        json!({
            "count": self.n,
            "p50_us": us(self.quantile(0.5)),
            "p99_us": us(self.quantile(0.99)),
            "max_us": us((self.n > 0).then_some(self.max)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_falls_in_a_bucket_whose_upper_end_is_within_a_32nd() {
        let mut v = 1u64;
        while v < u64::MAX / 3 {
            for x in [v, v + 1, v * 3 / 2, v * 2 - 1] {
                let i = index(x);
                assert!(i < BUCKETS, "{x}");
                let up = upper(i);
                assert!(up >= x && up - x <= x / 32, "{x}: bucket {i} up to {up}");
                assert!(i == 0 || upper(i - 1) < x, "{x}: bucket {i} not the first");
            }
            v *= 3;
        }
        assert_eq!(index(u64::MAX), BUCKETS - 1);
        assert_eq!(upper(BUCKETS - 1), u64::MAX);
    }

    #[test]
    fn quantiles_come_within_a_32nd_and_the_max_is_exact() {
        let mut h = Histogram::default();
        assert_eq!(h.quantile(0.5), None);
        assert_eq!(h.json_us()["p50_us"], Value::Null);
        // 1..=10000 us
        for i in 1..=10_000u64 {
            h.record(i * 1000);
        }
        let near = |got: u64, want: u64| got >= want && got - want <= want / 32;
        assert!(near(h.quantile(0.5).unwrap(), 5_000_000));
        assert!(near(h.quantile(0.99).unwrap(), 9_900_000));
        assert_eq!(h.quantile(1.0), Some(10_000_000));
        assert_eq!((h.count(), h.max()), (10_000, 10_000_000));
        let j = h.json_us();
        assert_eq!(j["max_us"], 10_000.0);
        assert_eq!(j["count"], 10_000);
        // a single value is every quantile
        let mut one = Histogram::default();
        one.record(12_345);
        assert_eq!(one.quantile(0.0), Some(12_345));
        assert_eq!(one.quantile(0.99), Some(12_345));
    }
}
