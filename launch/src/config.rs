//! Launch files: which processes make up a run, with which rates, clock mode and files.
//!
//! A launch file is TOML (`deny_unknown_fields` everywhere, so a typo is an error, not a
//! silently ignored key). Paths inside it are relative to the launch file's own folder.
//!
//! Every duration and rate has a finite range, checked at load (the error names the file,
//! the field, the value and the range):
//!
//! | field | range | why |
//! |---|---|---|
//! | `run.timeout_s` | [`TIMEOUT_S`] = 1 s to 1 day | a run that cannot end is not a run |
//! | `run.stop_grace_s` | [`STOP_GRACE_S`] = 1 s to 60 s | the recorder needs time to finish `run.mcap` and the last process to clean the domain after SIGTERM; SIGKILL earlier loses them |
//! | `rate_hz` | [`RATE_HZ`] = 1 Hz to 100 kHz | |
//! | lockstep tick rate (plant-sim's `--tick-rate`, default 10 kHz) | [`RATE_HZ`] | |
//!
//! A run split over two machines has two `[[host]]` sections (`name`, `address`) and a
//! `host` on every process; [`crate::hosts`] checks them and cuts out one host's part.
//!
//! In lockstep, every process that takes the common arguments must be given the clock
//! master's tick rate (`--tick-rate`, or none when the master has none), and its `rate_hz`
//! must divide that tick rate (a whole number of ticks per period); `--domain`, `--clock`
//! and `--rate` come from the launcher and must not be in such a process's `args`.
//!
//! ```toml
//! [run]
//! clock = "lockstep"              # or "fused", "realtime"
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

/// Allowed range of `run.timeout_s`, s.
pub const TIMEOUT_S: (f64, f64) = (1.0, 86_400.0);
/// Allowed range of `run.stop_grace_s`, s.
pub const STOP_GRACE_S: (f64, f64) = (1.0, 60.0);
/// Allowed range of a process's `rate_hz` and of the lockstep tick rate, Hz.
pub const RATE_HZ: (f64, f64) = (1.0, 100_000.0);
/// The lockstep tick rate when the master is given none (the runtime's `--tick-rate`
/// default), Hz.
pub const DEFAULT_TICK_RATE: f64 = 10_000.0;
/// The arguments the launcher itself gives a process with `common_args`.
const COMMON_FLAGS: [&str; 3] = ["--domain", "--clock", "--rate"];

/// Whether `v` is a finite number in `[lo, hi]`.
fn in_range(v: f64, (lo, hi): (f64, f64)) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

/// The value of `--flag V` or `--flag=V` in `args`, with the index of the value (or of the
/// `--flag=V` argument).
pub fn flag_value<'a>(args: &'a [String], flag: &str) -> Option<(usize, &'a str)> {
    let eq = format!("{flag}=");
    args.iter().enumerate().find_map(|(i, a)| {
        if a == flag {
            args.get(i + 1).map(|v| (i + 1, v.as_str()))
        } else {
            a.strip_prefix(&eq).map(|v| (i, v))
        }
    })
}

/// Whether `p` is its host's lockstep clock master: plant-sim, or on a host of a split run
/// without it, the bridge that relays the other host's ticks (given `--expect`).
pub fn is_master(p: &ProcessSpec) -> bool {
    let bin = Path::new(&p.bin).file_name();
    bin.is_some_and(|n| n == "plant-sim")
        || (bin.is_some_and(|n| n == crate::hosts::BRIDGE_BIN)
            && flag_value(&p.args, "--expect").is_some())
}

/// Clock mode of a whole run (docs/DESIGN.md "Two clock modes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// Every process loops on absolute CLOCK_MONOTONIC deadlines at its own rate.
    Realtime,
    /// plant-sim is the clock master; simulated time, deterministic.
    Lockstep,
    /// Lockstep with every node that can (plant-sim, the VLLCs, the LLCs, mlc-master) in one
    /// process, `sim-fused` (see [`crate::fused`]); each node still gets `--clock lockstep`.
    Fused,
}

impl ClockMode {
    /// The value passed to every child as `--clock`.
    pub fn as_arg(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep | ClockMode::Fused => "lockstep",
        }
    }

    /// The mode's name, as the launch file writes it (`summary.json`'s `clock`).
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
            ClockMode::Fused => "fused",
        }
    }

    /// Whether the run is in simulated time (plant-sim is the clock master).
    pub fn is_simulated(self) -> bool {
        self != ClockMode::Realtime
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
    /// serve the run live over Foxglove's WebSocket protocol at this HOST:PORT (default
    /// none; `--live` overrides; see [`crate::live`])
    #[serde(default)]
    pub live: Option<String>,
    /// the live view's send rate, Hz (default 30; `--live-rate` overrides)
    #[serde(default)]
    pub live_rate_hz: Option<f64>,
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
    /// the `[[host]]` this process runs on (required when the file has `[[host]]`
    /// sections, refused otherwise; see [`crate::hosts`])
    #[serde(default)]
    pub host: Option<String>,
}

/// One `[[host]]` entry: a machine that runs part of the process set (see [`crate::hosts`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostSpec {
    /// unique name, given to `handarm-launch FILE --host NAME` on that machine
    pub name: String,
    /// `tcp/ADDR:PORT`: where this host's bridge listens for the other host's (an address
    /// of one of this machine's interfaces)
    pub address: String,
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
    /// the machines of a run split across hosts, in order (none: one host)
    #[serde(rename = "host", default)]
    pub hosts: Vec<HostSpec>,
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
        for (field, v, range) in [
            ("run.timeout_s", self.run.timeout_s, TIMEOUT_S),
            ("run.stop_grace_s", self.run.stop_grace_s, STOP_GRACE_S),
        ] {
            if !in_range(v, range) {
                return Err(bad(format!(
                    "{field} = {v} is outside the allowed range [{}, {}] s",
                    range.0, range.1
                )));
            }
        }
        if let Some(v) = &self.run.live
            && let Err(e) = crate::live::check_listen(v)
        {
            return Err(bad(format!("run.live = {v:?} {e}")));
        }
        if let Some(r) = self.run.live_rate_hz
            && !in_range(r, crate::live::RATE_HZ)
        {
            return Err(bad(format!(
                "run.live_rate_hz = {r} is outside the allowed range [{}, {}] Hz",
                crate::live::RATE_HZ.0,
                crate::live::RATE_HZ.1
            )));
        }
        if let Err(e) = check_domain(&self.run.domain) {
            return Err(bad(format!("run.domain: {e}")));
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
        crate::hosts::check(self).map_err(bad)?;
        self.check_rates(path)
    }

    /// The rates of every process against the allowed range and, in lockstep, against the
    /// clock master's tick rate (see the module docs). Run again after the launcher edited
    /// the processes (`--arg`, the recorder).
    pub fn check_rates(&self, path: &Path) -> Result<(), LaunchError> {
        let bad = |what: String| LaunchError::Invalid {
            path: path.to_owned(),
            what,
        };
        let tick = |p: &ProcessSpec| -> Result<Option<f64>, LaunchError> {
            let given = p
                .args
                .iter()
                .filter(|a| *a == "--tick-rate" || a.starts_with("--tick-rate="))
                .count();
            if given > 1 {
                return Err(bad(format!(
                    "process {:?}: --tick-rate is given {given} times",
                    p.name
                )));
            }
            match flag_value(&p.args, "--tick-rate") {
                None => Ok(None),
                Some((_, v)) => v.parse::<f64>().map(Some).map_err(|_| {
                    bad(format!(
                        "process {:?}: --tick-rate {v:?} is not a number",
                        p.name
                    ))
                }),
            }
        };
        let master = self.processes.iter().find(|p| is_master(p));
        let master_tick = match master {
            Some(m) => tick(m)?,
            None => None,
        };
        let tick_rate = master_tick.unwrap_or(DEFAULT_TICK_RATE);
        for (i, p) in self.processes.iter().enumerate() {
            let at = format!("process[{i}] ({:?})", p.name);
            if !in_range(p.rate_hz, RATE_HZ) {
                return Err(bad(format!(
                    "{at}: rate_hz = {} is outside the allowed range [{}, {}] Hz",
                    p.rate_hz, RATE_HZ.0, RATE_HZ.1
                )));
            }
            if !p.common_args {
                continue;
            }
            for flag in COMMON_FLAGS {
                if flag_value(&p.args, flag).is_some() || p.args.iter().any(|a| a == flag) {
                    return Err(bad(format!(
                        "{at}: args give {flag}, which the launcher sets (from run.domain, run.clock and rate_hz)"
                    )));
                }
            }
            if !self.run.clock.is_simulated() {
                continue;
            }
            let own = tick(p)?;
            if master.is_some_and(|m| m.name == p.name) {
                if !in_range(tick_rate, RATE_HZ) {
                    return Err(bad(format!(
                        "{at}: --tick-rate {tick_rate} is outside the allowed range [{}, {}] Hz",
                        RATE_HZ.0, RATE_HZ.1
                    )));
                }
            } else if own.unwrap_or(DEFAULT_TICK_RATE) != tick_rate {
                return Err(bad(format!(
                    "{at}: --tick-rate {} Hz differs from the clock master's tick rate {tick_rate} Hz",
                    own.unwrap_or(DEFAULT_TICK_RATE)
                )));
            }
            let ratio = tick_rate / p.rate_hz;
            if (ratio - ratio.round()).abs() > 1e-9 * ratio || ratio.round() < 1.0 {
                return Err(bad(format!(
                    "{at}: rate_hz = {} does not divide the lockstep tick rate {tick_rate} Hz (a period must be a whole number of ticks)",
                    p.rate_hz
                )));
            }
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

/// Checks a domain as every process will: 1 to
/// [`ServiceNames::MAX_DOMAIN_LEN`](handarm_msgs::ServiceNames::MAX_DOMAIN_LEN) ASCII letters,
/// digits, '-' or '_'. The message says the limit and the value.
pub fn check_domain(domain: &str) -> Result<(), String> {
    handarm_msgs::ServiceNames::new(domain)
        .map(|_| ())
        .map_err(|e| format!("{e} (it has {})", domain.chars().count()))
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
            (
                "rate_hz = -1 is outside the allowed range [1, 100000] Hz",
                GOOD.replace("100.0", "-1.0"),
            ),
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

    #[test]
    fn durations_outside_their_range_are_refused_at_load() {
        let d = tmp("bounds");
        write(&d, "scene.toml", "");
        let with_run = |extra: &str| GOOD.replace("[run]\n", &format!("[run]\n{extra}\n"));
        let cases = [
            (
                "timeout_s = 1.8e19",
                "run.timeout_s = 18000000000000000000 is outside the allowed range [1, 86400] s",
            ),
            ("timeout_s = 0.5", "run.timeout_s = 0.5 is outside"),
            ("timeout_s = nan", "run.timeout_s = NaN is outside"),
            (
                "stop_grace_s = 1.8e19",
                "run.stop_grace_s = 18000000000000000000 is outside the allowed range [1, 60] s",
            ),
            (
                "stop_grace_s = 0",
                "run.stop_grace_s = 0 is outside the allowed range [1, 60] s",
            ),
            ("stop_grace_s = inf", "run.stop_grace_s = inf is outside"),
        ];
        for (line, want) in cases {
            let err = LaunchFile::load(&write(&d, "l.toml", &with_run(line))).unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.contains(want) && msg.contains("l.toml"),
                "{line}: {msg}"
            );
        }
        let ok = LaunchFile::load(&write(
            &d,
            "l.toml",
            &with_run("stop_grace_s = 1\ntimeout_s = 86400"),
        ))
        .unwrap();
        assert_eq!(ok.run.stop_grace_s, 1.0);
        std::fs::remove_dir_all(d).unwrap();
    }

    const LOCKSTEP: &str = r#"
[run]
clock = "lockstep"

[[process]]
name = "plant-sim"
bin = "plant-sim"
rate_hz = 1000.0
args = ["--tick-rate", "1000"]

[[process]]
name = "mlc-master"
bin = "mlc-master"
rate_hz = 100.0
args = ["--tick-rate", "1000"]
ends_run = true
"#;

    #[test]
    fn lockstep_rates_must_fit_the_masters_tick_rate() {
        let d = tmp("ticks");
        LaunchFile::load(&write(&d, "l.toml", LOCKSTEP)).unwrap();
        let master_tick = |t: &str| {
            let (a, b) = LOCKSTEP.split_once("\"1000\"").unwrap();
            format!("{a}\"{t}\"{b}")
        };
        let cases = [
            (
                LOCKSTEP.replacen("\"1000\"]\nends_run", "\"2000\"]\nends_run", 1),
                "process[1] (\"mlc-master\"): --tick-rate 2000 Hz differs from the clock master's tick rate 1000 Hz",
            ),
            (
                LOCKSTEP.replace("rate_hz = 100.0", "rate_hz = 300.0"),
                "rate_hz = 300 does not divide the lockstep tick rate 1000 Hz",
            ),
            (
                LOCKSTEP
                    .replace(", \"--tick-rate\", \"1000\"]\nends_run", "]\nends_run")
                    .replace(
                        "args = [\"--tick-rate\", \"1000\"]\nends_run",
                        "args = []\nends_run",
                    ),
                "--tick-rate 10000 Hz differs from the clock master's tick rate 1000 Hz",
            ),
            (
                master_tick("1e9"),
                "--tick-rate 1000000000 is outside the allowed range",
            ),
            (
                LOCKSTEP.replacen(
                    "args = [\"--tick-rate\", \"1000\"]\nends_run",
                    "args = [\"--tick-rate\", \"1000\", \"--rate\", \"50\"]\nends_run",
                    1,
                ),
                "args give --rate, which the launcher sets",
            ),
        ];
        for (text, want) in cases {
            let err = LaunchFile::load(&write(&d, "l.toml", &text)).unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.contains(want) && msg.contains("l.toml"),
                "{msg:?} should say {want:?}"
            );
        }
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn a_domain_too_long_names_the_limit_and_the_value() {
        let long = "d".repeat(handarm_msgs::ServiceNames::MAX_DOMAIN_LEN + 1);
        let msg = check_domain(&long).unwrap_err();
        assert!(
            msg.contains(&long)
                && msg.contains(&handarm_msgs::ServiceNames::MAX_DOMAIN_LEN.to_string())
                && msg.contains(&format!("it has {}", long.len())),
            "{msg}"
        );
        check_domain(&"d".repeat(handarm_msgs::ServiceNames::MAX_DOMAIN_LEN)).unwrap();
    }
}
