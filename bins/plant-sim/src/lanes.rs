//! Four `f64` lanes, one per finger, for the parts of the plant that do the same thing for
//! the four fingers (`hand_tree`, `finger::DriveLanes`). The operations are plain arrays of
//! four that LLVM turns into one 256-bit instruction inside a function compiled with AVX2
//! (the callers' `#[target_feature]` wrappers), two 128-bit ones otherwise.

use std::ops::{Add, Mul, Sub};

/// Lanes: the fingers.
pub(crate) const LANES: usize = 4;

/// Whether this CPU runs the 256-bit lane code (AVX2 and FMA).
pub(crate) fn wide_lanes_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// One `f64` per finger.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct F4(pub(crate) [f64; LANES]);

impl F4 {
    #[inline(always)]
    pub(crate) fn splat(x: f64) -> Self {
        F4([x; LANES])
    }
    #[inline(always)]
    pub(crate) fn from_fn(f: impl Fn(usize) -> f64) -> Self {
        F4([f(0), f(1), f(2), f(3)])
    }
    #[inline(always)]
    pub(crate) fn sum(self) -> f64 {
        (self.0[0] + self.0[1]) + (self.0[2] + self.0[3])
    }
}

impl F4 {
    #[inline(always)]
    pub(crate) fn sqrt(self) -> Self {
        F4::from_fn(|l| self.0[l].sqrt())
    }
    /// `max(x, 0)` per lane (a NaN gives 0, as `f64::max` does)
    #[inline(always)]
    pub(crate) fn max0(self) -> Self {
        F4::from_fn(|l| self.0[l].max(0.0))
    }
}

impl Add for F4 {
    type Output = F4;
    #[inline(always)]
    fn add(self, o: F4) -> F4 {
        let (a, b) = (self.0, o.0);
        F4([a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]])
    }
}

impl Sub for F4 {
    type Output = F4;
    #[inline(always)]
    fn sub(self, o: F4) -> F4 {
        let (a, b) = (self.0, o.0);
        F4([a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]])
    }
}

impl Mul for F4 {
    type Output = F4;
    #[inline(always)]
    fn mul(self, o: F4) -> F4 {
        let (a, b) = (self.0, o.0);
        F4([a[0] * b[0], a[1] * b[1], a[2] * b[2], a[3] * b[3]])
    }
}

impl std::ops::Div for F4 {
    type Output = F4;
    #[inline(always)]
    fn div(self, o: F4) -> F4 {
        let (a, b) = (self.0, o.0);
        F4([a[0] / b[0], a[1] / b[1], a[2] / b[2], a[3] / b[3]])
    }
}
