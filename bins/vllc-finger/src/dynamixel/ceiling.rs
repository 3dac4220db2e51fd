//! The start-up torque check: each servo's torque ceiling against what the VLLC may
//! command, with torque off, before anything moves.
//!
//! The largest output-shaft torque the VLLC may command of a motor is its
//! duty saturation `law.pid.u_max` times the stall torque of the motor the robot
//! description models (`[motor] stall_torque`: the torque-speed line the VLLC's duty scales,
//! [`crate`]); on the motor's pulley (the tendon map `B` of the robot description) that is
//! the largest tendon tension the VLLC's configuration allows. Each servo's own ceiling is
//! read at start-up, per model:
//! - XM430 (current sensing): Current Limit (38; 2 bytes, EEPROM, 0..=1193 units of about
//!   2.69 mA, 1193 at power-on; e-manual, XM430-W210 / XM430-W350, "Current Limit(38)"),
//!   in A, times `[hardware.loaded_estimate] torque_per_amp_nm`. The e-manual applies it
//!   in the current-based modes; in velocity and PWM mode it is the servo's rated current
//!   ceiling, so the check is on the safe side there.
//! - XL430 (no current sensing, no register 38): PWM Limit (36; 2 bytes, EEPROM, 0..=885
//!   units of about 0.113 % of the supply voltage, 885 at power-on; e-manual, XL430-W250,
//!   "PWM Limit(36)":
//!   the output limit of every mode, "decreasing PWM output will result in decreasing
//!   torque and velocity"): its fraction times `full_load_torque_nm` (the stall torque at
//!   the supply voltage).
//!
//! A servo whose ceiling is below the VLLC's torque is refused before anything moves
//! (torque stays off), naming the bus file, the servo and its motor and tendons, the
//! register's value (in A or %), the torque and tension it gives, the ones it must reach
//! and the register value that would. One that passes logs both figures. A scale that is
//! not set (`torque_per_amp_nm` on an XM430 bus, `full_load_torque_nm` on an XL430 one)
//! leaves the ceiling unchecked, with a warning naming the field. On every model the PWM
//! Limit is read and logged, and a PWM Limit of 0 (no output in any mode) or one whose
//! share of the motor's stall torque cannot overcome its Coulomb friction (robot
//! description, `[motor]`) is refused: the servo could not move. In PWM mode the Goal PWM
//! is clamped to the PWM Limit (a goal above it is refused by the servo, and a SYNC WRITE
//! has no reply to say so).

use handarm_control::vllc::MOTORS;
use handarm_dynamixel::model::Present126;
use handarm_dynamixel::table;
use handarm_dynamixel::{BusConfig, Port};
use handarm_model::HandArm;

use super::{DxlFinger, hw_err};
use crate::VllcError;
use crate::config::Config;

/// What the VLLC may ask of each motor, for the start-up torque check (module doc): the
/// largest output-shaft torque it may command, the tendons each motor pulls and their
/// pulley arm (to say that torque as a tendon tension), and the scales that turn the
/// servos' ceiling registers into torque.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueDemand {
    /// the VLLC config the figures come from (named in errors and logs)
    pub origin: String,
    /// the VLLC's duty saturation, `law.pid.u_max`
    pub u_max: f64,
    /// the stall torque of the motor the robot description models, N m (output shaft)
    pub stall_torque_nm: f64,
    /// the motors' Coulomb friction, N m (output shaft): below it a motor cannot move
    pub coulomb_friction_nm: f64,
    /// per motor: the tendons it pulls (`"T1"`, `"T5/T6"`) and their smallest pulley arm
    /// `|B_im|`, m (the largest tension a torque of that motor holds)
    pub tendons: [(String, f64); MOTORS],
    /// N m per A of Current Limit (XM430): `[hardware.loaded_estimate] torque_per_amp_nm`
    pub torque_per_amp_nm: Option<f64>,
    /// N m at 100 % PWM Limit (XL430): `[hardware.loaded_estimate] full_load_torque_nm`
    pub full_load_torque_nm: Option<f64>,
}

impl TorqueDemand {
    /// The demand of `finger`'s VLLC under `config` (the file `origin`) on the robot
    /// `model`: `u_max` times the stall torque, on the pulleys of its tendon map `B`; the
    /// scales from `[hardware.loaded_estimate]` when the section is there (used for this
    /// check whatever `joint_sensors` says).
    pub fn new(model: &HandArm, finger: usize, config: &Config, origin: &str) -> Self {
        let b = &model.tendons[finger].b;
        let tendons = std::array::from_fn(|m| {
            let pulled: Vec<usize> = (0..b.nrows()).filter(|&i| b[(i, m)] != 0.0).collect();
            let names: Vec<String> = pulled.iter().map(|i| format!("T{}", i + 1)).collect();
            let arm = pulled
                .iter()
                .map(|&i| b[(i, m)].abs())
                .fold(f64::INFINITY, f64::min);
            (names.join("/"), arm)
        });
        let scales = config.hardware.loaded_estimate.as_ref();
        Self {
            origin: origin.to_owned(),
            u_max: config.law.pid.u_max,
            stall_torque_nm: model.motor.stall_torque,
            coulomb_friction_nm: model.motor.coulomb_friction,
            tendons,
            torque_per_amp_nm: scales.and_then(|e| e.torque_per_amp_nm),
            full_load_torque_nm: scales.and_then(|e| e.full_load_torque_nm),
        }
    }

    /// The largest output-shaft torque the VLLC may command of a motor, N m.
    pub fn torque_nm(&self) -> f64 {
        self.u_max * self.stall_torque_nm
    }

    /// The tension a torque `torque_nm` of motor `m` holds on its tendons, N.
    pub fn tension_n(&self, m: usize, torque_nm: f64) -> f64 {
        torque_nm / self.tendons[m].1
    }
}

/// A servo's torque ceiling registers as read at start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoCeiling {
    /// PWM Limit (36), units of 1/885 of the supply voltage
    pub pwm_limit: u16,
    /// Current Limit (38), units of the model's current unit; `None` on a model without
    /// current sensing (XL430)
    pub current_limit: Option<u16>,
}

/// The torque check of the module doc over the ceilings every servo reported
/// (torque off on all of them): a servo that cannot move, or whose ceiling is below what
/// `demand` may command, is refused naming `file`; a ceiling that passes is logged with
/// the demand. Returns each servo's ceiling torque, N m, where it is known.
pub(super) fn check_ceilings(
    finger: usize,
    cfg: &BusConfig,
    file: &str,
    ceilings: &[ServoCeiling; MOTORS],
    demand: Option<&TorqueDemand>,
) -> Result<[Option<f64>; MOTORS], VllcError> {
    let ids = cfg.ids();
    let model = cfg.model;
    let current_unit_a = match model.spec().present_126 {
        Present126::Current { unit_ma } => unit_ma * 1e-3,
        Present126::Load { .. } => 0.0,
    };
    let mut torque = [None; MOTORS];
    let mut unset: Option<&'static str> = None;
    for m in 0..MOTORS {
        let (id, c) = (ids[m], ceilings[m]);
        let servo = format!("servo ID {id} (motor {})", m + 1);
        let pwm_share = f64::from(c.pwm_limit) / table::PWM_FULL_SCALE;
        let pwm_text = format!(
            "PWM Limit (36) is {} ({:.1} % of the supply voltage)",
            c.pwm_limit,
            pwm_share * 1e2
        );
        if c.pwm_limit == 0 {
            return Err(hw_err(
                finger,
                format!(
                    "{file}: {servo}: {pwm_text}: the servo gives no output in any mode and cannot move; set it ({} = 100 %, EEPROM, torque off)",
                    table::PWM_FULL_SCALE
                ),
            ));
        }
        let Some(d) = demand else {
            tracing::info!(finger, id, pwm_limit = c.pwm_limit, current_limit = ?c.current_limit, "servo torque ceiling read (not checked: no VLLC demand given)");
            continue;
        };
        let (tendon, arm) = (&d.tendons[m].0, d.tendons[m].1);
        // at its PWM Limit a servo's stall torque is that share of the full-duty one
        let full_nm = match c.current_limit {
            Some(_) => d.stall_torque_nm,
            None => d.full_load_torque_nm.unwrap_or(d.stall_torque_nm),
        };
        if pwm_share * full_nm <= d.coulomb_friction_nm {
            return Err(hw_err(
                finger,
                format!(
                    "{file}: {servo}: {pwm_text}: {:.4} N m at stall, not above the motor's Coulomb friction {} N m (robot description, [motor]): the servo cannot move; raise the PWM Limit (torque off)",
                    pwm_share * full_nm,
                    d.coulomb_friction_nm
                ),
            ));
        }
        let want_nm = d.torque_nm();
        let want_n = d.tension_n(m, want_nm);
        // the register, its value in words, the torque it gives (and from what scale), and
        // the register value that would give the demand
        let (register, value, got_nm, scale, need) = match c.current_limit {
            Some(units) => {
                let amps = f64::from(units) * current_unit_a;
                let Some(k) = d.torque_per_amp_nm else {
                    unset.get_or_insert("hardware.loaded_estimate.torque_per_amp_nm");
                    tracing::info!(
                        finger,
                        id,
                        current_limit = units,
                        amps,
                        pwm_limit = c.pwm_limit,
                        "servo torque ceiling read (not checked against the VLLC: `hardware.loaded_estimate.torque_per_amp_nm` not set)"
                    );
                    continue;
                };
                (
                    "Current Limit (38)",
                    format!("{units} ({amps:.3} A)"),
                    amps * k,
                    format!("at {k:.4} N m/A (`hardware.loaded_estimate.torque_per_amp_nm`)"),
                    (want_nm / k / current_unit_a).ceil(),
                )
            }
            None => {
                let Some(full) = d.full_load_torque_nm else {
                    unset.get_or_insert("hardware.loaded_estimate.full_load_torque_nm");
                    tracing::info!(
                        finger,
                        id,
                        pwm_limit = c.pwm_limit,
                        pwm_percent = pwm_share * 1e2,
                        "servo torque ceiling read (not checked against the VLLC: `hardware.loaded_estimate.full_load_torque_nm` not set)"
                    );
                    continue;
                };
                (
                    "PWM Limit (36)",
                    format!("{} ({:.1} %)", c.pwm_limit, pwm_share * 1e2),
                    pwm_share * full,
                    format!(
                        "of {full} N m at 100 % (`hardware.loaded_estimate.full_load_torque_nm`)"
                    ),
                    (want_nm / full * table::PWM_FULL_SCALE).ceil(),
                )
            }
        };
        let got_n = d.tension_n(m, got_nm);
        if got_nm < want_nm {
            return Err(hw_err(
                finger,
                format!(
                    "{file}: servo ID {id} (motor {}, tendon {tendon}): {register} is {value}: {got_nm:.4} N m {scale}, {got_n:.2} N on {tendon} (pulley arm {:.1} mm); but the VLLC may command {want_nm:.4} N m (`law.pid.u_max` {} x the robot description's [motor] stall_torque {} N m), {want_n:.2} N on {tendon} (config {}): the servo cannot reach that tension; raise {register} to at least {need} (EEPROM, torque off), or lower `law.pid.u_max`",
                    m + 1,
                    arm * 1e3,
                    d.u_max,
                    d.stall_torque_nm,
                    d.origin
                ),
            ));
        }
        tracing::info!(
            finger,
            id,
            register,
            value = %value,
            servo_torque_nm = got_nm,
            servo_tension_n = got_n,
            vllc_torque_nm = want_nm,
            vllc_tension_n = want_n,
            tendon = %tendon,
            pwm_limit = c.pwm_limit,
            pwm_percent = pwm_share * 1e2,
            "servo torque ceiling covers what the VLLC may command"
        );
        torque[m] = Some(got_nm);
    }
    if let (Some(field), Some(d)) = (unset, demand) {
        tracing::warn!(
            finger,
            bus_file = %file,
            config = %d.origin,
            model = %model,
            "the servos' torque ceiling is not checked against the VLLC: `{field}` not set (the {model}'s ceiling register to N m)"
        );
    }
    Ok(torque)
}

impl<P: Port> DxlFinger<P> {
    /// The servos' torque ceiling registers as read at start-up, motor 1 to 5.
    pub fn ceilings(&self) -> &[ServoCeiling; MOTORS] {
        &self.ceilings
    }

    /// The output-shaft torque each servo's ceiling gives, N m, motor 1 to 5 (`None`: not
    /// known: no [`TorqueDemand`] given, or its scale for the bus file's model not set).
    pub fn ceiling_torques_nm(&self) -> [Option<f64>; MOTORS] {
        self.ceiling_nm
    }
}
