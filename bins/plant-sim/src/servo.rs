//! The PUMA 260's own joint velocity servo (part of the plant, docs/DESIGN.md): per joint a PI
//! law on the velocity error with gravity feed-forward and a torque limit,
//! `tau = sat(g(q) + kp e + ki int e)`, `e = qd_ref - qd`, run at the servo rate with the
//! torque held in between (zero-order hold, as the amplifiers do). The integrator is frozen
//! while the output saturates in the direction of the error (conditional integration,
//! anti-windup). Non-finite references count as zero.
//!
//! The amplifiers also hold each joint within its speed limit (the robot description's
//! joint `velocity`): the reference is clamped to `[-limit, limit]`, and while the measured
//! `|qd|`, or its value one cycle ahead at the last cycle's acceleration, is over the limit
//! (contact forces or gravity driving the joint, or the PI's own overshoot) the servo
//! brakes with its full torque against the motion, its integrator taking the error
//! (then against the motion too) so that it unwinds.

use crate::scene::ServoConfig;

/// State of the arm servo.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmServo {
    /// gains and limits
    pub config: ServoConfig,
    /// joint speed limits, rad/s (the robot description's)
    pub velocity_limit: [f64; 6],
    /// integral of the velocity error, rad
    pub integral: [f64; 6],
    /// torque being applied, N m
    pub torque: [f64; 6],
    /// servo updates that saturated some joint
    pub saturations: u64,
    /// servo updates that braked some joint over its speed limit
    pub speed_limited: u64,
    /// the joint velocities of the last update, rad/s
    last_qd: [f64; 6],
}

impl ArmServo {
    /// A servo at rest holding the joints within `velocity_limit` (rad/s, each > 0).
    pub fn new(config: ServoConfig, velocity_limit: [f64; 6]) -> Self {
        Self {
            config,
            velocity_limit,
            integral: [0.0; 6],
            torque: [0.0; 6],
            saturations: 0,
            speed_limited: 0,
            last_qd: [0.0; 6],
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
        let mut limited = false;
        for j in 0..6 {
            let vmax = self.velocity_limit[j];
            let lim = c.torque_limit[j];
            let r = if qd_ref[j].is_finite() {
                qd_ref[j].clamp(-vmax, vmax)
            } else {
                0.0
            };
            let e = r - qd[j];
            // the speed one cycle ahead at the last cycle's acceleration
            let ahead = 2.0 * qd[j] - self.last_qd[j];
            self.last_qd[j] = qd[j];
            if qd[j].abs() > vmax || (ahead.abs() > vmax && ahead * qd[j] > 0.0) {
                // over the speed limit: full torque against the motion; the integrator
                // takes the error (against the motion too) so it unwinds
                self.torque[j] = -lim.copysign(qd[j]);
                self.integral[j] += e * dt;
                limited = true;
                continue;
            }
            let ff = if c.gravity_feedforward {
                gravity[j]
            } else {
                0.0
            };
            let trial = self.integral[j] + e * dt;
            let raw = ff + c.kp[j] * e + c.ki[j] * trial;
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
        if limited {
            self.speed_limited += 1;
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
        let mut s = ArmServo::new(cfg(), [1000.0; 6]);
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

    /// Six independent joints of inertia `inertia` (kg m^2) under the servo at 1 kHz,
    /// integrated at 10 kHz with the external torque `push` (N m); returns the largest
    /// `|qd| / limit` after `seconds`, per joint.
    fn drive(
        servo: &mut ArmServo,
        inertia: f64,
        qd_ref: [f64; 6],
        push: [f64; 6],
        seconds: f64,
    ) -> [f64; 6] {
        let dt = 1e-4;
        let mut qd = [0.0; 6];
        let mut worst = [0.0f64; 6];
        for step in 0..(seconds / dt) as usize {
            if step % 10 == 0 {
                servo.update(&qd_ref, &qd, &[0.0; 6], 10.0 * dt);
            }
            for j in 0..6 {
                qd[j] += dt * (servo.torque[j] + push[j]) / inertia;
                worst[j] = worst[j].max(qd[j].abs() / servo.velocity_limit[j]);
            }
        }
        worst
    }

    #[test]
    fn a_reference_of_three_times_the_speed_limit_is_held_at_the_limit() {
        let limit = [2.0, 2.0, 2.0, 3.0, 3.0, 3.0];
        let mut s = ArmServo::new(cfg(), limit);
        let qd_ref = std::array::from_fn(|j| 3.0 * limit[j] * if j % 2 == 0 { 1.0 } else { -1.0 });
        let worst = drive(&mut s, 0.05, qd_ref, [0.0; 6], 2.0);
        eprintln!("largest |qd| / limit: {worst:?}");
        for (j, w) in worst.iter().enumerate() {
            assert!(*w <= 1.0 + 1e-9, "joint {j} at {w} of its limit");
            assert!(*w > 0.99, "joint {j} reaches its limit: {w}");
        }
    }

    #[test]
    fn an_external_torque_cannot_drive_a_joint_past_its_speed_limit() {
        let limit = [2.0; 6];
        let mut s = ArmServo::new(cfg(), limit);
        // 1.5 N m pushing (the servo has 2 N m), with the reference at the limit and at 0
        let qd_ref = [2.0, 0.0, -2.0, 0.0, 2.0, 0.0];
        let push = [1.5, 1.5, -1.5, -1.5, 1.5, 1.5];
        let worst = drive(&mut s, 0.05, qd_ref, push, 2.0);
        eprintln!("largest |qd| / limit: {worst:?}");
        for (j, w) in worst.iter().enumerate() {
            // one servo period of (push + brake) acceleration at most
            let overshoot = 1e-3 * (1.5 + 2.0) / 0.05 / limit[j];
            assert!(*w <= 1.0 + overshoot, "joint {j} at {w} of its limit");
        }
        assert!(s.speed_limited > 0, "the brake acted");
    }
}
