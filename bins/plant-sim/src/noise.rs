//! Seeded, deterministic sensor noise and quantization (no external RNG crate: SplitMix64
//! and Box-Muller are enough, and the stream is fixed for a given seed on every platform).

/// The SplitMix64 generator (Steele, Lea, Flood 2014).
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
    spare: Option<f64>,
}

impl SplitMix64 {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare: None,
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box-Muller, the second value cached).
    pub fn next_gaussian(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.next_f64(); // (0, 1]
        let u2 = self.next_f64();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// A reading: `x` plus Gaussian noise of standard deviation `sigma`, then rounded to a
/// multiple of `quantum` (0 disables either).
pub fn measure(rng: &mut SplitMix64, x: f64, sigma: f64, quantum: f64) -> f64 {
    let y = if sigma > 0.0 {
        x + sigma * rng.next_gaussian()
    } else {
        x
    };
    if quantum > 0.0 {
        (y / quantum).round() * quantum
    } else {
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_moments_and_is_seeded() {
        let mut a = SplitMix64::new(7);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = a.next_gaussian();
            s1 += z;
            s2 += z * z;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
        let (mut b, mut c) = (SplitMix64::new(7), SplitMix64::new(8));
        let mut d = SplitMix64::new(7);
        assert_eq!(b.next_u64(), d.next_u64());
        assert_ne!(b.next_u64(), c.next_u64());
    }

    #[test]
    fn quantization_rounds_to_the_quantum() {
        let mut r = SplitMix64::new(1);
        assert_eq!(measure(&mut r, 0.0123, 0.0, 0.01), 0.01);
        assert_eq!(measure(&mut r, 0.0151, 0.0, 0.01), 0.02);
        assert_eq!(measure(&mut r, 0.0151, 0.0, 0.0), 0.0151);
    }
}
