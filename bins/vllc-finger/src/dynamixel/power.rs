//! Torque on and off: power-on with the Bus Watchdog armed, the stop, and the watchdog
//! after a host stall.
//!
//! [`enable`](crate::hardware::FingerHardware::enable) writes a zero goal, torque on, then arms the Bus
//! Watchdog (98) at `watchdog_ms`: a vllc-finger that dies or hangs
//! sends no more instructions, and every servo stops its motor within that period
//! (e-manual, XM430-W210 "Bus Watchdog(98)": with torque on, no instruction packet for the
//! period stops the servo, the register then reads -1 and Goal values are read-only until
//! 0 is written).
//!
//! Stop ([`disable`](crate::hardware::FingerHardware::disable), every end of the process that is not a
//! kill: a signal, the end of the run, a fatal error): one SYNC WRITE of zero goals, then
//! torque off (`on_stop = "torque-off"`) or torque left on holding the zero goal
//! (`"hold"`), then the Bus Watchdog disarmed (a holding servo would otherwise stop on its
//! expiry). A failed stop exchange is a warning; the stop goes on with the next servo.
//!
//! A cycle that starts more than half a watchdog period after the last one (the host
//! stalled) reads every servo's Bus Watchdog: one that expired in the stall is cleared and
//! armed again (counted, a warning), so the goals are taken again, as plant-sim's command
//! watchdog applies commands again once they are fresh.

use std::time::{Duration, Instant};

use handarm_control::vllc::MOTORS;
use handarm_dynamixel::table;
use handarm_dynamixel::{DxlError, OnStop, Port};

use super::{DxlFinger, bus_err, chain, goal_register, retry};
use crate::VllcError;

impl<P: Port> DxlFinger<P> {
    pub(super) fn torque_off_all(&mut self) {
        self.write_all(table::TORQUE_ENABLE, 0, "torque off");
        self.torque = false;
        self.goal_radps = [None; MOTORS];
    }

    /// Writes `value` into `reg` of every servo (retried; a failure is a warning naming
    /// `what`, and the next servo is still written). Returns whether all were written.
    fn write_all(&mut self, reg: table::Register, value: i64, what: &'static str) -> bool {
        let mut ok = true;
        for m in 0..MOTORS {
            let (bus, id) = (&mut self.bus, self.ids[m]);
            if let Err(e) = retry(|| bus.write_reg(id, reg, value)) {
                tracing::warn!(finger = self.finger, id, error = %chain(&e), "{what} failed");
                ok = false;
            }
        }
        ok
    }

    /// A SYNC WRITE of zero goals to every servo.
    fn zero_goals(&mut self) -> Result<(), DxlError> {
        let (addr, n) = goal_register(self.cfg.mode);
        let zeros = [0u8; 4 * MOTORS];
        self.bus.sync_write(addr, &self.ids, &zeros[..n * MOTORS])
    }

    /// The stop of the module doc: zero goals, torque off or hold, watchdog disarmed.
    /// Returns what was done, in words.
    pub(super) fn stop(&mut self) -> &'static str {
        if let Err(e) = self.zero_goals() {
            tracing::warn!(finger = self.finger, error = %chain(&e), "zero goals at stop failed");
        }
        let done = match self.cfg.on_stop {
            OnStop::TorqueOff => {
                self.torque_off_all();
                "goals zeroed, torque off"
            }
            OnStop::Hold if self.torque => "goals zeroed, torque held",
            OnStop::Hold => "goals zeroed, torque was off",
        };
        if self.watchdog > 0 {
            self.write_all(table::BUS_WATCHDOG, 0, "Bus Watchdog disarm");
        }
        done
    }

    /// Zero goals, torque on, then the Bus Watchdog armed (it watches only servos with
    /// torque on; from then on the 1 kHz cycle keeps it fed).
    pub(super) fn power_on(&mut self) -> Result<(), VllcError> {
        self.zero_goals().map_err(|e| bus_err(self.finger, e))?;
        for m in 0..MOTORS {
            let (bus, id) = (&mut self.bus, self.ids[m]);
            // torque is on from the first servo that took it: a failure below stops them
            self.torque = true;
            retry(|| bus.write_reg(id, table::TORQUE_ENABLE, 1))
                .map_err(|e| bus_err(self.finger, e))?;
        }
        if self.watchdog > 0 {
            for m in 0..MOTORS {
                let (bus, id, units) = (&mut self.bus, self.ids[m], self.watchdog as i64);
                retry(|| bus.write_reg(id, table::BUS_WATCHDOG, units))
                    .map_err(|e| bus_err(self.finger, e))?;
            }
        }
        self.last_sent = Some(Instant::now());
        Ok(())
    }

    /// After a host stall of `gap` (no instruction for that long): any servo whose Bus
    /// Watchdog expired meanwhile (its goals are read-only now) is cleared and armed again.
    pub(super) fn recover_watchdog(&mut self, gap: Duration) {
        let mut expired = Vec::new();
        for m in 0..MOTORS {
            let id = self.ids[m];
            let mut w = [0u8];
            // a failed read is left to the cycle's own fault counting
            if self.bus.read(id, table::BUS_WATCHDOG.addr, &mut w).is_ok()
                && w[0] == table::BUS_WATCHDOG_ERROR
            {
                let (bus, units) = (&mut self.bus, self.watchdog as i64);
                let again = retry(|| {
                    bus.write_reg(id, table::BUS_WATCHDOG, 0)?;
                    bus.write_reg(id, table::BUS_WATCHDOG, units)
                });
                if let Err(e) = again {
                    tracing::warn!(finger = self.finger, id, error = %chain(&e), "Bus Watchdog re-arm failed");
                }
                expired.push(id);
            }
        }
        if !expired.is_empty() {
            self.watchdog_trips += 1;
            tracing::warn!(
                finger = self.finger,
                ids = ?expired,
                stall_ms = gap.as_secs_f64() * 1e3,
                watchdog_ms = self.cfg.watchdog_ms,
                "Bus Watchdog expired in a host stall (the motors stopped): cleared and armed again"
            );
        }
    }
}
