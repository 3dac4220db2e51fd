//! The `--config` TOML of llc-arm: `[law]`, the control crate's own
//! [`ArmLlcConfig`] (gain of (4.54), damping of the regularized pseudoinverse (4.43)-(4.52),
//! rotation threshold (2.58)), and `[safety]`, the thresholds of the process (freshness
//! bounds, start-up grace, joint range margin). Every field is optional; the defaults are
//! [`ArmLlcConfig::default`] and those of docs/DESIGN.md's safety contract, and
//! `config/default.toml` spells them all out. The palm offset tT_p (4.55) comes from the
//! robot description: `law.tool` is refused. The `[safety]` table and reading the file with
//! the checks every LLC makes (a freshness bound must be > 0) are the runtime's
//! ([`handarm_runtime::llc_config!`], [`LlcConfig`](handarm_runtime::llc::LlcConfig)); this
//! file is the schema (the goal's field name, the defaults and their reasons) and the check
//! of `law.tool`.

use handarm_control::llc::{ArmLlcConfig, ToolOffset};
use handarm_runtime::RuntimeError;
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

handarm_runtime::llc_config! {
    config Config, check Config::check_tool;
    /// Safety thresholds of llc-arm (docs/DESIGN.md, "Safety contract").
    pub struct Safety {
        /// freshness bound of `arm/joint_state`, ms of the run's clock (default 10: 10 periods
        /// of plant-sim's 1 kHz, the 10 ms floor of the contract).
        joint_state_max_age_ms = 10,
        /// freshness bound of `arm/palm_goal`, ms (default 50: 5 periods of mlc-master's 100 Hz).
        goal palm_goal_max_age_ms = 50,
        /// a measured joint angle more than this beyond its URDF limit is out of range (a
        /// sensor fault), milliradians (default 100).
        joint_range_margin_mrad = 100,
    }
}

impl Config {
    /// The binary's own [`LlcConfig::check`](handarm_runtime::llc::LlcConfig::check):
    /// `law.tool` must be left out, the tool offset is the robot description's.
    fn check_tool(&self, origin: &str) -> Result<(), RuntimeError> {
        if self.law.tool == ToolOffset::default() {
            return Ok(());
        }
        Err(RuntimeError::ConfigValue {
            origin: origin.to_owned(),
            field: "law.tool",
            value: format!("{:?}", self.law.tool),
            reason: "is the robot description's tool frame",
        })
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
    use handarm_runtime::llc::LlcConfig;
    use std::path::Path;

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
        let e = Config::parse("gama = 3.0", "x.toml").unwrap_err();
        assert!(matches!(e, RuntimeError::ConfigParse { .. }), "{e:?}");
        let e = Config::parse("[safety]\nfoo = 1", "x.toml").unwrap_err();
        assert!(matches!(e, RuntimeError::ConfigParse { .. }), "{e:?}");
        let e = Config::parse("[safety]\njoint_state_max_age_ms = 0", "x.toml").unwrap_err();
        assert!(
            e.to_string().contains("safety.joint_state_max_age_ms"),
            "{e}"
        );
        let c = Config::parse("[law]\ngamma = 2.5\n[law.damping]\ns_max = 0.02", "x.toml").unwrap();
        assert_eq!(c.law.gamma, 2.5);
        assert_eq!(c.law.damping.s_max, 0.02);
        assert_eq!(c.law.damping.k_max, Damping::default().k_max);
    }

    /// The goal's bound is `safety.palm_goal_max_age_ms`: a zero is refused naming it, a
    /// value is the shell's goal freshness; the finger's name for it is an unknown field.
    #[test]
    fn the_goal_bound_is_palm_goal_max_age_ms() {
        let e = Config::parse("[safety]\npalm_goal_max_age_ms = 0", "x.toml").unwrap_err();
        assert!(e.to_string().contains("safety.palm_goal_max_age_ms"), "{e}");
        let c = Config::parse("[safety]\npalm_goal_max_age_ms = 70", "x.toml").unwrap();
        assert_eq!(c.freshness().goal_max_age_ns, 70_000_000);
        let e = Config::parse("[safety]\ntip_ref_max_age_ms = 70", "x.toml").unwrap_err();
        let source = std::error::Error::source(&e).expect("the decoder's error");
        assert!(
            source
                .to_string()
                .contains("unknown field `tip_ref_max_age_ms`"),
            "{source}"
        );
    }

    /// The tool offset is the robot description's: the config may not set it.
    #[test]
    fn the_tool_offset_is_refused() {
        let e = Config::parse("[law.tool]\ntranslation = [0.0, 0.0, 0.1]", "x.toml").unwrap_err();
        assert!(e.to_string().contains("law.tool"), "{e}");
    }
}
