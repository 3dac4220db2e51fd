//! The PUMA 260's own joint velocity servo (part of the plant, docs/DESIGN.md): per joint a PI
//! law on the velocity error with gravity feed-forward and a torque limit,
//! `tau = sat(g(q) + kp e + ki int e)`, `e = qd_ref - qd`, run at the servo rate with the
//! torque held in between (zero-order hold, as the amplifiers do). The integrator is frozen
//! while the output saturates in the direction of the error (conditional integration,
//! anti-windup). Non-finite references count as zero.

use crate::scene::ServoConfig;

/// State of the arm servo.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmServo {
    /// gains and limits
    pub config: ServoConfig,
    /// integral of the velocity error, rad
    pub integral: [f64; 6],
    /// torque being applied, N m
    pub torque: [f64; 6],
    /// servo updates that saturated some joint
    pub saturations: u64,
}

impl ArmServo {
    /// A servo at rest.
    pub fn new(config: ServoConfig) -> Self {
        Self {
            config,
            integral: [0.0; 6],
            torque: [0.0; 6],
            saturations: 0,
        }
    }

    /// One servo cycle of length `dt`: new torques from the reference, the measured joint
    /// velocities and the gravity torques `gravity` (used if feed-forward is on).
    pub fn update(
        &mut self,
        qd_ref: &[f64; 6],
        qd: &[f64; 6],
        gravity: &[f64; 6],
        dt: f64,
    ) -> [f64; 6] {
        let c = &self.config;
        let mut saturated = false;
        for j in 0..6 {
            let r = if qd_ref[j].is_finite() {
                qd_ref[j]
            } else {
                0.0
            };
            let e = r - qd[j];
            let ff = if c.gravity_feedforward {
                gravity[j]
            } else {
                0.0
            };
            let trial = self.integral[j] + e * dt;
            let raw = ff + c.kp[j] * e + c.ki[j] * trial;
            let lim = c.torque_limit[j];
            let out = raw.clamp(-lim, lim);
            if out != raw {
                saturated = true;
                // integrate only if that moves the output back from the limit
                if (raw > lim && e < 0.0) || (raw < -lim && e > 0.0) {
                    self.integral[j] = trial;
                }
            } else {
                self.integral[j] = trial;
            }
            self.torque[j] = out;
        }
        if saturated {
            self.saturations += 1;
        }
        self.torque
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ServoConfig {
        ServoConfig {
            kp: [1.0; 6],
            ki: [10.0; 6],
            torque_limit: [2.0; 6],
            rate_hz: 1000,
            gravity_feedforward: true,
        }
    }

    #[test]
    fn integrates_error_and_limits_torque() {
        let mut s = ArmServo::new(cfg());
        let t = s.update(&[0.5; 6], &[0.0; 6], &[0.3; 6], 0.001);
        assert!((t[0] - (0.3 + 0.5 + 10.0 * 0.0005)).abs() < 1e-12);
        let t = s.update(&[100.0; 6], &[0.0; 6], &[0.0; 6], 0.001);
        assert!(t.iter().all(|&x| x == 2.0));
        assert_eq!(s.saturations, 1);
        // no windup while saturated in the direction of the error
        let i = s.integral[0];
        s.update(&[100.0; 6], &[0.0; 6], &[0.0; 6], 0.001);
        assert_eq!(s.integral[0], i);
        let t = s.update(&[f64::NAN; 6], &[0.0; 6], &[0.0; 6], 0.001);
        assert!(t[0].is_finite());
    }
}
