//! The `--config` TOML of llc-arm: `[law]`, the control crate's own
//! [`ArmLlcConfig`] (gain of (4.54), damping of the regularized pseudoinverse (4.43)-(4.52),
//! rotation threshold (2.58)), and `[safety]`, the thresholds of the process (freshness
//! bounds, start-up grace, joint range margin). Every field is optional; the defaults are
//! [`ArmLlcConfig::default`] and those of docs/DESIGN.md's safety contract, and
//! `config/default.toml` spells them all out. The palm offset tT_p (4.55) comes from the
//! robot description: `law.tool` is refused.

use std::path::Path;

use handarm_control::llc::{ArmLlcConfig, ToolOffset};
use handarm_runtime::llc::{ConfigError, Freshness, load_config};
use nalgebra::Isometry3;
use serde::Deserialize;

/// llc-arm configuration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The arm law, without its tool offset.
    pub law: ArmLlcConfig,
    /// Freshness bounds and validation thresholds.
    pub safety: Safety,
}

/// Safety thresholds of llc-arm (docs/DESIGN.md, "Safety contract").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Safety {
    /// freshness bound of `arm/joint_state`, ms of the run's clock (default 10: 10 periods
    /// of plant-sim's 1 kHz, the 10 ms floor of the contract).
    pub joint_state_max_age_ms: u64,
    /// freshness bound of `arm/palm_goal`, ms (default 50: 5 periods of mlc-master's 100 Hz).
    pub palm_goal_max_age_ms: u64,
    /// how long after the first cycle an input may still be missing before SAFE latches,
    /// ms of the run's clock (default 2000; simulated time in lockstep).
    pub startup_grace_ms: u64,
    /// a measured joint angle more than this beyond its URDF limit is out of range (a
    /// sensor fault), milliradians (default 100).
    pub joint_range_margin_mrad: u64,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            joint_state_max_age_ms: 10,
            palm_goal_max_age_ms: 50,
            startup_grace_ms: 2000,
            joint_range_margin_mrad: 100,
        }
    }
}

impl From<&Safety> for Freshness {
    fn from(s: &Safety) -> Self {
        const MS: u64 = 1_000_000;
        Self {
            joint_state_max_age_ns: s.joint_state_max_age_ms * MS,
            goal_max_age_ns: s.palm_goal_max_age_ms * MS,
            startup_grace_ns: s.startup_grace_ms * MS,
        }
    }
}

impl Config {
    /// Parses and checks a config text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let c: Config = toml::from_str(text).map_err(|e| ConfigError::parse(origin, e))?;
        c.check(origin)?;
        Ok(c)
    }

    /// Reads `path`, or the defaults when `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        load_config(path, Self::from_toml)
    }

    fn check(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |field: &'static str, value: String, reason: &'static str| {
            Err(ConfigError::Value {
                origin: origin.to_owned(),
                field,
                value,
                reason,
            })
        };
        let s = &self.safety;
        if s.joint_state_max_age_ms == 0 {
            return bad("safety.joint_state_max_age_ms", "0".into(), "must be > 0");
        }
        if s.palm_goal_max_age_ms == 0 {
            return bad("safety.palm_goal_max_age_ms", "0".into(), "must be > 0");
        }
        if self.law.tool != ToolOffset::default() {
            let value = format!("{:?}", self.law.tool);
            return bad("law.tool", value, "is the robot description's tool frame");
        }
        Ok(())
    }

    /// The arm law's configuration, with the palm-on-flange offset tT_p of (4.55) taken from
    /// the robot description.
    pub fn law(&self, tool: &Isometry3<f64>) -> ArmLlcConfig {
        ArmLlcConfig {
            tool: ToolOffset::from(tool),
            ..self.law
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handarm_control::pinv::Damping;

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
        let law = Config::default().law(&Isometry3::identity());
        assert_eq!(law, ArmLlcConfig::default());
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused() {
        let e = Config::from_toml("gama = 3.0", "x.toml").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e:?}");
        let e = Config::from_toml("[safety]\nfoo = 1", "x.toml").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e:?}");
        let e = Config::from_toml("[safety]\njoint_state_max_age_ms = 0", "x.toml").unwrap_err();
        assert!(
            e.to_string().contains("safety.joint_state_max_age_ms"),
            "{e}"
        );
        let c =
            Config::from_toml("[law]\ngamma = 2.5\n[law.damping]\ns_max = 0.02", "x.toml").unwrap();
        assert_eq!(c.law.gamma, 2.5);
        assert_eq!(c.law.damping.s_max, 0.02);
        assert_eq!(c.law.damping.k_max, Damping::default().k_max);
    }

    /// The tool offset is the robot description's: the config may not set it.
    #[test]
    fn the_tool_offset_is_refused() {
        let e =
            Config::from_toml("[law.tool]\ntranslation = [0.0, 0.0, 0.1]", "x.toml").unwrap_err();
        assert!(e.to_string().contains("law.tool"), "{e}");
    }
}
