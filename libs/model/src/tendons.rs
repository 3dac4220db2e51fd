//! Tendon routing and motor models of one DIST-Hand finger (thesis 3.3.2 and 4.3).
//!
//! The tendon model is (4.60)-(4.65): elongation `dx = A q - B alpha` (4.61)-(4.62), tension
//! `f = k dx + f0` with the pretension f0 in ker+(A^T). The sign convention of the shipped
//! `robots/handarm.toml`: `A[i][j] > 0` means positive `q_j` lengthens tendon i's finger-side
//! path, so tension in tendon i turns joint j towards negative angles. Hence the torque the
//! tendons put on the joints is `-A^T f` ([`FingerTendons::joint_torque`]), and `A^T f` (4.63) is
//! the torque they hold against, the `c` of (4.66)-(4.67). `B[i][m] > 0` means positive
//! `alpha_m` pays tendon i out; the tendons' load torque on the motors is `B^T f` (4.63).
//!
//! Validation implements the conditions of (4.64) and (4.79)-(4.81) for the T1-T4 / joints 2-4 /
//! motors 1-4 subsystem, plus the T5/T6 structure of 3.3.2 (one pulley, opposite directions).

use nalgebra::{Matrix3, SMatrix, SVector, Vector4};
use serde::Deserialize;

use crate::bounds::{
    MOTOR_COULOMB, MOTOR_GEAR_RATIO, MOTOR_GEARBOX_INERTIA, MOTOR_NO_LOAD_SPEED,
    MOTOR_ROTOR_INERTIA, MOTOR_STALL_TORQUE, MOTOR_VISCOUS, MOTOR_VOLTAGE, TENDON_ARM,
    TENDON_PRETENSION, TENDON_STIFFNESS,
};
use crate::error::ModelError;

/// Number of joints per finger.
pub use handarm_dims::FINGER_JOINTS;
/// Number of motors per finger.
pub use handarm_dims::FINGER_MOTORS as MOTORS;
/// Number of tendons per finger.
pub use handarm_dims::FINGER_TENDONS as TENDONS;

/// Relative tolerance of the rank and kernel tests.
const RANK_TOL: f64 = 1e-9;

/// Tendon routing, stiffness and pretension of one finger.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerTendons {
    /// tendon routing matrix A of (4.61), m (rows tendons T1-T6, columns joints 1-4)
    pub a: SMatrix<f64, 6, 4>,
    /// motor pulley matrix B of (4.62), m (rows tendons T1-T6, columns motors 1-5)
    pub b: SMatrix<f64, 6, 5>,
    /// tendon stiffness k of (4.60), N/m, per tendon
    pub stiffness: [f64; 6],
    /// tendon tension at zero elongation (dx = 0), N: f0 of (4.65) for T1-T4 plus the
    /// mechanical preload of T5/T6
    pub pretension: [f64; 6],
    /// unit pretension direction of (4.79)-(4.80) for T1-T4: strictly positive, with
    /// `A_sub^T f0 = 0` (A_sub = rows T1-T4, columns joints 2-4)
    pub pretension_direction: SVector<f64, 4>,
    /// the same direction as a tendon-space elongation (T5, T6 entries zero), m per unit
    pub pretension_elongation: SVector<f64, 6>,
    /// motor-space image `B^+ dx_p` of the pretension elongation (4.83), rad per unit of
    /// elongation (motor 5 entry zero). With dx = A q - B alpha, moving the motors by
    /// `+this` *lowers* every elongation by dx_p: the pretension velocity that raises the
    /// tensions is `alpha_p_dot = -k_p * this` (as `handarm_control::vllc` applies it).
    pub motor_pretension_direction: SVector<f64, 5>,
    /// smallest component of `pretension_direction` (how far inside the positive cone it is)
    pub pretension_margin: f64,
    /// left pseudoinverse `B^+ = (B^T B)^-1 B^T` (4.76), 1/m
    pub b_pinv: SMatrix<f64, 5, 6>,
}

impl FingerTendons {
    /// Elongations `dx = A q - B alpha` of (4.65), m.
    pub fn elongation(&self, q: &SVector<f64, 4>, alpha: &SVector<f64, 5>) -> SVector<f64, 6> {
        self.a * q - self.b * alpha
    }

    /// Tensions `f = k dx + f0` of (4.65), N, floored at zero (a tendon cannot push).
    pub fn tensions(&self, q: &SVector<f64, 4>, alpha: &SVector<f64, 5>) -> SVector<f64, 6> {
        let dx = self.elongation(q, alpha);
        SVector::<f64, 6>::from_fn(|i, _| (self.stiffness[i] * dx[i] + self.pretension[i]).max(0.0))
    }

    /// Torque the tendon tensions put on the joints, `-A^T f`, N m (see the module docs).
    pub fn joint_torque(&self, f: &SVector<f64, 6>) -> SVector<f64, 4> {
        -(self.a.transpose() * f)
    }

    /// Load torque of the tendon tensions on the motor output shafts, `B^T f` (4.63), N m.
    pub fn motor_load(&self, f: &SVector<f64, 6>) -> SVector<f64, 5> {
        self.b.transpose() * f
    }

    /// Ideal motor velocity `B^+ A q_dot` of (4.78) that keeps every elongation constant, rad/s.
    pub fn motor_velocity(&self, qd: &SVector<f64, 4>) -> SVector<f64, 5> {
        self.b_pinv * (self.a * qd)
    }

    /// Builds and validates the tendon data of one finger. `file` and `finger` name the
    /// source in errors.
    pub fn new(
        file: &str,
        finger: &str,
        a: SMatrix<f64, 6, 4>,
        b: SMatrix<f64, 6, 5>,
        stiffness: [f64; 6],
        pretension: [f64; 6],
    ) -> Result<Self, ModelError> {
        let structure = |reason: String| ModelError::TendonStructure {
            file: file.to_owned(),
            finger: finger.to_owned(),
            reason,
        };
        let value = |element: &str, reason: String| ModelError::BadValue {
            file: file.to_owned(),
            element: format!("finger `{finger}`: {element}"),
            reason,
        };
        for (name, rows, cols, m) in [
            ("a", TENDONS, FINGER_JOINTS, a.as_slice()),
            ("b", TENDONS, MOTORS, b.as_slice()),
        ] {
            // nalgebra stores by columns
            for c in 0..cols {
                for r in 0..rows {
                    let field = format!("{name}[{r}][{c}]");
                    if let Some(e) = TENDON_ARM.check(&field, m[c * rows + r]) {
                        return Err(value(&field, e));
                    }
                }
            }
        }
        for (i, (&k, &p)) in stiffness.iter().zip(&pretension).enumerate() {
            let field = format!("stiffness[{i}]");
            if let Some(e) = TENDON_STIFFNESS.check(&format!("{field} (T{})", i + 1), k) {
                return Err(value(&field, e));
            }
            let field = format!("pretension[{i}]");
            if let Some(e) = TENDON_PRETENSION.check(&format!("{field} (T{})", i + 1), p) {
                return Err(value(&field, e));
            }
        }
        // full column rank of A (4.61) and B (4.62)
        let rank_a = rank(a.svd(false, false).singular_values.as_slice());
        if rank_a < FINGER_JOINTS {
            return Err(ModelError::TendonRank {
                file: file.to_owned(),
                finger: finger.to_owned(),
                matrix: "a".into(),
                rank: rank_a,
                needed: FINGER_JOINTS,
            });
        }
        let rank_b = rank(b.svd(false, false).singular_values.as_slice());
        if rank_b < MOTORS {
            return Err(ModelError::TendonRank {
                file: file.to_owned(),
                finger: finger.to_owned(),
                matrix: "b".into(),
                rank: rank_b,
                needed: MOTORS,
            });
        }
        // structure of 3.3.2: T1-T4 on joints 2-4 and motors 1-4; T5/T6 on joint 1 and motor 5
        for t in 0..4 {
            if a[(t, 0)] != 0.0 {
                return Err(structure(format!(
                    "T{} acts on joint 1 (a[{t}][0] != 0)",
                    t + 1
                )));
            }
            if b[(t, 4)] != 0.0 {
                return Err(structure(format!(
                    "T{} is driven by motor 5 (b[{t}][4] != 0)",
                    t + 1
                )));
            }
        }
        for t in 4..6 {
            if (1..4).any(|j| a[(t, j)] != 0.0) {
                return Err(structure(format!(
                    "T{} acts on joints 2-4, not on joint 1 only",
                    t + 1
                )));
            }
            if (0..4).any(|m| b[(t, m)] != 0.0) {
                return Err(structure(format!(
                    "T{} is driven by motors 1-4, not by motor 5 only",
                    t + 1
                )));
            }
        }
        if a[(4, 0)] * a[(5, 0)] >= 0.0 {
            return Err(structure(
                "T5 and T6 are not antagonists on joint 1 (a[4][0], a[5][0] need opposite signs)"
                    .into(),
            ));
        }
        if b[(4, 4)] * b[(5, 4)] >= 0.0 {
            return Err(structure("T5 and T6 do not run in opposite directions on motor 5's pulley (b[4][4], b[5][4] need opposite signs)".into()));
        }
        // ker+(A_sub^T) (4.64): A_sub^T is 3x4 of rank 3 (implied by rank A = 4 and the
        // structure above), so its kernel is one line, spanned by the generalized cross product
        // of its three rows: component k = (-1)^k det(A_sub^T without column k).
        let at = a.fixed_view::<4, 3>(0, 1).transpose();
        let mut n = Vector4::zeros();
        for k in 0..4 {
            let cols: Vec<usize> = (0..4).filter(|&c| c != k).collect();
            let m = Matrix3::from_fn(|r, c| at[(r, cols[c])]);
            n[k] = if k % 2 == 0 {
                m.determinant()
            } else {
                -m.determinant()
            };
        }
        let norm = n.norm();
        let scale = a.fixed_view::<4, 3>(0, 1).abs().max().powi(3);
        if norm <= RANK_TOL * scale {
            return Err(ModelError::TendonRank {
                file: file.to_owned(),
                finger: finger.to_owned(),
                matrix: "a (rows T1-T4, joints 2-4)".into(),
                rank: 2,
                needed: 3,
            });
        }
        let mut d = n / norm;
        if d.sum() < 0.0 {
            d = -d;
        }
        let margin = d.min();
        if margin <= 1e-9 {
            return Err(ModelError::NoPretension {
                file: file.to_owned(),
                finger: finger.to_owned(),
                reason: format!(
                    "ker(A_sub^T) is spanned by ({:.4}, {:.4}, {:.4}, {:.4}), which is not > 0",
                    d[0], d[1], d[2], d[3]
                ),
            });
        }
        // ∩ span(B) (4.80): the elongation must be reachable by motors alone
        let mut dxp = SVector::<f64, 6>::zeros();
        dxp.fixed_rows_mut::<4>(0).copy_from(&d);
        let btb = b.transpose() * b;
        let Some(btb_inv) = btb.try_inverse() else {
            return Err(ModelError::TendonRank {
                file: file.to_owned(),
                finger: finger.to_owned(),
                matrix: "b".into(),
                rank: MOTORS - 1,
                needed: MOTORS,
            });
        };
        let b_pinv = btb_inv * b.transpose();
        let alpha_p = b_pinv * dxp;
        let resid = (b * alpha_p - dxp).norm();
        if resid > 1e-9 {
            return Err(ModelError::NoPretension {
                file: file.to_owned(),
                finger: finger.to_owned(),
                reason: format!("the kernel direction is not in span(B) (residual {resid:.3e})"),
            });
        }
        // the T1-T4 pretension must lie on that direction, and A^T f0 = 0 as a whole
        let p = SVector::<f64, 6>::from(pretension);
        let p_sub = p.fixed_rows::<4>(0).into_owned();
        let off = (p_sub - d * d.dot(&p_sub)).norm();
        if off > 1e-6 * p_sub.norm() {
            return Err(value(
                "pretension",
                format!(
                    "T1-T4 pretension is not along the pretension direction ({:.4}, {:.4}, {:.4}, {:.4}) (off by {off:.3e} N)",
                    d[0], d[1], d[2], d[3]
                ),
            ));
        }
        let tau0 = a.transpose() * p;
        if tau0.norm() > 1e-9 * a.abs().max() * p.norm() {
            return Err(value(
                "pretension",
                format!(
                    "A^T f0 = ({:.3e}, {:.3e}, {:.3e}, {:.3e}) N m, not 0 (T5/T6 preloads unbalanced?)",
                    tau0[0], tau0[1], tau0[2], tau0[3]
                ),
            ));
        }
        Ok(Self {
            a,
            b,
            stiffness,
            pretension,
            pretension_direction: d,
            pretension_elongation: dxp,
            motor_pretension_direction: alpha_p,
            pretension_margin: margin,
            b_pinv,
        })
    }
}

/// Numerical rank from singular values.
fn rank(sv: &[f64]) -> usize {
    let max = sv.iter().cloned().fold(0.0, f64::max);
    sv.iter()
        .filter(|&&s| s > RANK_TOL * max.max(f64::MIN_POSITIVE))
        .count()
}

/// Hitec HS-81MG gear motor (3.3.2) as seen at its output shaft. The torque available at
/// speed `w` lies on the line `stall_torque * (1 - w / no_load_speed)` (and its mirror for
/// negative torque).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorModel {
    /// supply voltage the other figures hold at, V
    pub supply_voltage: f64,
    /// stall torque at the output shaft, N m
    pub stall_torque: f64,
    /// no-load speed at the output shaft, rad/s
    pub no_load_speed: f64,
    /// gear ratio, motor-shaft turns per output turn
    pub gear_ratio: f64,
    /// rotor inertia at the motor shaft, kg m^2
    pub rotor_inertia: f64,
    /// inertia of gear train and pulley at the output shaft, kg m^2
    pub gearbox_inertia: f64,
    /// viscous friction at the output shaft, N m s/rad
    pub viscous_friction: f64,
    /// Coulomb friction at the output shaft, N m
    pub coulomb_friction: f64,
}

impl MotorModel {
    /// Total inertia at the output shaft: `rotor_inertia * gear_ratio^2 + gearbox_inertia`,
    /// kg m^2.
    pub fn output_inertia(&self) -> f64 {
        self.rotor_inertia * self.gear_ratio * self.gear_ratio + self.gearbox_inertia
    }

    /// Slope of the torque-speed line, N m s/rad (stall torque over no-load speed).
    pub fn torque_speed_slope(&self) -> f64 {
        self.stall_torque / self.no_load_speed
    }

    /// Output torque at speed `w` (rad/s) for a normalised command `u` in [-1, 1] (fraction of
    /// the supply voltage): `stall_torque * u - slope * w`, the torque-speed line of a DC motor
    /// scaled by the applied voltage, N m (friction not included).
    pub fn torque(&self, u: f64, w: f64) -> f64 {
        self.stall_torque * u.clamp(-1.0, 1.0) - self.torque_speed_slope() * w
    }

    /// Checks every figure within its range ([`crate::bounds`]).
    pub fn validate(&self, file: &str) -> Result<(), ModelError> {
        let fields = [
            (MOTOR_VOLTAGE, self.supply_voltage),
            (MOTOR_STALL_TORQUE, self.stall_torque),
            (MOTOR_NO_LOAD_SPEED, self.no_load_speed),
            (MOTOR_GEAR_RATIO, self.gear_ratio),
            (MOTOR_ROTOR_INERTIA, self.rotor_inertia),
            (MOTOR_GEARBOX_INERTIA, self.gearbox_inertia),
            (MOTOR_VISCOUS, self.viscous_friction),
            (MOTOR_COULOMB, self.coulomb_friction),
        ];
        for (bound, v) in fields {
            if let Some(reason) = bound.check(bound.field, v) {
                return Err(ModelError::BadValue {
                    file: file.to_owned(),
                    element: bound.field.to_owned(),
                    reason,
                });
            }
        }
        Ok(())
    }
}
