//! The `--config` TOML of llc-finger: gains of the finger law (4.58) and of its null-space
//! joint-limit task, damping of the regularized pseudoinverse (4.43)-(4.52), and the safety
//! thresholds (freshness bounds, start-up grace, joint range margin). Every field is
//! optional; the defaults are those of [`FingerLlcConfig::default`] and of docs/DESIGN.md's
//! safety contract, and `config/default.toml` spells them all out.

use std::path::Path;

use handarm_control::llc::FingerLlcConfig;
use handarm_control::pinv::Damping;
use serde::Deserialize;

use crate::LlcFingerError;

/// llc-finger configuration (the same for every finger).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// gamma_H,llc of (4.58), 1/s (default 10.0).
    pub gamma: f64,
    /// gain k of the joint-limit secondary task q0_dot = -k grad H, rad^2/s (default 0.5).
    pub limit_gain: f64,
    /// damping of the regularized pseudoinverse (4.49), Fig. 4.8 (default k_max = 1e-4,
    /// k_min = 1e-12, s_max = 0.01).
    pub damping: Damping,
    /// freshness bounds and validation thresholds.
    pub safety: Safety,
}

/// Safety thresholds of llc-finger (docs/DESIGN.md, "Safety contract").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Safety {
    /// freshness bound of `finger/<i>/joint_state`, ms of the run's clock (default 10:
    /// 10 periods of vllc-finger's 1 kHz, the 10 ms floor of the contract).
    pub joint_state_max_age_ms: u64,
    /// freshness bound of `finger/<i>/tip_ref`, ms (default 50: 5 periods of mlc-master's
    /// 100 Hz).
    pub tip_ref_max_age_ms: u64,
    /// how long after the first cycle an input may still be missing before SAFE latches,
    /// ms of the run's clock (default 2000; simulated time in lockstep).
    pub startup_grace_ms: u64,
    /// a measured joint angle more than this beyond its URDF limit is out of range (a
    /// sensor fault), milliradians (default 200: the finger joints are soft-stopped by
    /// tendons, so contact loads can push them a little past their nominal limits).
    pub joint_range_margin_mrad: u64,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            joint_state_max_age_ms: 10,
            tip_ref_max_age_ms: 50,
            startup_grace_ms: 2000,
            joint_range_margin_mrad: 200,
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        let law = FingerLlcConfig::default();
        Self {
            gamma: law.gamma,
            limit_gain: law.limit_gain,
            damping: law.damping,
            safety: Safety::default(),
        }
    }
}

impl Config {
    /// Parses and checks a config text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, LlcFingerError> {
        let c: Config = toml::from_str(text).map_err(|source| LlcFingerError::ConfigParse {
            origin: origin.to_owned(),
            source,
        })?;
        c.check(origin)?;
        Ok(c)
    }

    /// Reads `path`, or the defaults when `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, LlcFingerError> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path).map_err(|source| LlcFingerError::ConfigRead {
            file: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    fn check(&self, origin: &str) -> Result<(), LlcFingerError> {
        let bad = |field: &'static str| {
            Err(LlcFingerError::ConfigValue {
                origin: origin.to_owned(),
                field,
                value: "0".to_owned(),
                reason: "must be > 0",
            })
        };
        if self.safety.joint_state_max_age_ms == 0 {
            return bad("safety.joint_state_max_age_ms");
        }
        if self.safety.tip_ref_max_age_ms == 0 {
            return bad("safety.tip_ref_max_age_ms");
        }
        Ok(())
    }

    /// The finger law's configuration.
    pub fn law(&self) -> FingerLlcConfig {
        FingerLlcConfig {
            gamma: self.gamma,
            damping: self.damping,
            limit_gain: self.limit_gain,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every file in `config/` parses and passes the checks; `default.toml` is the defaults.
    #[test]
    fn every_shipped_config_parses() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let c = Config::load(Some(&p)).unwrap_or_else(|e| panic!("{}: {e:?}", p.display()));
                if p.file_name().is_some_and(|f| f == "default.toml") {
                    assert_eq!(
                        c,
                        Config::default(),
                        "default.toml must spell out the defaults"
                    );
                }
                n += 1;
            }
        }
        assert!(n >= 1, "no config file shipped in {}", dir.display());
    }

    #[test]
    fn defaults_are_the_control_crates() {
        assert_eq!(Config::default().law(), FingerLlcConfig::default());
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused() {
        let e = Config::from_toml("limit_gian = 3.0", "x.toml").unwrap_err();
        assert!(matches!(e, LlcFingerError::ConfigParse { .. }), "{e:?}");
        let e = Config::from_toml("[damping]\nfoo = 1", "x.toml").unwrap_err();
        assert!(matches!(e, LlcFingerError::ConfigParse { .. }), "{e:?}");
        let e = Config::from_toml("[safety]\ntip_ref_max_age_ms = 0", "x.toml").unwrap_err();
        assert!(e.to_string().contains("safety.tip_ref_max_age_ms"), "{e}");
        let c = Config::from_toml("limit_gain = 0.0\n[safety]\nstartup_grace_ms = 5", "x").unwrap();
        assert_eq!(c.limit_gain, 0.0);
        assert_eq!(c.safety.startup_grace_ms, 5);
        assert_eq!(c.gamma, FingerLlcConfig::default().gamma);
    }
}
