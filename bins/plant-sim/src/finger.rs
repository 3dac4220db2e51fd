//! Finger actuation: 5 HS-81MG motors and 6 elastic tendons per finger (Section 3.3.2,
//! (4.60)-(4.65)).
//!
//! Tendon tensions are (4.65) `f = k (A q - B alpha) + f0`, clamped at zero: a tendon only
//! pulls, so a slack tendon is simulated, not hidden. With the elastic energy
//! `U = sum_t 1/2 k_t dx_t^2 + f0_t dx_t` (while taut), `dx = A q - B alpha`, the
//! generalized forces are `-dU/dq = -A^T f` on the joints and `-dU/dalpha = +B^T f` on the
//! motors. (The thesis's (4.63) `tau_f = A^T f` is the joint torque the tendons *balance*,
//! `tau_f = c` at equilibrium (4.66); the torque they *apply* is its opposite.)
//!
//! ## The motor command
//! A motor command is a duty `u` in [-1, 1] (clamped; NaN counts as 0): the H-bridge
//! voltage as a fraction of the supply voltage of the robot files (`robots/handarm.toml`,
//! `[motor]`). The HS-81MG is modelled at its output shaft as a DC motor on its torque-speed
//! line, `tau_m = tau_stall (u - alphadot / w0)` (`MotorModel::torque` of the model crate),
//! with `tau_stall` and the no-load speed `w0` at that supply voltage, plus the rotor inertia
//! reflected through the gear (`J = J_rotor N^2 + J_gear`), and viscous and regularized
//! Coulomb friction (smooth sign, see `dynamics`; regularization velocity 0.05 rad/s). A
//! positive duty turns the motor towards positive `alpha`, which pays out a tendon with a
//! positive `B` entry. The VLLC's PID output is this duty.
//!
//! ## Integration and stability
//! The motor is `J alphaddot = tau_m + B^T f - b alphadot - c s(alphadot / v)`. Its
//! speed-proportional terms (`tau_stall / w0`, `b`, the Coulomb slope) are taken implicitly,
//! so any rotor inertia is stable; the tendon spring is explicit (symplectic Euler, with the
//! joint side) and needs `w dt < 2` with `w^2 = max eig(B^T K B) / J`, which
//! [`FingerDrive::motor_substeps`] checks: if a set of robot files made it fail, the motors are
//! substepped with the joints frozen. On the joint side the tendons are explicit too; the
//! test `the_10khz_step_resolves_the_stiffest_modes` checks `w dt` of the tendon-loaded
//! phalanges (generalized eigenvalues of `A^T K A` against the finger block of `M`) with
//! the shipped numbers: 0.14 at 10 kHz with an engaged fingertip contact (0.014 for the
//! motors), so nothing needs substepping.

use nalgebra::{SMatrix, SVector, Vector4};

/// Motor model at the output shaft.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorParams {
    /// stall torque at full duty, N m
    pub stall_torque: f64,
    /// no-load speed at full duty, rad/s
    pub no_load_speed: f64,
    /// inertia at the output shaft (rotor reflected through the gear, plus gear and pulley), kg m^2
    pub inertia: f64,
    /// viscous friction at the output, N m s/rad
    pub viscous: f64,
    /// Coulomb friction at the output, N m
    pub coulomb: f64,
    /// Coulomb regularization velocity, rad/s
    pub coulomb_velocity: f64,
}

impl MotorParams {
    /// Hitec HS-81MG at 4.8 V (Section 3.3.2): 0.15 s/60 deg no-load, 2.2 kg cm stall.
    /// The inertia and friction are estimates (the data sheet does not give them): a
    /// coreless rotor of ~1e-8 kg m^2 through a ~1:300 gear.
    pub fn hs81mg() -> Self {
        Self {
            stall_torque: 2.2 * 9.80665e-2,
            no_load_speed: (std::f64::consts::PI / 3.0) / 0.15,
            inertia: 1.0e-3,
            viscous: 1.0e-3,
            coulomb: 2.0e-3,
            coulomb_velocity: 0.05,
        }
    }
}

/// Tendon geometry and elasticity of one finger.
#[derive(Debug, Clone, PartialEq)]
pub struct TendonParams {
    /// joint-to-tendon map of (4.61), m/rad (6 x 4)
    pub a: SMatrix<f64, 6, 4>,
    /// motor-to-tendon map of (4.62), m/rad (6 x 5)
    pub b: SMatrix<f64, 6, 5>,
    /// tendon stiffnesses k, N/m
    pub stiffness: SVector<f64, 6>,
    /// pretensions f0 at q = 0, alpha = 0, N (A^T f0 = 0)
    pub pretension: SVector<f64, 6>,
}

/// State of one finger's drive: motor angles and velocities, last tensions.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerDrive {
    /// tendon parameters
    pub tendons: TendonParams,
    /// motor parameters (the same for the 5 motors)
    pub motor: MotorParams,
    /// motor angles, rad, output shaft
    pub alpha: SVector<f64, 5>,
    /// motor velocities, rad/s
    pub alpha_d: SVector<f64, 5>,
    /// tendon tensions of the last evaluation, N (>= 0)
    pub tension: SVector<f64, 6>,
    /// motor substeps per integration step (1 unless the tendon-motor mode needs more)
    pub substeps: u32,
}

/// (4.65) clamped: tensions of the tendons at joint angles `q` and motor angles `alpha`.
pub fn tensions(t: &TendonParams, q: &Vector4<f64>, alpha: &SVector<f64, 5>) -> SVector<f64, 6> {
    let dx = t.a * q - t.b * alpha;
    let mut f = t.stiffness.component_mul(&dx) + t.pretension;
    f.apply(|x| *x = x.max(0.0));
    f
}

/// Clamps a motor command to [-1, 1]; non-finite commands give 0.
pub fn clamp_duty(u: f64) -> f64 {
    if u.is_finite() {
        u.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

impl FingerDrive {
    /// A drive with the motors at `B alpha = A q0` (least squares, (4.76): `alpha = B^+ A q0`),
    /// so every tendon starts at its pretension.
    pub fn new(tendons: TendonParams, motor: MotorParams, q0: &Vector4<f64>, dt: f64) -> Self {
        let bpinv = (tendons.b.transpose() * tendons.b)
            .try_inverse()
            .map(|m| m * tendons.b.transpose())
            .unwrap_or_else(SMatrix::zeros);
        let alpha = bpinv * (tendons.a * q0);
        let substeps = Self::motor_substeps(&tendons, &motor, dt);
        let tension = tensions(&tendons, q0, &alpha);
        Self {
            tendons,
            motor,
            alpha,
            alpha_d: SVector::zeros(),
            tension,
            substeps,
        }
    }

    /// Substeps the explicit tendon spring on the motor side needs at step `dt`: with
    /// `w^2 = max eig(B^T K B) / J`, keep `w dt_sub <= 0.5` (well inside the stability limit 2
    /// of symplectic Euler, for accuracy).
    pub fn motor_substeps(t: &TendonParams, m: &MotorParams, dt: f64) -> u32 {
        let kb = t.b.transpose() * SMatrix::<f64, 6, 6>::from_diagonal(&t.stiffness) * t.b;
        let lmax = kb.symmetric_eigenvalues().max();
        let w = (lmax.max(0.0) / m.inertia).sqrt();
        ((w * dt / 0.5).ceil() as u32).max(1)
    }

    /// Highest tendon-motor angular frequency, rad/s (for stability reports).
    pub fn motor_frequency(&self) -> f64 {
        let t = &self.tendons;
        let kb = t.b.transpose() * SMatrix::<f64, 6, 6>::from_diagonal(&t.stiffness) * t.b;
        (kb.symmetric_eigenvalues().max().max(0.0) / self.motor.inertia).sqrt()
    }

    /// Joint torques the tendons apply at joint angles `q`, `-A^T f`, N m; also stores the
    /// tensions.
    pub fn joint_torques(&mut self, q: &Vector4<f64>) -> Vector4<f64> {
        self.tension = tensions(&self.tendons, q, &self.alpha);
        -(self.tendons.a.transpose() * self.tension)
    }

    /// Advances the motors by `dt` under duties `u` with the joints at `q` (the tendon
    /// forces at the current state; speed terms implicit).
    pub fn step_motors(&mut self, u: &[f64; 5], q: &Vector4<f64>, dt: f64) {
        let m = &self.motor;
        let h = dt / f64::from(self.substeps);
        // the motor constants' quotients once (divisions are the cost of this loop)
        let inv_v = 1.0 / m.coulomb_velocity;
        let c_over_v = m.coulomb * inv_v;
        let back = m.stall_torque / m.no_load_speed + m.viscous;
        for _ in 0..self.substeps {
            let f = tensions(&self.tendons, q, &self.alpha);
            let tau_t = self.tendons.b.transpose() * f;
            for j in 0..5 {
                let w = self.alpha_d[j];
                let (th, slope) = crate::dynamics::smooth_sign(w * inv_v);
                let c_slope = c_over_v * slope;
                let drive = m.stall_torque * clamp_duty(u[j]);
                let num = m.inertia * w + h * (drive + tau_t[j] - m.coulomb * th + c_slope * w);
                let w_new = num / (m.inertia + h * (back + c_slope));
                self.alpha_d[j] = w_new;
                self.alpha[j] += h * w_new;
            }
        }
    }

    /// Elastic energy of the tendons, J (for energy tests): the integral of the clamped
    /// tension over elongation.
    pub fn elastic_energy(&self, q: &Vector4<f64>) -> f64 {
        let t = &self.tendons;
        let dx = t.a * q - t.b * self.alpha;
        let mut e = 0.0;
        for i in 0..6 {
            let (k, f0) = (t.stiffness[i], t.pretension[i]);
            // tension k x + f0 is zero at x0 = -f0 / k; energy relative to x0
            let x0 = -f0 / k;
            let x = dx[i].max(x0);
            e += 0.5 * k * (x - x0) * (x - x0);
        }
        e
    }

    /// Kinetic energy of the motors, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.motor.inertia * self.alpha_d.norm_squared()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A DIST-Hand-like finger: T1-T4 on joints 2-4 in an n+1 arrangement, T5/T6 antagonists
    /// on joint 1 driven by motor 5 (one pulley, opposite sides).
    pub(crate) fn tendons() -> TendonParams {
        let r = 0.006;
        #[rustfmt::skip]
        let a = SMatrix::<f64, 6, 4>::from_row_slice(&[
            0.0,  r,   r,   r,
            0.0,  r,   r,  -r,
            0.0,  r,  -r,   0.0,
            0.0, -r,   0.0, 0.0,
            r,    0.0, 0.0, 0.0,
            -r,   0.0, 0.0, 0.0,
        ]);
        let rm = 0.01;
        #[rustfmt::skip]
        let b = SMatrix::<f64, 6, 5>::from_row_slice(&[
            rm,  0.0, 0.0, 0.0, 0.0,
            0.0, rm,  0.0, 0.0, 0.0,
            0.0, 0.0, rm,  0.0, 0.0,
            0.0, 0.0, 0.0, rm,  0.0,
            0.0, 0.0, 0.0, 0.0, rm,
            0.0, 0.0, 0.0, 0.0, -rm,
        ]);
        // f0 in ker(A^T), positive: T4 balances T1..T3 on joint 2 etc.
        let f0 = SVector::<f64, 6>::from_column_slice(&[5.0, 5.0, 10.0, 20.0, 10.0, 10.0]);
        assert!((a.transpose() * f0).norm() < 1e-12);
        TendonParams {
            a,
            b,
            stiffness: SVector::repeat(2.0e4),
            pretension: f0,
        }
    }

    #[test]
    fn tensions_clamp_at_zero() {
        let t = tendons();
        let q = Vector4::zeros();
        let alpha = SVector::<f64, 5>::new(0.1, 0.0, 0.0, 0.0, 0.0); // T1 shortened by... lengthened
        let f = tensions(&t, &q, &alpha);
        assert_eq!(f[0], 0.0, "slack tendon has no tension");
        assert!((f[1] - 5.0).abs() < 1e-12);
    }

    #[test]
    fn implicit_motor_reaches_no_load_speed() {
        let mut t = tendons();
        t.stiffness = SVector::zeros();
        t.pretension = SVector::zeros();
        let mut d = FingerDrive::new(
            t,
            MotorParams {
                coulomb: 0.0,
                viscous: 0.0,
                ..MotorParams::hs81mg()
            },
            &Vector4::zeros(),
            1e-4,
        );
        for _ in 0..20_000 {
            d.step_motors(&[1.0, -1.0, 0.5, f64::NAN, 7.0], &Vector4::zeros(), 1e-4);
        }
        let w0 = MotorParams::hs81mg().no_load_speed;
        let want = [w0, -w0, 0.5 * w0, 0.0, w0];
        for j in 0..5 {
            assert!(
                (d.alpha_d[j] - want[j]).abs() < 1e-6 * w0,
                "motor {j}: {}",
                d.alpha_d[j]
            );
        }
    }
}
