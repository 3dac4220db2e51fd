//! The lane algebra of the plant: four `f64` lanes, one per finger, for the parts that do
//! the same thing for the four fingers (`hand_tree`, `finger::DriveLanes`).
//!
//! * [`F64x4`]: one `f64` per finger, plain arrays of four that LLVM turns into one 256-bit
//!   instruction inside a function compiled with AVX2, two 128-bit ones otherwise;
//! * [`Vec3x4`], [`Mat3x4`], [`Inertia0x4`]: a 3-vector, a 3x3 matrix and a spatial inertia
//!   about the base origin (`fast_tree::Inertia0`) per finger, each component a lane value,
//!   and [`advance_sin_cos4`], the incremental `sin q`, `cos q` of `fast_tree` on lanes;
//! * [`lane_dispatch!`]: the runtime choice between the AVX2 copy and the portable copy of
//!   one lane body, written once for every caller.

use std::ops::{Add, AddAssign, Mul, Sub};

use nalgebra::{Matrix3, Vector3};

use crate::fast_tree::Inertia0;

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

/// Writes a lane method once and runs it in 256-bit registers where the CPU has them.
///
/// From one body this generates three methods of the surrounding `impl` block:
/// * `$lanes`, the body itself, `#[inline(always)]`, so that it is compiled for the features
///   of whichever function it is inlined into (other lane bodies call it directly);
/// * `$wide`, on x86-64 only, the same body inlined into a
///   `#[target_feature(enable = "avx2,fma")]` function;
/// * `$name`, the dispatch (`#[inline]`, a branch and a call): `$wide` if `self.wide`,
///   `$lanes` otherwise.
///
/// The type must have a `wide: bool` field that is only ever true when
/// [`wide_lanes_available`] said so (set at construction and by `set_wide`, both through
/// `wide && wide_lanes_available()`). That is what makes the one `unsafe` call sound: a
/// `#[target_feature]` function may only run on a CPU with those features, and `wide` was
/// set from their detection at start.
///
/// ```ignore
/// lane_dispatch! {
///     /// What the method does (the doc goes on the dispatch).
///     fn solve_dispatch / solve_wide / solve_lanes(&self, b: &mut [f64]) {
///         /* lane code */
///     }
/// }
/// ```
macro_rules! lane_dispatch {
    (
        $(#[$doc:meta])*
        $vis:vis fn $name:ident / $wide:ident / $lanes:ident
            (&mut $this:ident $(, $arg:ident : $ty:ty)* $(,)?) $(-> $ret:ty)?
        $body:block
    ) => {
        $crate::lanes::lane_dispatch!(@emit [$(#[$doc])*] $vis $name $wide $lanes
            [&mut $this] $this [$($arg: $ty),*] [$($ret)?] $body);
    };
    (
        $(#[$doc:meta])*
        $vis:vis fn $name:ident / $wide:ident / $lanes:ident
            (&$this:ident $(, $arg:ident : $ty:ty)* $(,)?) $(-> $ret:ty)?
        $body:block
    ) => {
        $crate::lanes::lane_dispatch!(@emit [$(#[$doc])*] $vis $name $wide $lanes
            [&$this] $this [$($arg: $ty),*] [$($ret)?] $body);
    };
    (@emit [$($doc:tt)*] $vis:vis $name:ident $wide:ident $lanes:ident
        [$($recv:tt)*] $this:ident [$($arg:ident : $ty:ty),*] [$($ret:ty)?] $body:block
    ) => {
        $($doc)*
        #[inline]
        $vis fn $name($($recv)*, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if $this.wide {
                // SAFETY: `wide` is only true when `wide_lanes_available` detected AVX2 and
                // FMA at start, all that the `#[target_feature]` function requires.
                return unsafe { $this.$wide($($arg),*) };
            }
            $this.$lanes($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $wide($($recv)*, $($arg: $ty),*) $(-> $ret)? {
            $this.$lanes($($arg),*)
        }

        #[inline(always)]
        fn $lanes($($recv)*, $($arg: $ty),*) $(-> $ret)? $body
    };
}
pub(crate) use lane_dispatch;

/// One `f64` per finger.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct F64x4(pub(crate) [f64; LANES]);

impl F64x4 {
    #[inline(always)]
    pub(crate) fn splat(x: f64) -> Self {
        F64x4([x; LANES])
    }
    #[inline(always)]
    pub(crate) fn from_fn(f: impl Fn(usize) -> f64) -> Self {
        F64x4([f(0), f(1), f(2), f(3)])
    }
    #[inline(always)]
    pub(crate) fn sum(self) -> f64 {
        (self.0[0] + self.0[1]) + (self.0[2] + self.0[3])
    }
}

impl F64x4 {
    #[inline(always)]
    pub(crate) fn sqrt(self) -> Self {
        F64x4::from_fn(|l| self.0[l].sqrt())
    }
    /// `max(x, 0)` per lane (a NaN gives 0, as `f64::max` does)
    #[inline(always)]
    pub(crate) fn max0(self) -> Self {
        F64x4::from_fn(|l| self.0[l].max(0.0))
    }
}

impl Add for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn add(self, o: F64x4) -> F64x4 {
        let (a, b) = (self.0, o.0);
        F64x4([a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]])
    }
}

impl Sub for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn sub(self, o: F64x4) -> F64x4 {
        let (a, b) = (self.0, o.0);
        F64x4([a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]])
    }
}

impl Mul for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn mul(self, o: F64x4) -> F64x4 {
        let (a, b) = (self.0, o.0);
        F64x4([a[0] * b[0], a[1] * b[1], a[2] * b[2], a[3] * b[3]])
    }
}

impl std::ops::Div for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn div(self, o: F64x4) -> F64x4 {
        let (a, b) = (self.0, o.0);
        F64x4([a[0] / b[0], a[1] / b[1], a[2] / b[2], a[3] / b[3]])
    }
}

/// `advance_sin_cos` on four lanes.
#[inline(always)]
pub(crate) fn advance_sin_cos4(sn: F64x4, cs: F64x4, d: F64x4) -> (F64x4, F64x4) {
    let c = |x: f64| F64x4::splat(x);
    let d2 = d * d;
    let sd = d + d * d2 * (c(-1.0 / 6.0) + d2 * (c(1.0 / 120.0) + d2 * c(-1.0 / 5040.0)));
    let cd = c(1.0)
        + d2 * (c(-0.5) + d2 * (c(1.0 / 24.0) + d2 * (c(-1.0 / 720.0) + d2 * c(1.0 / 40320.0))));
    (sn * cd + cs * sd, cs * cd - sn * sd)
}

/// One 3-vector per finger.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Vec3x4 {
    pub(crate) x: F64x4,
    pub(crate) y: F64x4,
    pub(crate) z: F64x4,
}

impl Vec3x4 {
    #[inline(always)]
    pub(crate) fn splat(v: &Vector3<f64>) -> Self {
        Vec3x4 {
            x: F64x4::splat(v.x),
            y: F64x4::splat(v.y),
            z: F64x4::splat(v.z),
        }
    }
    pub(crate) fn from_lanes(v: [Vector3<f64>; LANES]) -> Self {
        Vec3x4 {
            x: F64x4::from_fn(|l| v[l].x),
            y: F64x4::from_fn(|l| v[l].y),
            z: F64x4::from_fn(|l| v[l].z),
        }
    }
    #[inline(always)]
    pub(crate) fn lane(&self, l: usize) -> Vector3<f64> {
        Vector3::new(self.x.0[l], self.y.0[l], self.z.0[l])
    }
    #[inline(always)]
    pub(crate) fn sum(&self) -> Vector3<f64> {
        Vector3::new(self.x.sum(), self.y.sum(), self.z.sum())
    }
    #[inline(always)]
    pub(crate) fn scale(&self, k: F64x4) -> Vec3x4 {
        Vec3x4 {
            x: self.x * k,
            y: self.y * k,
            z: self.z * k,
        }
    }
    #[inline(always)]
    pub(crate) fn dot(&self, o: &Vec3x4) -> F64x4 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    pub(crate) fn cross(&self, o: &Vec3x4) -> Vec3x4 {
        Vec3x4 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
}

impl Add for Vec3x4 {
    type Output = Vec3x4;
    #[inline(always)]
    fn add(self, o: Vec3x4) -> Vec3x4 {
        Vec3x4 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}

impl Sub for Vec3x4 {
    type Output = Vec3x4;
    #[inline(always)]
    fn sub(self, o: Vec3x4) -> Vec3x4 {
        Vec3x4 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}

impl AddAssign for Vec3x4 {
    #[inline(always)]
    fn add_assign(&mut self, o: Vec3x4) {
        *self = *self + o;
    }
}

/// One 3x3 matrix per finger, rows of lanes.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Mat3x4(pub(crate) [[F64x4; 3]; 3]);

impl Mat3x4 {
    #[inline]
    pub(crate) fn splat(m: &Matrix3<f64>) -> Self {
        let mut r = Mat3x4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = F64x4::splat(m[(i, j)]);
            }
        }
        r
    }
    pub(crate) fn from_lanes(m: [Matrix3<f64>; LANES]) -> Self {
        let mut r = Mat3x4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = F64x4::from_fn(|l| m[l][(i, j)]);
            }
        }
        r
    }
    #[inline]
    pub(crate) fn lane(&self, l: usize) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.0[r][c].0[l])
    }
    #[inline(always)]
    pub(crate) fn sum(&self) -> Matrix3<f64> {
        let mut r = Matrix3::zeros();
        for i in 0..3 {
            for j in 0..3 {
                r[(i, j)] = self.0[i][j].sum();
            }
        }
        r
    }
    #[inline(always)]
    pub(crate) fn mul_v(&self, v: &Vec3x4) -> Vec3x4 {
        let m = &self.0;
        Vec3x4 {
            x: m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            y: m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            z: m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        }
    }
    #[inline(always)]
    pub(crate) fn mul(&self, o: &Mat3x4) -> Mat3x4 {
        let (a, b) = (&self.0, &o.0);
        let mut r = Mat3x4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
            }
        }
        r
    }
    /// `self + a k + b l` (the Rodrigues form of a joint rotation)
    #[inline(always)]
    pub(crate) fn add_scaled2(&self, a: &Mat3x4, k: F64x4, b: &Mat3x4, l: F64x4) -> Mat3x4 {
        let mut r = Mat3x4::default();
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = self.0[i][j] + a.0[i][j] * k + b.0[i][j] * l;
            }
        }
        r
    }
}

impl Add for Mat3x4 {
    type Output = Mat3x4;
    #[inline(always)]
    fn add(self, o: Mat3x4) -> Mat3x4 {
        let mut r = self;
        for i in 0..3 {
            for j in 0..3 {
                r.0[i][j] = r.0[i][j] + o.0[i][j];
            }
        }
        r
    }
}

/// One spatial inertia about the base origin per finger (see `fast_tree::Inertia0`).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Inertia0x4 {
    pub(crate) m: F64x4,
    pub(crate) h: Vec3x4,
    pub(crate) i0: Mat3x4,
}

impl Inertia0x4 {
    /// Momentum `(I0 w + h x v, m v - h x w)` of the motions `(w, v)`.
    #[inline(always)]
    pub(crate) fn apply(&self, w: &Vec3x4, v: &Vec3x4) -> (Vec3x4, Vec3x4) {
        (
            self.i0.mul_v(w) + self.h.cross(v),
            v.scale(self.m) - self.h.cross(w),
        )
    }
    #[inline(always)]
    pub(crate) fn add(&self, o: &Inertia0x4) -> Inertia0x4 {
        Inertia0x4 {
            m: self.m + o.m,
            h: self.h + o.h,
            i0: self.i0 + o.i0,
        }
    }
    /// The four fingers' inertias as one (all about the base origin: a plain sum).
    #[inline(always)]
    pub(crate) fn sum(&self) -> Inertia0 {
        Inertia0 {
            m: self.m.sum(),
            h: self.h.sum(),
            i0: self.i0.sum(),
        }
    }
}
