//! The motor angles' whole turns, recovered at each servo's first reading.
//!
//! The bus file's `zero_ticks` is each servo's Present Position at alpha = 0,
//! measured once with the finger at its calibration posture. After a power cycle a servo
//! knows its position within one turn only (Present Position starts in [0, 4096) ticks;
//! e-manual, XM430-W210, "Present Position(132)"), so the whole turns of the calibration
//! are lost. At its first reading after start each servo gets the whole number of turns
//! that puts its Present Position within half a turn (2048 ticks) of `zero_ticks`, logged
//! per servo, and keeps that offset from then on: velocity mode counts turns, so later
//! readings are continuous. This recovers the motor angles whenever every motor starts
//! within half a turn of its calibrated zero: start the finger near its rest posture with
//! the tendons taut (a motor half a turn off its zero has wound or paid out half its
//! pulley's circumference of tendon, which a taut finger at rest cannot have). The bus
//! file says so beside `zero_ticks`.

use handarm_control::vllc::MOTORS;
use handarm_dynamixel::Port;
use handarm_dynamixel::table;

use super::DxlFinger;

/// Present Position ticks per turn (e-manual, X-series, "Present Position(132)": 4096 per
/// revolution).
pub(super) const TICKS_PER_TURN: i32 = table::TICKS_PER_REV as i32;

impl<P: Port> DxlFinger<P> {
    /// The whole turns added to each servo's Present Position at its first reading, in
    /// turns (see the module doc, calibration); 0 for a servo not read yet.
    pub fn turns_applied(&self) -> [i32; MOTORS] {
        self.turn_offset.map(|t| t / TICKS_PER_TURN)
    }

    /// The whole turns that put the Present Position `raw` of motor `m` within half a turn
    /// of its `zero_ticks`, as a tick offset; logged.
    pub(super) fn calibrate(&self, m: usize, raw: i32) -> i32 {
        let turn = i64::from(TICKS_PER_TURN);
        let off_zero = i64::from(raw) - i64::from(self.zero[m]);
        let turns = (off_zero + turn / 2).div_euclid(turn);
        let offset = (-turns * turn) as i32;
        tracing::info!(
            finger = self.finger,
            id = self.ids[m],
            present_ticks = raw,
            zero_ticks = self.zero[m],
            turns_added = -turns,
            "motor angle calibrated: Present Position put within half a turn of the bus file's zero"
        );
        offset
    }
}
