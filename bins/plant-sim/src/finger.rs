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

use crate::lanes::{F64x4, LANES, lane_dispatch, wide_lanes_available};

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

/// A speed below the smallest normal `f64` (2.2e-308 rad/s) is zero. An idle motor's speed
/// decays geometrically under its damping and would end up subnormal, where every operation
/// on it is microcode-assisted and many times slower; no physical quantity is lost.
#[inline(always)]
fn flush_subnormal(w: f64) -> f64 {
    if w.abs() < f64::MIN_POSITIVE { 0.0 } else { w }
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
                let w_new = flush_subnormal(num / (m.inertia + h * (back + c_slope)));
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

/// The four fingers' drives evaluated side by side, one lane per finger: the same (4.65)
/// tensions, `-A^T f` joint torques and implicit motor steps as [`FingerDrive`]'s
/// methods (which stay the reference; a test compares them), in a quarter of the
/// instructions and divisions. The drives' state stays in the four [`FingerDrive`]s.
#[derive(Debug, Clone)]
pub struct DriveLanes {
    /// `A[r][c]`, `B[r][c]`, stiffness and pretension of tendon `r`, per finger
    a: [[F64x4; 4]; 6],
    b: [[F64x4; 5]; 6],
    k: [F64x4; 6],
    f0: [F64x4; 6],
    inertia: F64x4,
    stall: F64x4,
    coulomb: F64x4,
    /// `1 / v` of the Coulomb regularization, and `c / v`
    inv_v: F64x4,
    c_over_v: F64x4,
    /// the speed-proportional motor torque slope `tau_stall / w0 + b`
    back: F64x4,
    substeps: u32,
    wide: bool,
}

impl DriveLanes {
    /// The lanes of four drives. They share one motor substep count, the largest any of
    /// them needs ([`FingerDrive::motor_substeps`]): more substeps than a drive needs only
    /// refine its implicit motor step.
    pub fn new(drives: &[FingerDrive; LANES]) -> Self {
        let lane = |f: &dyn Fn(&FingerDrive) -> f64| F64x4::from_fn(|l| f(&drives[l]));
        Self {
            a: std::array::from_fn(|r| std::array::from_fn(|c| lane(&|d| d.tendons.a[(r, c)]))),
            b: std::array::from_fn(|r| std::array::from_fn(|c| lane(&|d| d.tendons.b[(r, c)]))),
            k: std::array::from_fn(|r| lane(&|d| d.tendons.stiffness[r])),
            f0: std::array::from_fn(|r| lane(&|d| d.tendons.pretension[r])),
            inertia: lane(&|d| d.motor.inertia),
            stall: lane(&|d| d.motor.stall_torque),
            coulomb: lane(&|d| d.motor.coulomb),
            inv_v: lane(&|d| 1.0 / d.motor.coulomb_velocity),
            c_over_v: lane(&|d| d.motor.coulomb / d.motor.coulomb_velocity),
            back: lane(&|d| d.motor.stall_torque / d.motor.no_load_speed + d.motor.viscous),
            substeps: drives.iter().map(|d| d.substeps).max().unwrap_or(1),
            wide: wide_lanes_available(),
        }
    }

    /// Uses the 256-bit lane code if `wide` and the CPU has it (the default).
    pub fn set_wide(&mut self, wide: bool) {
        self.wide = wide && wide_lanes_available();
    }

    /// (4.65) for the four fingers at joint angles `q[f][j]` and motor angles `alpha[f]`.
    #[inline(always)]
    fn tensions(&self, q: &[F64x4; 4], alpha: &[F64x4; 5]) -> [F64x4; 6] {
        let mut f = [F64x4::default(); 6];
        for r in 0..6 {
            let mut aq = F64x4::default();
            for c in 0..4 {
                aq = aq + self.a[r][c] * q[c];
            }
            let mut ba = F64x4::default();
            for c in 0..5 {
                ba = ba + self.b[r][c] * alpha[c];
            }
            f[r] = (self.k[r] * (aq - ba) + self.f0[r]).max0();
        }
        f
    }

    lane_dispatch! {
        /// [`FingerDrive::joint_torques`] of the four drives: the tensions at the finger joint
        /// angles `q` (finger `f`'s at `q[4 f..4 f + 4]`) into each drive, and `-A^T f` added
        /// to `tau` (same layout).
        pub fn joint_torques / joint_torques_wide / joint_torques_lanes(
            &self,
            drives: &mut [FingerDrive; LANES],
            q: &[f64],
            tau: &mut [f64],
        ) {
            let ql: [F64x4; 4] = std::array::from_fn(|j| F64x4::from_fn(|f| q[4 * f + j]));
            let al: [F64x4; 5] = std::array::from_fn(|m| F64x4::from_fn(|f| drives[f].alpha[m]));
            let t = self.tensions(&ql, &al);
            for j in 0..4 {
                let mut x = F64x4::default();
                for r in 0..6 {
                    x = x + self.a[r][j] * t[r];
                }
                for f in 0..LANES {
                    tau[4 * f + j] -= x.0[f];
                }
            }
            for (f, d) in drives.iter_mut().enumerate() {
                for r in 0..6 {
                    d.tension[r] = t[r].0[f];
                }
            }
        }
    }

    lane_dispatch! {
        /// [`FingerDrive::step_motors`] of the four drives under duties `u[f]`, the joints at
        /// `q` (as in [`DriveLanes::joint_torques`]).
        pub fn step_motors / step_motors_wide / step_motors_lanes(
            &self,
            drives: &mut [FingerDrive; LANES],
            u: &[[f64; 5]; LANES],
            q: &[f64],
            dt: f64,
        ) {
            let ql: [F64x4; 4] = std::array::from_fn(|j| F64x4::from_fn(|f| q[4 * f + j]));
            let mut al: [F64x4; 5] =
                std::array::from_fn(|m| F64x4::from_fn(|f| drives[f].alpha[m]));
            let mut wl: [F64x4; 5] =
                std::array::from_fn(|m| F64x4::from_fn(|f| drives[f].alpha_d[m]));
            let duty: [F64x4; 5] =
                std::array::from_fn(|m| F64x4::from_fn(|f| clamp_duty(u[f][m])));
            let h = F64x4::splat(dt / f64::from(self.substeps));
            let one = F64x4::splat(1.0);
            for _ in 0..self.substeps {
                let t = self.tensions(&ql, &al);
                for m in 0..5 {
                    let mut tau_t = F64x4::default();
                    for r in 0..6 {
                        tau_t = tau_t + self.b[r][m] * t[r];
                    }
                    let w = wl[m];
                    // smooth sign and its slope, as `dynamics::smooth_sign`
                    let x = w * self.inv_v;
                    let rr = one / (one + x * x).sqrt();
                    let (th, slope) = (x * rr, rr * rr * rr);
                    let c_slope = self.c_over_v * slope;
                    let drive = self.stall * duty[m];
                    let num =
                        self.inertia * w + h * (drive + tau_t - self.coulomb * th + c_slope * w);
                    let w_new = num / (self.inertia + h * (self.back + c_slope));
                    let w_new = F64x4::from_fn(|l| flush_subnormal(w_new.0[l]));
                    wl[m] = w_new;
                    al[m] = al[m] + h * w_new;
                }
            }
            for (f, d) in drives.iter_mut().enumerate() {
                for m in 0..5 {
                    d.alpha[m] = al[m].0[f];
                    d.alpha_d[m] = wl[m].0[f];
                }
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn drive_lanes_take_the_finest_substeps_of_the_four_drives() {
        let drives: [FingerDrive; 4] = std::array::from_fn(|i| {
            let mut t = tendons();
            if i == 2 {
                t.stiffness *= 1e4; // a much stiffer finger needs finer motor substeps
            }
            FingerDrive::new(t, MotorParams::hs81mg(), &Vector4::zeros(), 1e-3)
        });
        let most = drives.iter().map(|d| d.substeps).max().unwrap();
        assert!(
            most > drives[0].substeps,
            "the stiff finger needs more substeps"
        );
        assert_eq!(DriveLanes::new(&drives).substeps, most);
    }

    #[test]
    fn drive_lanes_agree_with_the_drives_in_both_widths() {
        let mut rng = crate::noise::SplitMix64::new(21);
        for wide in [false, true] {
            let mut scalar: [FingerDrive; 4] = std::array::from_fn(|i| {
                let mut t = tendons();
                t.stiffness *= 1.0 + 0.1 * i as f64; // four different fingers
                let q0 = Vector4::new(0.1 * i as f64, 0.2, -0.1, 0.3);
                FingerDrive::new(t, MotorParams::hs81mg(), &q0, 1e-4)
            });
            let mut lanes = scalar.clone();
            assert!(
                scalar.iter().all(|d| d.substeps == scalar[0].substeps),
                "the comparison needs drives of one substep count"
            );
            let mut dl = DriveLanes::new(&lanes);
            dl.set_wide(wide);
            let mut q = [0.0; 16];
            let mut slack = 0;
            for step in 0..2000 {
                for x in &mut q {
                    *x += 1e-3 * (2.0 * rng.next_f64() - 1.0);
                }
                let u: [[f64; 5]; 4] = std::array::from_fn(|f| {
                    std::array::from_fn(|m| {
                        // saturated, NaN and ordinary duties
                        if step % 97 == 0 && m == 2 {
                            f64::NAN
                        } else {
                            1.5 * (2.0 * rng.next_f64() - 1.0) + 0.1 * f as f64
                        }
                    })
                });
                let (mut t1, mut t2) = ([0.0; 16], [0.0; 16]);
                for f in 0..4 {
                    let qf = Vector4::from_column_slice(&q[4 * f..4 * f + 4]);
                    let t = scalar[f].joint_torques(&qf);
                    t1[4 * f..4 * f + 4].copy_from_slice(t.as_slice());
                    scalar[f].step_motors(&u[f], &qf, 1e-4);
                }
                dl.joint_torques(&mut lanes, &q, &mut t2);
                dl.step_motors(&mut lanes, &u, &q, 1e-4);
                for i in 0..16 {
                    assert!(
                        (t1[i] - t2[i]).abs() < 1e-12,
                        "torque {i}: {} vs {}",
                        t1[i],
                        t2[i]
                    );
                }
                slack += scalar
                    .iter()
                    .filter(|d| d.tension.as_slice().contains(&0.0))
                    .count();
                for f in 0..4 {
                    let (a, b) = (&scalar[f], &lanes[f]);
                    assert!(
                        (a.tension - b.tension).amax() < 1e-10,
                        "tension of finger {f}"
                    );
                    assert!((a.alpha - b.alpha).amax() < 1e-12, "alpha of finger {f}");
                    assert!(
                        (a.alpha_d - b.alpha_d).amax() < 1e-9,
                        "alpha_d of finger {f}"
                    );
                }
            }
            // the clamp at zero happened on the way (slack tendons are in the comparison)
            assert!(slack > 0, "no tendon went slack");
        }
    }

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
