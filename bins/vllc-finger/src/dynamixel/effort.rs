//! Register 126 as the motor's output-shaft torque: Present Current on the XM430 models,
//! Present Load on the XL430 (`handarm_dynamixel::model`), for the VLLC's loaded joint
//! estimate (4.68) and the tension estimate.

use handarm_dynamixel::Model;
use handarm_dynamixel::model::Present126;

use crate::VllcError;
use crate::config::LoadedEstimateConfig;

/// What register 126 (Present Current or Present Load) means at a motor's output shaft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EffortScale {
    /// output-shaft torque per register unit, N m
    nm_per_unit: f64,
}

impl EffortScale {
    /// The scale of `model`'s register 126 from `effort` (`[hardware.loaded_estimate]` of the
    /// config `origin`): Present Current units (mA each, per the model) times
    /// `torque_per_amp_nm`, or Present Load units (a fraction of the maximum torque each;
    /// e-manual, XL430-W250, "Present Load(126)") times `full_load_torque_nm`. Fails naming
    /// the field when the one the model needs is missing.
    pub fn new(
        model: Model,
        effort: &LoadedEstimateConfig,
        origin: &str,
    ) -> Result<Self, VllcError> {
        let missing = |field, reason| VllcError::ConfigUnset {
            origin: origin.to_owned(),
            field,
            reason,
        };
        let nm_per_unit = match model.spec().present_126 {
            Present126::Current { unit_ma } => {
                effort.torque_per_amp_nm.ok_or(missing(
                    "hardware.loaded_estimate.torque_per_amp_nm",
                    "the bus file's servo model reports Present Current in register 126 (the XM430 models); give the output-shaft torque per A",
                ))? * unit_ma
                    * 1e-3
            }
            Present126::Load { unit_percent } => {
                effort.full_load_torque_nm.ok_or(missing(
                    "hardware.loaded_estimate.full_load_torque_nm",
                    "the bus file's servo model reports Present Load in register 126 (the XL430 models); give the output-shaft torque at 100 % load",
                ))? * unit_percent
                    * 1e-2
            }
        };
        Ok(Self { nm_per_unit })
    }

    /// The output-shaft torque of a register 126 value, N m, in the servo's own direction.
    pub fn torque_nm(&self, raw: i16) -> f64 {
        f64::from(raw) * self.nm_per_unit
    }
}
