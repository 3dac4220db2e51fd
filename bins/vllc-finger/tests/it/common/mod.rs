//! Helpers shared by the integration tests of vllc-finger.

use handarm_runtime::{Health, Tick};
use handarm_vllc_finger::{FingerHardware, HwFault, MotorCommand, SensorReading, VllcError};

/// A finger that returns one fixed reading (or none) and keeps only the last command: no
/// allocation, so the allocation tests can use it too.
#[derive(Debug, Default)]
pub(crate) struct Probe {
    /// what every `read` returns
    pub(crate) reading: Option<SensorReading>,
    /// the last command written
    pub(crate) last: Option<MotorCommand>,
}

impl FingerHardware for Probe {
    fn backend(&self) -> &'static str {
        "probe"
    }
    fn has_joint_sensors(&self) -> bool {
        true
    }
    fn enable(&mut self, _: u64) -> Result<(), VllcError> {
        Ok(())
    }
    fn disable(&mut self, _: u64) -> Result<(), VllcError> {
        Ok(())
    }
    fn read(&mut self, _: &Tick, _: &mut Health) -> Result<Option<SensorReading>, VllcError> {
        Ok(self.reading)
    }
    fn write(&mut self, _: &Tick, c: &MotorCommand, _: &mut Health) -> Result<(), VllcError> {
        self.last = Some(*c);
        Ok(())
    }
    fn fault(&self) -> Option<HwFault> {
        None
    }
}
