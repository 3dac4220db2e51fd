//! The `--config` TOML of llc-finger: `[law]`, the control crate's own
//! [`FingerLlcConfig`] (gain of (4.58), gain of its null-space joint-limit task, damping of
//! the regularized pseudoinverse (4.43)-(4.52)), and `[safety]`, the thresholds of the
//! process (freshness bounds, start-up grace, joint range margin). Every field is optional;
//! the defaults are [`FingerLlcConfig::default`] and those of docs/DESIGN.md's safety
//! contract, and `config/default.toml` spells them all out.

use std::path::Path;

use handarm_control::llc::FingerLlcConfig;
use handarm_runtime::llc::{ConfigError, Freshness, load_config};
use serde::Deserialize;

/// llc-finger configuration (the same for every finger).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The finger law.
    pub law: FingerLlcConfig,
    /// Freshness bounds and validation thresholds.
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

impl From<&Safety> for Freshness {
    fn from(s: &Safety) -> Self {
        let ms = |v: u64| v * 1_000_000;
        Self {
            joint_state_max_age_ns: ms(s.joint_state_max_age_ms),
            goal_max_age_ns: ms(s.tip_ref_max_age_ms),
            startup_grace_ns: ms(s.startup_grace_ms),
        }
    }
}

impl Config {
    /// Parses and checks a config text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| ConfigError::parse(origin, e))?;
        let zero = [
            (
                "safety.joint_state_max_age_ms",
                c.safety.joint_state_max_age_ms,
            ),
            ("safety.tip_ref_max_age_ms", c.safety.tip_ref_max_age_ms),
        ];
        match zero.into_iter().find(|(_, v)| *v == 0) {
            Some((field, _)) => Err(ConfigError::Value {
                origin: origin.to_owned(),
                field,
                value: "0".to_owned(),
                reason: "must be > 0",
            }),
            None => Ok(c),
        }
    }

    /// Reads `path`, or the defaults when `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        load_config(path, Self::from_toml)
    }

    /// The finger law's configuration.
    pub fn law(&self) -> FingerLlcConfig {
        self.law
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every file in `config/` parses and passes the checks; `default.toml` is the defaults.
    #[test]
    fn every_shipped_config_parses() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        assert!(
            !files.is_empty(),
            "no config file shipped in {}",
            dir.display()
        );
        for p in &files {
            let c = Config::load(Some(p)).unwrap_or_else(|e| panic!("{}: {e:?}", p.display()));
            let default = p.file_name().is_some_and(|f| f == "default.toml");
            assert!(
                !default || c == Config::default(),
                "default.toml must spell out the defaults"
            );
        }
    }

    #[test]
    fn defaults_are_the_control_crates() {
        assert_eq!(Config::default().law(), FingerLlcConfig::default());
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused() {
        let e = Config::from_toml("[law]\nlimit_gian = 3.0", "x.toml").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e:?}");
        let e = Config::from_toml("[law.damping]\nfoo = 1", "x.toml").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e:?}");
        let e = Config::from_toml("[safety]\ntip_ref_max_age_ms = 0", "x.toml").unwrap_err();
        assert!(e.to_string().contains("safety.tip_ref_max_age_ms"), "{e}");
        let c = Config::from_toml(
            "[law]\nlimit_gain = 0.0\n[safety]\nstartup_grace_ms = 5",
            "x",
        )
        .unwrap();
        assert_eq!(c.law.limit_gain, 0.0);
        assert_eq!(c.safety.startup_grace_ms, 5);
        assert_eq!(c.law.gamma, FingerLlcConfig::default().gamma);
    }
}
