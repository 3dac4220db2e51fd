//! Opening the bus and setting every servo up, with torque off, before anything moves.
//!
//! [`DxlFinger::open`]: wait for the port (another process may create it),
//! warn when its USB adapter's latency timer would hold every reply back
//! (`handarm_dynamixel::latency`: 16 ms by default on Linux, and how to set 1 ms), ping
//! every servo until they all answer or the start-up timeout passes (then refuse,
//! naming the missing IDs), refuse a servo whose Model Number is not the bus file's `model`
//! (naming the bus file, the ID, the model read and the one expected) or that reports a
//! hardware error, then per servo: torque off, clear a Bus Watchdog left armed or expired
//! by an earlier run, write Return Delay Time and Operating Mode (read back and verified),
//! and read Velocity Limit (44): the goal velocities are clamped to the smaller of the bus
//! file's `velocity_limit_radps` and the servo's own limit (a goal above it would be
//! refused by the servo, and a SYNC WRITE has no reply to say so), or with
//! `write_velocity_limit` the bus file's limit is written into register 44 (EEPROM, torque
//! off) and read back. Then every servo's torque ceiling is checked against what the VLLC
//! may command (`ceiling.rs`), still with torque off.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use handarm_control::vllc::{MOTORS, MotorVector};
use handarm_dynamixel::table::{self, OperatingMode};
use handarm_dynamixel::{Bus, BusConfig, DxlError, Model, OperatingModeConfig, Port, ReplyOutcome};
use handarm_runtime::Window;

use super::ceiling::check_ceilings;
use super::{
    BLOCK, DxlFinger, FaultCounts, ServoCeiling, TorqueDemand, bus_err, chain, hw_err, retry,
};
use crate::VllcError;

impl DxlFinger<serial2::SerialPort> {
    /// Opens finger `finger`'s bus `cfg` on `port` (default: the file's), waiting for the
    /// port and the servos up to `cfg.startup_timeout_s`. `exit_after_fault_s`: how long the
    /// finger stays in SAFE after a latched bus fault before the process ends (`None`: it
    /// stays).
    pub fn open(
        finger: usize,
        cfg: &BusConfig,
        port: Option<&Path>,
        exit_after_fault_s: Option<f64>,
    ) -> Result<Self, VllcError> {
        Self::open_file(finger, cfg, None, port, exit_after_fault_s, None)
    }

    /// [`DxlFinger::open`] of the bus file `bus_file` (`cfg` read from it), which start-up
    /// errors name, checking the servos' torque ceilings against `demand` (see the module
    /// doc; `None`: the ceilings are read and logged, only a PWM Limit of 0 is refused).
    pub fn open_file(
        finger: usize,
        cfg: &BusConfig,
        bus_file: Option<&Path>,
        port: Option<&Path>,
        exit_after_fault_s: Option<f64>,
        demand: Option<&TorqueDemand>,
    ) -> Result<Self, VllcError> {
        let path: PathBuf = port.map_or_else(|| cfg.port.clone(), Path::to_owned);
        let bus = Bus::open(&path, cfg).map_err(|e| bus_err(finger, e))?;
        // a USB adapter that holds replies for its latency timer makes every cycle late
        if let Some(t) = handarm_dynamixel::latency::read(&path)
            && t.too_slow()
        {
            tracing::warn!(finger, port = %path.display(), "{}", t.advice());
        }
        Self::start_file(finger, bus, cfg, bus_file, exit_after_fault_s, demand)
    }
}

impl<P: Port> DxlFinger<P> {
    /// The start-up sequence on an open `bus` (see the module doc).
    pub fn start(
        finger: usize,
        bus: Bus<P>,
        cfg: &BusConfig,
        exit_after_fault_s: Option<f64>,
    ) -> Result<Self, VllcError> {
        Self::start_file(finger, bus, cfg, None, exit_after_fault_s, None)
    }

    /// [`DxlFinger::start`] naming `bus_file` (where `cfg` came from) in its errors and
    /// checking the servos' torque ceilings against `demand` (as [`DxlFinger::open_file`]).
    pub fn start_file(
        finger: usize,
        mut bus: Bus<P>,
        cfg: &BusConfig,
        bus_file: Option<&Path>,
        exit_after_fault_s: Option<f64>,
        demand: Option<&TorqueDemand>,
    ) -> Result<Self, VllcError> {
        let file = bus_file.map_or_else(|| "the bus file".to_owned(), |f| f.display().to_string());
        let ids = cfg.ids();
        let t0 = Instant::now();
        let limit = Duration::from_secs_f64(cfg.startup_timeout_s);
        // pings are answered after the servos' current Return Delay Time (up to 508 us)
        bus.set_margin(
            Duration::from_secs_f64(cfg.reply_timeout_ms * 1e-3) + Duration::from_micros(600),
        );
        let mut found = [None; MOTORS];
        loop {
            for m in 0..MOTORS {
                if found[m].is_none() {
                    match bus.ping(ids[m]) {
                        Ok((model, fw)) => {
                            found[m] = Some(model);
                            tracing::info!(finger, id = ids[m], model, fw, "servo answers");
                        }
                        Err(DxlError::Io { what, source }) => {
                            return Err(bus_err(finger, DxlError::Io { what, source }));
                        }
                        Err(_) => {}
                    }
                }
            }
            if found.iter().all(Option::is_some) {
                break;
            }
            if t0.elapsed() >= limit {
                let missing: Vec<String> = (0..MOTORS)
                    .filter(|&m| found[m].is_none())
                    .map(|m| ids[m].to_string())
                    .collect();
                return Err(hw_err(
                    finger,
                    format!(
                        "servo ID {} of {file} does not answer a ping (waited {:.1} s)",
                        missing.join(", "),
                        cfg.startup_timeout_s
                    ),
                ));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let expected = cfg.model;
        for m in 0..MOTORS {
            let number = found[m].unwrap_or_default();
            if number != expected.number() {
                let read = Model::from_number(number).map_or_else(
                    || "a model this workspace does not know".to_owned(),
                    |r| r.to_string(),
                );
                return Err(hw_err(
                    finger,
                    format!(
                        "servo ID {} (motor {}) has Model Number {number} ({read}), but {file} says `model = \"{expected}\"` (Model Number {})",
                        ids[m],
                        m + 1,
                        expected.number()
                    ),
                ));
            }
        }
        let mode = match cfg.mode {
            OperatingModeConfig::Velocity => OperatingMode::Velocity,
            OperatingModeConfig::Pwm => OperatingMode::Pwm,
        };
        let mut velocity_limit = [cfg.velocity_limit_radps; MOTORS];
        let mut ceilings = [ServoCeiling {
            pwm_limit: 0,
            current_limit: None,
        }; MOTORS];
        for (m, &id) in ids.iter().enumerate() {
            (velocity_limit[m], ceilings[m]) =
                Self::set_up(finger, &mut bus, cfg, &file, m, id, mode)?;
        }
        // every servo has torque off now: a refusal leaves the finger as it was
        let ceiling_nm = check_ceilings(finger, cfg, &file, &ceilings, demand)?;
        let clamped: Vec<String> = (0..MOTORS)
            .filter(|&m| velocity_limit[m] < cfg.velocity_limit_radps)
            .map(|m| format!("ID {}: {:.2} rad/s", ids[m], velocity_limit[m]))
            .collect();
        if !clamped.is_empty() {
            tracing::info!(
                finger,
                bus_file = %file,
                configured_radps = cfg.velocity_limit_radps,
                servo_limits = %clamped.join(", "),
                "goal velocities clamped to the servos' own Velocity Limit (below the bus file's)"
            );
        }
        bus.set_margin(Duration::from_secs_f64(cfg.reply_timeout_ms * 1e-3));
        Ok(Self {
            finger,
            bus,
            cfg: cfg.clone(),
            ids,
            direction: std::array::from_fn(|m| cfg.servos[m].direction as f64),
            zero: std::array::from_fn(|m| cfg.servos[m].zero_ticks),
            data: [0; BLOCK * MOTORS],
            outcomes: [ReplyOutcome::Timeout; MOTORS],
            alpha: MotorVector::zeros(),
            alpha_dot: MotorVector::zeros(),
            effort: MotorVector::zeros(),
            effort_scale: None,
            observer: None,
            turn_offset: [0; MOTORS],
            seen: [false; MOTORS],
            last_ok_ns: [0; MOTORS],
            hold_ns: 50_000_000,
            counts: FaultCounts::default(),
            latched: None,
            exit_after_ns: exit_after_fault_s.map(|s| (s * 1e9) as u64),
            torque: false,
            velocity_limit,
            ceilings,
            ceiling_nm,
            watchdog: cfg.watchdog_units(),
            last_sent: None,
            watchdog_trips: 0,
            goal: [0; 4 * MOTORS],
            goal_radps: [None; MOTORS],
            exchange: Window::new(100_000),
            period: Window::new(100_000),
            last_start: None,
            stats_file: None,
        })
    }

    /// Sets up servo `id` (motor `m`) with torque off; returns its goal velocity clamp,
    /// rad/s, and its torque ceiling registers.
    fn set_up(
        finger: usize,
        bus: &mut Bus<P>,
        cfg: &BusConfig,
        file: &str,
        m: usize,
        id: u8,
        mode: OperatingMode,
    ) -> Result<(f64, ServoCeiling), VllcError> {
        let servo = format!("servo ID {id} (motor {})", m + 1);
        let fail = |e: DxlError| hw_err(finger, format!("{servo}: start-up: {}", chain(&e)));
        let mut e = [0u8];
        retry(|| bus.read(id, table::HARDWARE_ERROR_STATUS.addr, &mut e)).map_err(fail)?;
        if e[0] != 0 {
            let names: Vec<_> = table::hardware_error_names(e[0]).collect();
            return Err(hw_err(
                finger,
                format!(
                    "{servo} reports a hardware error ({}): reboot it",
                    names.join(", ")
                ),
            ));
        }
        retry(|| bus.write_reg(id, table::TORQUE_ENABLE, 0)).map_err(fail)?;
        // a watchdog an earlier run armed (or that expired when it died: -1, Goal values
        // read-only) is cleared; it is armed again after torque on
        let mut w = [0u8];
        retry(|| bus.read(id, table::BUS_WATCHDOG.addr, &mut w)).map_err(fail)?;
        if w[0] != 0 {
            if w[0] == table::BUS_WATCHDOG_ERROR {
                tracing::info!(
                    finger,
                    id,
                    "Bus Watchdog expired in an earlier run: cleared"
                );
            }
            retry(|| bus.write_reg(id, table::BUS_WATCHDOG, 0)).map_err(fail)?;
        }
        let delay = (cfg.return_delay_us / 2) as i64;
        retry(|| bus.write_reg(id, table::RETURN_DELAY_TIME, delay)).map_err(fail)?;
        retry(|| bus.write_reg(id, table::OPERATING_MODE, mode as i64)).map_err(fail)?;
        let mut o = [0u8];
        retry(|| bus.read(id, table::OPERATING_MODE.addr, &mut o)).map_err(fail)?;
        if o[0] != mode as u8 {
            return Err(hw_err(
                finger,
                format!(
                    "{servo}: Operating Mode reads {} after {} ({mode:?}) was written",
                    o[0], mode as u8
                ),
            ));
        }
        let mut v = [0u8; 4];
        let units = if cfg.write_velocity_limit {
            let want = table::radps_to_velocity(cfg.velocity_limit_radps);
            retry(|| bus.write_reg(id, table::VELOCITY_LIMIT, want as i64)).map_err(fail)?;
            retry(|| bus.read(id, table::VELOCITY_LIMIT.addr, &mut v)).map_err(fail)?;
            let got = i32::from_le_bytes(v);
            if got != want {
                return Err(hw_err(
                    finger,
                    format!(
                        "{servo}: Velocity Limit reads {got} after {want} ({} rad/s, `velocity_limit_radps` of {file}) was written",
                        cfg.velocity_limit_radps
                    ),
                ));
            }
            got
        } else {
            retry(|| bus.read(id, table::VELOCITY_LIMIT.addr, &mut v)).map_err(fail)?;
            i32::from_le_bytes(v)
        };
        let servo_radps = table::velocity_to_radps(units);
        if mode == OperatingMode::Velocity && units <= 0 {
            return Err(hw_err(
                finger,
                format!(
                    "{servo}: Velocity Limit is {units}: the servo refuses every goal velocity; set it, or `write_velocity_limit = true` in {file}"
                ),
            ));
        }
        let mut two = [0u8; 2];
        retry(|| bus.read(id, table::PWM_LIMIT.addr, &mut two)).map_err(fail)?;
        let pwm_limit = u16::from_le_bytes(two);
        // XM430: Current Limit (38); the XL430 has no current sensing and no register 38
        let current_limit = if cfg
            .model
            .spec()
            .item_at(table::CURRENT_LIMIT.addr)
            .is_some()
        {
            retry(|| bus.read(id, table::CURRENT_LIMIT.addr, &mut two)).map_err(fail)?;
            Some(u16::from_le_bytes(two))
        } else {
            None
        };
        Ok((
            cfg.velocity_limit_radps.min(servo_radps),
            ServoCeiling {
                pwm_limit,
                current_limit,
            },
        ))
    }
}
