//! Smooth reference trajectories of the task phases: minimum-jerk point-to-point moves (the
//! palm in approach/home, the fingertips in close/release) and constant-velocity segments
//! with blended ends (the object reference of the coordinated phases, whose constant part
//! gives the ramp error of Section 5.1).
//!
//! A pose path interpolates the position linearly and the rotation along the geodesic
//! R(s) = exp(s log(R1 R0^T)) R0, so that its twist (v, w) in frame 0 is s_dot times the
//! constant displacement: it matches the goal-frame integration (4.29).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

/// The minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and ds/dtau, tau in [0, 1]
/// (clamped outside).
pub fn min_jerk(tau: f64) -> (f64, f64) {
    if tau <= 0.0 {
        return (0.0, 0.0);
    }
    if tau >= 1.0 {
        return (1.0, 0.0);
    }
    let t2 = tau * tau;
    let t3 = t2 * tau;
    (
        t3 * (10.0 - 15.0 * tau + 6.0 * t2),
        30.0 * t2 * (1.0 - 2.0 * tau + t2),
    )
}

/// A path parameter s(t) from 0 to 1: a time law over the path of a move.
pub trait TimeLaw {
    /// s(t) and s_dot(t) (1/s) at `t` s after the start; s = 1, s_dot = 0 past the end.
    fn at(&self, t: f64) -> (f64, f64);
    /// Total duration, s.
    fn duration(&self) -> f64;
}

/// Minimum-jerk time law over `duration` s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinJerk {
    /// duration, s (> 0)
    pub duration: f64,
}

impl TimeLaw for MinJerk {
    fn at(&self, t: f64) -> (f64, f64) {
        let (s, ds) = min_jerk(t / self.duration);
        (s, ds / self.duration)
    }
    fn duration(&self) -> f64 {
        self.duration
    }
}

/// Constant path speed `rate` (1/s) with blended ends: the speed rises as the C1 smoothstep
/// 3u^2 - 2u^3 over `blend` s, stays constant, and falls symmetrically. Duration
/// 1 / rate + blend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlendedRamp {
    rate: f64,
    blend: f64,
}

impl BlendedRamp {
    /// A ramp covering the path in `path_time` s at constant speed (plus `blend`); the blend
    /// is shortened to `path_time` if longer, so a constant-speed part always exists.
    pub fn new(path_time: f64, blend: f64) -> Self {
        let path_time = path_time.max(1e-9);
        Self {
            rate: 1.0 / path_time,
            blend: blend.clamp(0.0, path_time),
        }
    }

    /// Constant path speed, 1/s.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The constant-speed interval [start, end], s from the start.
    pub fn constant_part(&self) -> (f64, f64) {
        (self.blend, self.duration() - self.blend)
    }

    fn rise(&self, t: f64) -> (f64, f64) {
        if self.blend <= 0.0 {
            return (self.rate * t, self.rate);
        }
        let u = (t / self.blend).clamp(0.0, 1.0);
        (
            self.rate * self.blend * (u * u * u - 0.5 * u * u * u * u),
            self.rate * u * u * (3.0 - 2.0 * u),
        )
    }
}

impl TimeLaw for BlendedRamp {
    fn at(&self, t: f64) -> (f64, f64) {
        let total = self.duration();
        if t <= 0.0 {
            (0.0, 0.0)
        } else if t >= total {
            (1.0, 0.0)
        } else if t < self.blend {
            self.rise(t)
        } else if t > total - self.blend {
            let (s, ds) = self.rise(total - t);
            (1.0 - s, ds)
        } else {
            (
                0.5 * self.rate * self.blend + self.rate * (t - self.blend),
                self.rate,
            )
        }
    }
    fn duration(&self) -> f64 {
        1.0 / self.rate + self.blend
    }
}

/// A straight pose path from `from` to `to` (frame 0): position along the segment, rotation
/// along the geodesic, both driven by one path parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePath {
    from: Isometry3<f64>,
    translation: Vector3<f64>,
    rotation: Vector3<f64>,
}

impl PosePath {
    /// The path from `from` to `to`.
    pub fn new(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Self {
        Self {
            from: *from,
            translation: to.translation.vector - from.translation.vector,
            rotation: (to.rotation * from.rotation.inverse()).scaled_axis(),
        }
    }

    /// The path from `from` by a translation `translate` (frame 0, m) and a rotation
    /// `rotate` (scaled axis in frame 0, rad) about the moving frame's origin.
    pub fn by(from: &Isometry3<f64>, translate: Vector3<f64>, rotate: Vector3<f64>) -> Self {
        Self {
            from: *from,
            translation: translate,
            rotation: rotate,
        }
    }

    /// Path length in translation, m.
    pub fn length(&self) -> f64 {
        self.translation.norm()
    }

    /// Path length in rotation, rad.
    pub fn angle(&self) -> f64 {
        self.rotation.norm()
    }

    /// Pose at path parameter `s` and twist (v, w) in frame 0 for path speed `ds` (1/s).
    pub fn at(&self, s: f64, ds: f64) -> (Isometry3<f64>, Vector6<f64>) {
        let q = UnitQuaternion::from_scaled_axis(self.rotation * s) * self.from.rotation;
        let p = self.from.translation.vector + self.translation * s;
        let v = self.translation * ds;
        let w = self.rotation * ds;
        (
            Isometry3::from_parts(Translation3::from(p), q),
            Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z),
        )
    }

    /// The end pose.
    pub fn end(&self) -> Isometry3<f64> {
        self.at(1.0, 0.0).0
    }
}

/// A straight fingertip move (palm frame) under a minimum-jerk law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMove {
    /// start, m
    pub from: Vector3<f64>,
    /// end, m
    pub to: Vector3<f64>,
    /// time law
    pub law: MinJerk,
}

impl PointMove {
    /// Position and velocity at `t` s from the start.
    pub fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (s, ds) = self.law.at(t);
        let d = self.to - self.from;
        (self.from + d * s, d * ds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_is_continuous_and_reaches_one() {
        let r = BlendedRamp::new(2.0, 0.5);
        assert!((r.duration() - 2.5).abs() < 1e-12);
        let mut prev = r.at(0.0);
        let n = 25_000;
        for k in 1..=n {
            let t = k as f64 * r.duration() / n as f64;
            let cur = r.at(t);
            // position continuous, and its increments match the speed (no jump in s or s_dot)
            let dt = r.duration() / n as f64;
            assert!(
                (cur.0 - prev.0 - 0.5 * (cur.1 + prev.1) * dt).abs() < 1e-8,
                "t {t}"
            );
            assert!((cur.1 - prev.1).abs() < 1e-3, "speed jump at {t}");
            prev = cur;
        }
        assert!((prev.0 - 1.0).abs() < 1e-12 && prev.1 == 0.0);
        let (a, b) = r.constant_part();
        assert!((r.at(0.5 * (a + b)).1 - 0.5).abs() < 1e-12);
    }

    #[test]
    fn min_jerk_ends_at_rest() {
        assert_eq!(min_jerk(0.0), (0.0, 0.0));
        assert_eq!(min_jerk(1.0), (1.0, 0.0));
        let (s, ds) = min_jerk(0.5);
        assert!((s - 0.5).abs() < 1e-12 && (ds - 1.875).abs() < 1e-12);
    }

    #[test]
    fn pose_path_twist_integrates_to_the_path() {
        let a = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.2, -0.1, 0.3));
        let b = Isometry3::new(Vector3::new(0.0, 0.25, 0.2), Vector3::new(-0.3, 0.4, 0.1));
        let path = PosePath::new(&a, &b);
        let law = MinJerk { duration: 1.0 };
        let mut x = a;
        let n = 2000;
        for k in 0..n {
            let t = (k as f64 + 0.5) / n as f64;
            let (s, ds) = law.at(t);
            let (_, tw) = path.at(s, ds);
            x = handarm_control::frames::integrate_pose(&x, &tw, 1.0 / n as f64);
        }
        assert!((x.translation.vector - b.translation.vector).norm() < 1e-6);
        assert!(x.rotation.angle_to(&b.rotation) < 1e-6);
        assert!(path.end().rotation.angle_to(&b.rotation) < 1e-12);
    }
}
