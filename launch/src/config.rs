//! Launch files: which processes make up a run, with which rates, clock mode and files.
//!
//! A launch file is TOML (`deny_unknown_fields` everywhere, so a typo is an error, not a
//! silently ignored key). Paths inside it are relative to the launch file's own folder.
//!
//! ```toml
//! [run]
//! clock = "lockstep"              # or "realtime"
//! robot_urdf = "../robots/handarm.urdf"
//! scene = "../scenes/thesis.toml"
//!
//! [[process]]
//! name = "plant-sim"
//! bin = "plant-sim"
//! rate_hz = 1000.0
//! args = ["--scene", "{scene}"]
//! ```

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::LaunchError;

/// Clock mode of a whole run (docs/DESIGN.md "Two clock modes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// Every process loops on absolute CLOCK_MONOTONIC deadlines at its own rate.
    Realtime,
    /// plant-sim is the clock master; simulated time, deterministic.
    Lockstep,
}

impl ClockMode {
    /// The value passed to every child as `--clock`.
    pub fn as_arg(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// The `[run]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// clock mode of every process
    pub clock: ClockMode,
    /// iceoryx2 service domain; the command line's `--domain` overrides it
    #[serde(default = "default_domain")]
    pub domain: String,
    /// named files (robot description, scene, task, ...), usable in args as `{name}`;
    /// relative to the launch file's folder, and each must exist
    #[serde(default)]
    pub files: BTreeMap<String, PathBuf>,
    /// wall-clock limit of the whole run, s; past it the run is stopped and fails
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// how long a child may take to exit after SIGTERM before it gets SIGKILL, s
    #[serde(default = "default_grace")]
    pub stop_grace_s: f64,
    /// record the run into `<run_dir>/run.mcap` (default true; `--no-record` overrides;
    /// see [`crate::recording`])
    #[serde(default = "yes")]
    pub record: bool,
}

fn default_domain() -> String {
    "handarm".to_owned()
}
fn default_timeout() -> f64 {
    1800.0
}
fn default_grace() -> f64 {
    3.0
}

/// One `[[process]]` entry: a child the launcher starts.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// unique name, used as the log prefix and the log file's name
    pub name: String,
    /// executable: a bare name is looked up in the binary folder, a path is taken as is
    pub bin: String,
    /// loop rate, Hz, passed as `--rate`
    pub rate_hz: f64,
    /// further arguments; `{file}` placeholders are replaced by the `[run.files]` paths,
    /// `{domain}` by the domain, `{run_dir}` by this run's folder
    #[serde(default)]
    pub args: Vec<String>,
    /// the run ends (successfully) when this process exits with status 0
    #[serde(default)]
    pub ends_run: bool,
    /// pass the common arguments `--domain --clock --rate` (default true)
    #[serde(default = "yes")]
    pub common_args: bool,
    /// a file (placeholders allowed) the child creates when it is ready: the launcher waits
    /// for it before starting the next process (default none: start the next at once)
    #[serde(default)]
    pub ready_file: Option<String>,
}

fn yes() -> bool {
    true
}

/// A parsed and checked launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// run-wide settings
    pub run: RunSection,
    /// the children, in start order (stopped in reverse order)
    #[serde(rename = "process")]
    pub processes: Vec<ProcessSpec>,
}

impl LaunchFile {
    /// Reads, parses and validates a launch file. Relative paths of `[run.files]` are made
    /// absolute against the launch file's folder.
    pub fn load(path: &Path) -> Result<LaunchFile, LaunchError> {
        let text = std::fs::read_to_string(path).map_err(|source| LaunchError::Read {
            path: path.to_owned(),
            source,
        })?;
        let mut file: LaunchFile = toml::from_str(&text).map_err(|e| LaunchError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        for p in file.run.files.values_mut() {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        file.validate(path)?;
        Ok(file)
    }

    fn validate(&self, path: &Path) -> Result<(), LaunchError> {
        let bad = |what: String| LaunchError::Invalid {
            path: path.to_owned(),
            what,
        };
        if self.processes.is_empty() {
            return Err(bad("no [[process]] entries".into()));
        }
        if !(self.run.timeout_s.is_finite() && self.run.timeout_s > 0.0) {
            return Err(bad(format!(
                "run.timeout_s = {} must be a positive number",
                self.run.timeout_s
            )));
        }
        if !(self.run.stop_grace_s.is_finite() && self.run.stop_grace_s >= 0.0) {
            return Err(bad(format!(
                "run.stop_grace_s = {} must be >= 0",
                self.run.stop_grace_s
            )));
        }
        if self.run.domain.is_empty() || !self.run.domain.chars().all(valid_domain_char) {
            return Err(bad(format!(
                "run.domain {:?} must be non-empty ASCII letters, digits, '-' or '_'",
                self.run.domain
            )));
        }
        for (name, p) in &self.run.files {
            if !p.exists() {
                return Err(bad(format!(
                    "run.files.{name} = {} does not exist",
                    p.display()
                )));
            }
        }
        let mut names = HashSet::new();
        for (i, p) in self.processes.iter().enumerate() {
            let at = format!("process[{i}] ({:?})", p.name);
            if p.name.is_empty() || !p.name.chars().all(valid_domain_char) {
                return Err(bad(format!(
                    "{at}: name must be non-empty ASCII letters, digits, '-' or '_'"
                )));
            }
            if !names.insert(p.name.as_str()) {
                return Err(bad(format!("{at}: duplicate process name")));
            }
            if !(p.rate_hz.is_finite() && p.rate_hz > 0.0) {
                return Err(bad(format!(
                    "{at}: rate_hz = {} must be a positive number",
                    p.rate_hz
                )));
            }
            for a in p.args.iter().chain(&p.ready_file) {
                for key in placeholders(a) {
                    if !matches!(key, "domain" | "run_dir") && !self.run.files.contains_key(key) {
                        return Err(bad(format!(
                            "{at}: argument {a:?} names {{{key}}}, which is not in [run.files]"
                        )));
                    }
                }
            }
        }
        if !self.processes.iter().any(|p| p.ends_run) {
            return Err(bad(
                "no process has ends_run = true: nothing would end the run".into(),
            ));
        }
        Ok(())
    }

    /// The arguments of process `spec` with every placeholder replaced.
    pub fn expand_args(&self, spec: &ProcessSpec, domain: &str, run_dir: &Path) -> Vec<String> {
        spec.args
            .iter()
            .map(|a| self.expand(a, domain, run_dir))
            .collect()
    }

    /// One string with every placeholder replaced (unknown ones are left as they are).
    pub fn expand(&self, a: &str, domain: &str, run_dir: &Path) -> String {
        let mut out = a.to_owned();
        for key in placeholders(a) {
            let value = match key {
                "domain" => domain.to_owned(),
                "run_dir" => run_dir.display().to_string(),
                k => match self.run.files.get(k) {
                    Some(p) => p.display().to_string(),
                    None => continue,
                },
            };
            out = out.replace(&format!("{{{key}}}"), &value);
        }
        out
    }
}

/// ASCII letters, digits, '-' and '_': safe in service names, file names and log prefixes.
pub fn valid_domain_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '-' || c == '_'
}

/// The `{key}` placeholders in an argument.
fn placeholders(arg: &str) -> impl Iterator<Item = &str> {
    arg.split('{')
        .skip(1)
        .filter_map(|rest| rest.split_once('}').map(|(k, _)| k))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("handarm-launch-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const GOOD: &str = r#"
[run]
clock = "lockstep"
files = { scene = "scene.toml" }

[[process]]
name = "a"
bin = "a"
rate_hz = 100.0
args = ["--scene", "{scene}", "--out={run_dir}/x"]
ends_run = true
"#;

    #[test]
    fn parses_and_expands_placeholders() {
        let d = tmp("good");
        write(&d, "scene.toml", "");
        let f = LaunchFile::load(&write(&d, "l.toml", GOOD)).unwrap();
        let args = f.expand_args(&f.processes[0], "dom", Path::new("/r"));
        assert_eq!(args[1], d.join("scene.toml").display().to_string());
        assert_eq!(args[2], "--out=/r/x");
        assert_eq!(f.run.domain, "handarm");
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn errors_name_the_problem() {
        let d = tmp("bad");
        write(&d, "scene.toml", "");
        let cases: [(&str, String); 6] = [
            ("unknown field", GOOD.replace("rate_hz", "rate_hzz")),
            ("does not exist", GOOD.replace("scene.toml", "nope.toml")),
            ("rate_hz = -1", GOOD.replace("100.0", "-1.0")),
            ("not in [run.files]", GOOD.replace("{scene}", "{robot}")),
            ("ends_run", GOOD.replace("ends_run = true", "")),
            ("expected", GOOD.replace("[run]", "[run")),
        ];
        for (want, text) in cases {
            let err = LaunchFile::load(&write(&d, "l.toml", &text)).unwrap_err();
            let msg = err.to_string();
            assert!(msg.contains(want), "{msg:?} should mention {want:?}");
            assert!(msg.contains("l.toml"), "{msg:?} should name the file");
        }
        std::fs::remove_dir_all(d).unwrap();
    }
}
