//! The `--config` TOML of llc-arm: gains of the arm law (4.54), damping of the regularized
//! pseudoinverse (4.43)-(4.52), and the safety thresholds (freshness bounds, start-up
//! grace, joint range margin). Every field is optional; the defaults are those of
//! [`ArmLlcConfig::default`] and of docs/DESIGN.md's safety contract, and `config/default.toml`
//! spells them all out.

use std::path::Path;

use handarm_control::llc::{ArmLlcConfig, ToolOffset};
use handarm_control::pinv::Damping;
use nalgebra::Isometry3;
use serde::Deserialize;

use crate::LlcArmError;

/// llc-arm configuration.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// gamma_A,llc of (4.54), 1/s (default 5.0).
    pub gamma: f64,
    /// threshold eps on |sin theta| of the rotation error (2.58) (default 1e-6).
    pub rotation_eps: f64,
    /// damping of the regularized pseudoinverse (4.49), Fig. 4.8 (default k_max = 1e-4,
    /// k_min = 1e-12, s_max = 0.01).
    pub damping: Damping,
    /// freshness bounds and validation thresholds.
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

impl Default for Config {
    fn default() -> Self {
        let law = ArmLlcConfig::default();
        Self {
            gamma: law.gamma,
            rotation_eps: law.rotation_eps,
            damping: law.damping,
            safety: Safety::default(),
        }
    }
}

impl Config {
    /// Parses and checks a config text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, LlcArmError> {
        let c: Config = toml::from_str(text).map_err(|source| LlcArmError::ConfigParse {
            origin: origin.to_owned(),
            source,
        })?;
        c.check(origin)?;
        Ok(c)
    }

    /// Reads `path`, or the defaults when `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, LlcArmError> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path).map_err(|source| LlcArmError::ConfigRead {
            file: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    fn check(&self, origin: &str) -> Result<(), LlcArmError> {
        let bad = |field: &'static str, value: u64, reason: &'static str| {
            Err(LlcArmError::ConfigValue {
                origin: origin.to_owned(),
                field,
                value: value.to_string(),
                reason,
            })
        };
        let s = &self.safety;
        if s.joint_state_max_age_ms == 0 {
            return bad("safety.joint_state_max_age_ms", 0, "must be > 0");
        }
        if s.palm_goal_max_age_ms == 0 {
            return bad("safety.palm_goal_max_age_ms", 0, "must be > 0");
        }
        Ok(())
    }

    /// The arm law's configuration, with the palm-on-flange offset tT_p of (4.55) taken from
    /// the robot description.
    pub fn law(&self, tool: &Isometry3<f64>) -> ArmLlcConfig {
        let t = tool.translation.vector;
        let q = tool.rotation.quaternion().coords; // [x, y, z, w]
        ArmLlcConfig {
            gamma: self.gamma,
            damping: self.damping,
            rotation_eps: self.rotation_eps,
            tool: ToolOffset {
                translation: [t.x, t.y, t.z],
                rotation: [q.x, q.y, q.z, q.w],
            },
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
        let law = Config::default().law(&Isometry3::identity());
        assert_eq!(law, ArmLlcConfig::default());
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused() {
        let e = Config::from_toml("gama = 3.0", "x.toml").unwrap_err();
        assert!(matches!(e, LlcArmError::ConfigParse { .. }), "{e:?}");
        let e = Config::from_toml("[safety]\nfoo = 1", "x.toml").unwrap_err();
        assert!(matches!(e, LlcArmError::ConfigParse { .. }), "{e:?}");
        let e = Config::from_toml("[safety]\njoint_state_max_age_ms = 0", "x.toml").unwrap_err();
        assert!(
            e.to_string().contains("safety.joint_state_max_age_ms"),
            "{e}"
        );
        let c = Config::from_toml("gamma = 2.5\n[damping]\ns_max = 0.02", "x.toml").unwrap();
        assert_eq!(c.gamma, 2.5);
        assert_eq!(c.damping.s_max, 0.02);
        assert_eq!(c.damping.k_max, Damping::default().k_max);
    }
}
