//! The Dynamixel backend: [`FingerHardware`] over a Protocol 2.0 servo bus (five X-series
//! servos, one per motor), through `handarm_dynamixel::Bus` on a serial port.
//!
//! Where each part lives:
//! - `startup.rs`: opening the bus and setting every servo up with torque off (model,
//!   Operating Mode, Return Delay Time, Velocity Limit), before anything moves;
//! - `ceiling.rs`: the start-up check of each servo's torque ceiling against what the VLLC
//!   may command ([`TorqueDemand`]);
//! - `calibration.rs`: the whole turns of each motor's angle recovered at its first reading;
//! - `effort.rs`: register 126 (Present Current or Present Load) as the motor's torque
//!   ([`EffortScale`]);
//! - `power.rs`: torque on with the Bus Watchdog armed, the stop, the watchdog after a host
//!   stall;
//! - `faults.rs`: failed exchanges and hardware errors counted per servo, the latched fault;
//! - this file: the backend itself ([`DxlFinger`]) and its cycle.
//!
//! Every cycle: one SYNC READ of Present Current/Velocity/Position (126..136) of the five
//! servos in [`read`](FingerHardware::read), one SYNC WRITE of their goals in
//! [`write`](FingerHardware::write). Register 126 is the servo's effort, Present Current
//! on the XM430 models, Present Load on the XL430 (`handarm_dynamixel::model`); with an
//! [`EffortScale`] ([`DxlFinger::with_effort`], from `[hardware.loaded_estimate]` of the
//! config) it becomes the motor's output-shaft torque, [`SensorReading::motor_effort`],
//! from which the cycle estimates the joint angles under load (4.68). For that estimate the
//! angle and velocity can be read through a [`MotorStateObserver`] per servo
//! ([`DxlFinger::with_observer`]): Present Position and Present Velocity are rounded to
//! steps that matter at the grasp's scale, and the observer reads a turning motor finer.
//! A cycle that starts more than half a watchdog period after the last one (the host
//! stalled) first looks at every servo's Bus Watchdog (`power.rs`). The bus has no joint
//! sensors: the cycle estimates the joint angles from the motors, by (4.68) from the motor
//! angles and efforts, or by (4.70) (`q = A+ B alpha`) without the efforts, and that
//! estimate is what `finger/<i>/joint_state` carries (unless the hand's joint sensors are
//! read beside the bus, [`crate::joint_sensors`]). A servo silent for longer than the hold
//! ([`DxlFinger::with_hold`]) gets a zero goal: its state is unknown.
//!
//! Modes ([`OperatingModeConfig`]): in **velocity** mode the Goal Velocity is the VLLC's
//! motor velocity reference alpha_dot_ref (4.84) (motion term (4.78) plus pretension term),
//! clamped to the servo's limit (`startup.rs`); the servo's own velocity PI loop closes the
//! loop, so the VLLC's PID runs but its duty is not sent (it only feeds the SAFE-hold
//! bookkeeping). In **PWM** mode the Goal PWM is the VLLC PID's duty, as with the simulated
//! finger, clamped to the PWM Limit (a goal above it is refused by the servo, and a SYNC
//! WRITE has no reply to say so).

mod calibration;
mod ceiling;
mod effort;
mod faults;
mod power;
mod startup;

pub use ceiling::{ServoCeiling, TorqueDemand};
pub use effort::EffortScale;
pub use faults::{FaultCounts, ServoFaults};

use std::path::PathBuf;
use std::time::{Duration, Instant};

use handarm_control::vllc::{MOTORS, MotorStateObserver, MotorVector, ServoVelocityLoop};
use handarm_dynamixel::table;
use handarm_dynamixel::{Bus, BusConfig, DxlError, OperatingModeConfig, Port, ReplyOutcome};
use handarm_msgs::codes::SafeReason;
use handarm_runtime::{Health, Tick, Window};

use crate::VllcError;
use crate::hardware::{FingerHardware, HARDWARE_INPUT, HwFault, MotorCommand, SensorReading};

use faults::Latched;

const BACKEND: &str = "dynamixel";
const BLOCK: usize = table::PRESENT_BLOCK.size as usize;

/// A finger on a Dynamixel bus.
pub struct DxlFinger<P: Port> {
    finger: usize,
    bus: Bus<P>,
    cfg: BusConfig,
    ids: [u8; MOTORS],
    direction: [f64; MOTORS],
    zero: [i32; MOTORS],
    data: [u8; BLOCK * MOTORS],
    outcomes: [ReplyOutcome; MOTORS],
    alpha: MotorVector,
    alpha_dot: MotorVector,
    /// the motors' output-shaft torque from register 126, N m (motor frame)
    effort: MotorVector,
    /// register 126 to N m; `None`: no effort in the readings
    effort_scale: Option<EffortScale>,
    /// the motor-state observers on the quantized angle and velocity; `None`: the
    /// readings as they are
    observer: Option<[MotorStateObserver; MOTORS]>,
    /// each servo's goal velocity as last written, motor frame, rad/s (`None`: it tracks
    /// none, torque off or PWM mode), for the observer's reading of its velocity loop
    goal_radps: [Option<f64>; MOTORS],
    /// whole turns added to each servo's Present Position at its first reading, ticks
    /// (see the module doc, calibration)
    turn_offset: [i32; MOTORS],
    seen: [bool; MOTORS],
    /// when each servo last answered, ns (run's time base)
    last_ok_ns: [u64; MOTORS],
    /// a servo's held reading is used this long after its last reply, ns; then goal 0
    hold_ns: u64,
    counts: FaultCounts,
    latched: Option<Latched>,
    exit_after_ns: Option<u64>,
    torque: bool,
    /// goal velocities are clamped to this per motor, rad/s (bus file and servo limits)
    velocity_limit: [f64; MOTORS],
    /// the servos' torque ceiling registers, read at start-up
    ceilings: [ServoCeiling; MOTORS],
    /// the output-shaft torque each servo's ceiling gives, N m (`None`: not known, a scale
    /// not set or no [`TorqueDemand`] given)
    ceiling_nm: [Option<f64>; MOTORS],
    /// the Bus Watchdog value armed at enable (0: off)
    watchdog: u8,
    /// when the last cycle (or enable) sent its instructions
    last_sent: Option<Instant>,
    /// Bus Watchdog expiries found after host stalls (then cleared and armed again)
    watchdog_trips: u64,
    goal: [u8; 4 * MOTORS],
    exchange: Window,
    period: Window,
    last_start: Option<Instant>,
    /// where [`DxlFinger::stats_json`] goes when the backend is dropped
    stats_file: Option<PathBuf>,
}

impl<P: Port> Drop for DxlFinger<P> {
    fn drop(&mut self) {
        if let Some(f) = self.stats_file.take()
            && let Err(e) = std::fs::write(&f, self.stats_json())
        {
            tracing::warn!(file = %f.display(), error = %e, "cannot write the bus statistics");
        }
    }
}

impl<P: Port> std::fmt::Debug for DxlFinger<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DxlFinger")
            .field("finger", &self.finger)
            .field("ids", &self.ids)
            .field("baud", &self.cfg.baud)
            .field("counts", &self.counts)
            .field("fault", &self.fault_text())
            .finish_non_exhaustive()
    }
}

fn hw_err(finger: usize, what: String) -> VllcError {
    VllcError::Hardware {
        finger,
        backend: BACKEND,
        what,
    }
}

/// A bus error with its causes, in words.
fn chain(e: &DxlError) -> String {
    let mut what = e.to_string();
    let mut src = std::error::Error::source(e);
    while let Some(s) = src {
        what.push_str(": ");
        what.push_str(&s.to_string());
        src = s.source();
    }
    what
}

fn bus_err(finger: usize, e: DxlError) -> VllcError {
    hw_err(finger, chain(&e))
}

/// The goal register of a mode and its size, bytes.
fn goal_register(mode: OperatingModeConfig) -> (u16, usize) {
    let r = match mode {
        OperatingModeConfig::Velocity => table::GOAL_VELOCITY,
        OperatingModeConfig::Pwm => table::GOAL_PWM,
    };
    (r.addr, r.size as usize)
}

/// Start-up and shut-down exchanges are retried: a reply that comes late on a loaded
/// machine (12 processes starting at once) is not a broken servo. Port errors are not retried.
const SETUP_ATTEMPTS: usize = 5;

fn retry<T>(mut f: impl FnMut() -> Result<T, DxlError>) -> Result<T, DxlError> {
    let mut k = 1;
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e @ DxlError::Io { .. }) => return Err(e),
            Err(e) if k >= SETUP_ATTEMPTS => return Err(e),
            Err(e) => {
                tracing::warn!(attempt = k, error = %e, "bus exchange failed, retrying");
                k += 1;
            }
        }
    }
}

impl<P: Port> DxlFinger<P> {
    /// A servo that did not answer keeps being driven from its last reading for `s` seconds
    /// (then its goal is zero); the sensor freshness bound of the config (default 50 ms).
    pub fn with_hold(mut self, s: f64) -> Self {
        self.hold_ns = (s.max(0.0) * 1e9) as u64;
        self
    }

    /// Writes the bus statistics ([`DxlFinger::stats_json`]) to `file` when the backend is
    /// dropped (the process ends).
    pub fn with_stats_file(mut self, file: Option<PathBuf>) -> Self {
        self.stats_file = file;
        self
    }

    /// The failure counts so far.
    pub fn counts(&self) -> &FaultCounts {
        &self.counts
    }

    /// Reads register 126 as the motors' output-shaft torque with `scale`
    /// ([`EffortScale::new`]): the readings then carry [`SensorReading::motor_effort`].
    pub fn with_effort(mut self, scale: EffortScale) -> Self {
        self.effort_scale = Some(scale);
        self
    }

    /// Reads the motor angles and velocities through a [`MotorStateObserver`] per servo (on
    /// the steps of Present Position and Present Velocity, with the acceleration noise
    /// `acceleration`, rad/s^2/sqrt(Hz)): finer than one step of either when the motor
    /// turns slowly, for the loaded joint estimate (4.68). With `servo`, the servos'
    /// velocity loop, in velocity mode and with the effort read ([`DxlFinger::with_effort`]),
    /// each observer also reads the velocity from the servo's loop: the goal last written
    /// and the torque register 126 reports (its step: one register unit). A gap of more
    /// than [`OBSERVER_MAX_GAP_S`] between a servo's readings restarts its observer.
    pub fn with_observer(
        mut self,
        acceleration: f64,
        servo: Option<ServoVelocityLoop>,
    ) -> Result<Self, VllcError> {
        let finger = self.finger;
        let law = |source| VllcError::Law { finger, source };
        let angle_step = table::ticks_to_rad(1);
        let velocity_step = table::velocity_to_radps(1);
        let mut one =
            MotorStateObserver::new(angle_step, velocity_step, acceleration, OBSERVER_MAX_GAP_S)
                .map_err(law)?;
        if let (Some(servo), Some(scale), OperatingModeConfig::Velocity) =
            (servo, self.effort_scale, self.cfg.mode)
        {
            one = one
                .with_servo_loop(servo, scale.torque_nm(1).abs())
                .map_err(law)?;
        }
        self.observer = Some(std::array::from_fn(|_| one.clone()));
        Ok(self)
    }

    /// The motors' output-shaft torque from the last sync read, N m (motor frame), if the
    /// backend reads it ([`DxlFinger::with_effort`]).
    pub fn efforts(&self) -> Option<&MotorVector> {
        self.effort_scale.map(|_| &self.effort)
    }

    /// Bus timing so far as JSON: the sync-read exchange time and the cycle period
    /// (p50/p99/max, microseconds), the replies the client dropped as not the exchange's,
    /// the port calls a signal interrupted, the Bus Watchdog expiries after host stalls, and
    /// the failure counts per servo.
    pub fn stats_json(&mut self) -> String {
        let e = self.exchange.summary();
        let p = self.period.summary();
        let mean = if p.count > 0 {
            self.period.samples().iter().sum::<u64>() as f64 / p.count as f64
        } else {
            0.0
        };
        let servos: Vec<String> = (0..MOTORS)
            .map(|m| {
                let s = &self.counts.servo[m];
                format!(
                    "{{\"id\": {}, \"timeouts\": {}, \"crc_errors\": {}, \"status_errors\": {}, \"malformed\": {}, \"hardware_errors\": {}, \"hardware_error_bits\": {}}}",
                    self.ids[m], s.timeouts, s.crc_errors, s.status_errors, s.malformed, s.hardware_errors, s.hardware_error_bits
                )
            })
            .collect();
        format!(
            "{{\"backend\": \"{BACKEND}\", \"baud\": {}, \"cycles\": {}, \"exchange_p50_us\": {:.1}, \"exchange_p99_us\": {:.1}, \"exchange_max_us\": {:.1}, \"period_p50_us\": {:.1}, \"period_p99_us\": {:.1}, \"period_max_us\": {:.1}, \"rate_hz\": {:.1}, \"dropped_replies\": {}, \"interrupted\": {}, \"watchdog_trips\": {}, \"fault\": {}, \"servos\": [{}]}}\n",
            self.cfg.baud,
            self.counts.cycles,
            e.p50 as f64 / 1e3,
            e.p99 as f64 / 1e3,
            e.max as f64 / 1e3,
            p.p50 as f64 / 1e3,
            p.p99 as f64 / 1e3,
            p.max as f64 / 1e3,
            if mean > 0.0 { 1e9 / mean } else { 0.0 },
            self.bus.counters().dropped_replies,
            self.bus.counters().interrupted,
            self.watchdog_trips,
            self.latched
                .as_ref()
                .map_or("null".to_owned(), |l| format!("{:?}", l.what)),
            servos.join(", ")
        )
    }
}

/// A gap between a servo's readings longer than this restarts its motor-state observer, s
/// (a host stall, a servo that did not answer): the motion across it is not the observer's
/// constant velocity.
pub const OBSERVER_MAX_GAP_S: f64 = 0.1;

fn le_i32(b: &[u8]) -> i32 {
    i32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

impl<P: Port> FingerHardware for DxlFinger<P> {
    fn backend(&self) -> &'static str {
        BACKEND
    }

    fn has_joint_sensors(&self) -> bool {
        false
    }

    fn enable(&mut self, _stamp_ns: u64) -> Result<(), VllcError> {
        let r = self.power_on();
        if let Err(e) = &r {
            // no node runs to call disable: leave the servos as a stop would
            tracing::warn!(finger = self.finger, error = %e, "enable failed: stopping the servos");
            self.stop();
        }
        r
    }

    fn disable(&mut self, _stamp_ns: u64) -> Result<(), VllcError> {
        let done = self.stop();
        let json = self.stats_json();
        tracing::info!(finger = self.finger, stop = done, bus = %json.trim(), "dynamixel bus stopped");
        Ok(())
    }

    fn read(
        &mut self,
        tick: &Tick,
        health: &mut Health,
    ) -> Result<Option<SensorReading>, VllcError> {
        let t0 = Instant::now();
        if let Some(l) = self.last_start {
            self.period.record((t0 - l).as_nanos() as u64);
        }
        self.last_start = Some(t0);
        if let Some(l) = self.last_sent
            && self.torque
            && self.watchdog > 0
        {
            let gap = t0 - l;
            let period =
                Duration::from_millis(self.watchdog as u64 * table::BUS_WATCHDOG_UNIT_MS as u64);
            if gap * 2 >= period {
                self.recover_watchdog(gap);
            }
        }
        self.last_sent = Some(t0);
        self.bus
            .sync_read(
                table::PRESENT_BLOCK.addr,
                table::PRESENT_BLOCK.size,
                &self.ids,
                &mut self.data,
                &mut self.outcomes,
            )
            .map_err(|e| bus_err(self.finger, e))?;
        self.exchange.record(t0.elapsed().as_nanos() as u64);
        if self.counts.cycles == 0 {
            // silence counts from the first cycle
            self.last_ok_ns = [tick.t_ns; MOTORS];
        }
        self.counts.cycles += 1;
        for m in 0..MOTORS {
            if let ReplyOutcome::Ok { .. } = self.outcomes[m] {
                let b = &self.data[m * BLOCK..(m + 1) * BLOCK];
                let d = self.direction[m];
                if let Some(scale) = self.effort_scale {
                    self.effort[m] = d * scale.torque_nm(i16::from_le_bytes([b[0], b[1]]));
                }
                let raw = le_i32(&b[6..10]);
                if !self.seen[m] {
                    self.turn_offset[m] = self.calibrate(m, raw);
                }
                let ticks = raw
                    .wrapping_add(self.turn_offset[m])
                    .wrapping_sub(self.zero[m]);
                let alpha = d * table::ticks_to_rad(ticks);
                let alpha_dot = d * table::velocity_to_radps(le_i32(&b[2..6]));
                (self.alpha[m], self.alpha_dot[m]) = match &mut self.observer {
                    Some(o) => {
                        let dt = tick.t_ns.saturating_sub(self.last_ok_ns[m]) as f64 * 1e-9;
                        let torque = if self.effort_scale.is_some() {
                            self.effort[m]
                        } else {
                            f64::NAN
                        };
                        o[m].update_in_loop(alpha, alpha_dot, torque, self.goal_radps[m], dt)
                    }
                    None => (alpha, alpha_dot),
                };
                self.seen[m] = true;
                self.last_ok_ns[m] = tick.t_ns;
            }
            self.account(m, tick.t_ns, health)?;
        }
        if let Some(l) = &self.latched {
            health.trip(SafeReason::Internal, HARDWARE_INPUT);
            if let Some(after) = self.exit_after_ns
                && tick.t_ns.saturating_sub(l.at_ns) >= after
            {
                return Err(hw_err(self.finger, l.what.clone()));
            }
        }
        if !self.seen.iter().all(|&s| s) {
            return Ok(None);
        }
        Ok(Some(SensorReading {
            stamp_ns: tick.t_ns,
            joint_angles: None,
            motor_angles: self.alpha,
            motor_velocities: self.alpha_dot,
            motor_effort: self.effort_scale.map(|_| self.effort),
        }))
    }

    fn write(
        &mut self,
        tick: &Tick,
        cmd: &MotorCommand,
        _health: &mut Health,
    ) -> Result<(), VllcError> {
        if !self.torque {
            return Ok(());
        }
        let (addr, n) = goal_register(self.cfg.mode);
        for m in 0..MOTORS {
            let lim = self.velocity_limit[m];
            // a servo silent for longer than the hold gets a zero goal: its state is unknown
            let ok = self.seen[m] && tick.t_ns.saturating_sub(self.last_ok_ns[m]) <= self.hold_ns;
            let d = self.direction[m];
            match self.cfg.mode {
                OperatingModeConfig::Velocity => {
                    let w = if ok && cmd.velocity_ref[m].is_finite() {
                        cmd.velocity_ref[m].clamp(-lim, lim)
                    } else {
                        0.0
                    };
                    let v = table::radps_to_velocity(d * w);
                    self.goal[4 * m..4 * m + 4].copy_from_slice(&v.to_le_bytes());
                    self.goal_radps[m] = Some(d * table::velocity_to_radps(v));
                }
                OperatingModeConfig::Pwm => {
                    let u = if ok { cmd.duty[m] } else { 0.0 };
                    // a Goal PWM above the PWM Limit would be refused (module doc)
                    let pwm = i16::try_from(self.ceilings[m].pwm_limit).unwrap_or(i16::MAX);
                    let v = table::duty_to_pwm(d * u).clamp(-pwm, pwm);
                    self.goal[2 * m..2 * m + 2].copy_from_slice(&v.to_le_bytes());
                }
            }
        }
        self.bus
            .sync_write(addr, &self.ids, &self.goal[..n * MOTORS])
            .map_err(|e| bus_err(self.finger, e))
    }

    fn fault(&self) -> Option<HwFault> {
        self.latched.as_ref().map(|l| l.fault)
    }
}

#[cfg(test)]
mod tests;
