//! The `--config` TOML of llc-finger: `[law]`, the control crate's own
//! [`FingerLlcConfig`] (gain of (4.58), gain of its null-space joint-limit task, damping of
//! the regularized pseudoinverse (4.43)-(4.52)), and `[safety]`, the thresholds of the
//! process (freshness bounds, start-up grace, joint range margin). Every field is optional;
//! the defaults are [`FingerLlcConfig::default`] and those of docs/DESIGN.md's safety
//! contract, and `config/default.toml` spells them all out. The `[safety]` table and
//! reading the file with its checks (a freshness bound must be > 0) are the runtime's
//! ([`handarm_runtime::llc_config!`], [`LlcConfig`](handarm_runtime::llc::LlcConfig)); this
//! file is the schema: the goal's field name, the defaults and their reasons.

use handarm_control::force::ForceLoopConfig;
use handarm_control::llc::FingerLlcConfig;
use serde::Deserialize;

/// llc-finger configuration (the same for every finger).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The finger law.
    pub law: FingerLlcConfig,
    /// The grasp-force loop: gain, limits, filter and tare time constants.
    pub force: ForceLoopConfig,
    /// Freshness bounds and validation thresholds.
    pub safety: Safety,
}

handarm_runtime::llc_config! {
    config Config;
    /// Safety thresholds of llc-finger (docs/DESIGN.md, "Safety contract").
    pub struct Safety {
        /// freshness bound of `finger/<i>/joint_state`, ms of the run's clock (default 10:
        /// 10 periods of vllc-finger's 1 kHz, the 10 ms floor of the contract).
        joint_state_max_age_ms = 10,
        /// freshness bound of `finger/<i>/tip_ref`, ms (default 50: 5 periods of mlc-master's
        /// 100 Hz).
        goal tip_ref_max_age_ms = 50,
        /// a measured joint angle more than this beyond its URDF limit is out of range (a
        /// sensor fault), milliradians (default 200: the finger joints are soft-stopped by
        /// tendons, so contact loads can push them a little past their nominal limits).
        joint_range_margin_mrad = 200,
    }
}

impl Config {
    /// The finger law's configuration.
    pub fn law(&self) -> FingerLlcConfig {
        self.law
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handarm_runtime::RuntimeError;
    use handarm_runtime::llc::LlcConfig;
    use std::path::Path;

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
        let e = Config::parse("[law]\nlimit_gian = 3.0", "x.toml").unwrap_err();
        assert!(matches!(e, RuntimeError::ConfigParse { .. }), "{e:?}");
        let e = Config::parse("[law.damping]\nfoo = 1", "x.toml").unwrap_err();
        assert!(matches!(e, RuntimeError::ConfigParse { .. }), "{e:?}");
        let e = Config::parse("[safety]\ntip_ref_max_age_ms = 0", "x.toml").unwrap_err();
        assert!(e.to_string().contains("safety.tip_ref_max_age_ms"), "{e}");
        let c = Config::parse(
            "[law]\nlimit_gain = 0.0\n[safety]\nstartup_grace_ms = 5",
            "x",
        )
        .unwrap();
        assert_eq!(c.law.limit_gain, 0.0);
        assert_eq!(c.safety.startup_grace_ms, 5);
        assert_eq!(c.law.gamma, FingerLlcConfig::default().gamma);
    }

    /// The finger's `[safety]` table: the goal's bound is `tip_ref_max_age_ms` (the arm's
    /// `palm_goal_max_age_ms` is an unknown field, refused by name) and the joint range
    /// margin defaults to the finger's 200 mrad.
    #[test]
    fn the_safety_table_is_the_fingers_own() {
        let c = Config::parse("[safety]\ntip_ref_max_age_ms = 80", "x.toml").unwrap();
        assert_eq!(c.freshness().goal_max_age_ns, 80_000_000);
        assert_eq!(c.safety.joint_range_margin_mrad, 200);
        let e = Config::parse("[safety]\npalm_goal_max_age_ms = 80", "x.toml").unwrap_err();
        let source = std::error::Error::source(&e).expect("the decoder's error");
        assert!(
            source
                .to_string()
                .contains("unknown field `palm_goal_max_age_ms`"),
            "{source}"
        );
    }
}
