//! Failed exchanges and hardware errors, counted per servo, and the fault they latch.
//!
//! Every failed exchange of a servo (no reply within the deadline, a CRC or length
//! error, a status error number, a reply of the wrong size) and every hardware error flag is
//! counted per servo and kind ([`FaultCounts`]). `faults.max_consecutive` failures in a row
//! (or `faults.max_total` over the run) latch a [`HwFault`] ([`FaultKind::NoResponse`],
//! [`FaultKind::Corrupt`], [`FaultKind::Device`]), and so does a hardware error when
//! `faults.latch_on_hardware_error`; the cycle then goes SAFE (reason `Internal`, input
//! [`HARDWARE_INPUT`] on `status/vllc-finger-<i>`), and with `on_fault = "disable"` the
//! servos' torque is switched off. After `hardware.exit_after_fault_s` of SAFE the backend
//! ends the process with the fault named, so the launcher reports it.
//!
//! A status packet with the alert bit set is followed by a READ of Hardware Error Status
//! (70) of that servo (the cause: overload, overheating, input voltage, ...).

use handarm_control::vllc::MOTORS;
use handarm_dynamixel::table;
use handarm_dynamixel::{DxlError, OnFault, Port, ReplyOutcome};
use handarm_msgs::codes::SafeReason;
use handarm_runtime::Health;

use super::{DxlFinger, bus_err};
use crate::VllcError;
use crate::hardware::{FaultKind, HARDWARE_INPUT, HwFault};

/// Failure counts of one servo.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServoFaults {
    /// exchanges without a reply in time
    pub timeouts: u64,
    /// replies with a bad CRC or length
    pub crc_errors: u64,
    /// replies with an error number
    pub status_errors: u64,
    /// replies of the wrong size
    pub malformed: u64,
    /// status packets with the hardware alert bit (new alerts, i.e. Hardware Error Status reads)
    pub hardware_errors: u64,
    /// last Hardware Error Status read
    pub hardware_error_bits: u8,
    /// failed exchanges in a row now
    pub consecutive: u32,
}

impl ServoFaults {
    /// Failed exchanges over the run.
    pub fn total(&self) -> u64 {
        self.timeouts + self.crc_errors + self.status_errors + self.malformed
    }
}

/// Failure counts of the finger's servos, motor 1 to 5.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// per servo
    pub servo: [ServoFaults; MOTORS],
    /// sync-read cycles run
    pub cycles: u64,
}

/// The latched fault, with its words.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Latched {
    pub(super) fault: HwFault,
    pub(super) what: String,
    pub(super) at_ns: u64,
}

impl<P: Port> DxlFinger<P> {
    /// The latched fault in words, if any.
    pub fn fault_text(&self) -> Option<&str> {
        self.latched.as_ref().map(|l| l.what.as_str())
    }

    pub(super) fn latch(&mut self, fault: HwFault, what: String, now_ns: u64, health: &mut Health) {
        if self.latched.is_some() {
            return;
        }
        tracing::error!(finger = self.finger, fault = %what, counts = ?self.counts.servo, "bus fault latched: SAFE");
        health.trip(SafeReason::Internal, HARDWARE_INPUT);
        if self.cfg.faults.on_fault == OnFault::Disable {
            self.torque_off_all();
        }
        self.latched = Some(Latched {
            fault,
            what,
            at_ns: now_ns,
        });
    }

    /// Counts servo `m`'s outcome of this cycle; latches on the thresholds.
    pub(super) fn account(
        &mut self,
        m: usize,
        now_ns: u64,
        health: &mut Health,
    ) -> Result<(), VllcError> {
        let id = self.ids[m];
        let o = self.outcomes[m];
        let f = self.cfg.faults;
        let s = &mut self.counts.servo[m];
        let (kind, word) = match o {
            ReplyOutcome::Ok { alert } => {
                s.consecutive = 0;
                if alert && s.hardware_error_bits == 0 {
                    let mut e = [0u8];
                    // the cause; a failed read leaves it unknown (counted as a fault next cycle)
                    let bits = match self.bus.read(id, table::HARDWARE_ERROR_STATUS.addr, &mut e) {
                        // 0x80: flagged, but the register read back clear
                        Ok(_) if e[0] == 0 => 0x80,
                        Ok(_) => e[0],
                        Err(DxlError::Io { what, source }) => {
                            return Err(bus_err(self.finger, DxlError::Io { what, source }));
                        }
                        Err(_) => 0x80,
                    };
                    let s = &mut self.counts.servo[m];
                    s.hardware_errors += 1;
                    s.hardware_error_bits = bits;
                    let names: Vec<_> = table::hardware_error_names(bits).collect();
                    tracing::error!(finger = self.finger, id, errors = ?names, "servo hardware error");
                    if f.latch_on_hardware_error {
                        let what = format!(
                            "servo ID {id} (motor {}) hardware error: {}",
                            m + 1,
                            if names.is_empty() {
                                "alert".to_owned()
                            } else {
                                names.join(", ")
                            }
                        );
                        self.latch(
                            HwFault {
                                kind: FaultKind::Device,
                                motor: Some(m),
                            },
                            what,
                            now_ns,
                            health,
                        );
                    }
                }
                return Ok(());
            }
            ReplyOutcome::Timeout => {
                s.timeouts += 1;
                (FaultKind::NoResponse, "no reply")
            }
            ReplyOutcome::Crc => {
                s.crc_errors += 1;
                (FaultKind::Corrupt, "CRC error")
            }
            ReplyOutcome::Error(_) => {
                s.status_errors += 1;
                (FaultKind::Device, "status error")
            }
            ReplyOutcome::Malformed => {
                s.malformed += 1;
                (FaultKind::Corrupt, "malformed reply")
            }
        };
        s.consecutive += 1;
        let (consecutive, total) = (s.consecutive, s.total());
        if total == 1 || consecutive == 1 && total.is_power_of_two() {
            tracing::warn!(
                finger = self.finger,
                id,
                fault = word,
                total,
                "bus fault counted"
            );
        }
        let over_total = f.max_total > 0 && total >= f.max_total;
        let silent_s = now_ns.saturating_sub(self.last_ok_ns[m]) as f64 * 1e-9;
        if (consecutive >= f.max_consecutive && silent_s >= f.max_silence_s) || over_total {
            let what = if over_total {
                format!(
                    "servo ID {id} (motor {}): {total} failed exchanges (limit {}), last: {word}",
                    m + 1,
                    f.max_total
                )
            } else {
                format!(
                    "servo ID {id} (motor {}): {consecutive} failed exchanges in a row ({word})",
                    m + 1
                )
            };
            self.latch(
                HwFault {
                    kind,
                    motor: Some(m),
                },
                what,
                now_ns,
                health,
            );
        }
        Ok(())
    }
}
