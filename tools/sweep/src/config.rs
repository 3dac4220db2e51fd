//! Sweep files: the schema (see the crate docs for an example) and its checks.
//!
//! [`Sweep::load`] reads the file (`deny_unknown_fields`), checks every field and returns
//! the matrices with their axes, fixed settings and expectation rules. Whether a target
//! fits the file it names is checked later, against the files themselves
//! ([`crate::prepare`]); everything here is checked from the sweep file alone.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::SweepError;
use crate::axes::{axis_of, check_overlaps, settings_of};
use crate::expect::Rule;
use crate::rules::parse_expect;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    launch: PathBuf,
    #[serde(default)]
    clock: Option<String>,
    #[serde(default)]
    expect: Option<toml::Value>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    axis: Vec<RawAxis>,
    #[serde(default)]
    matrix: Vec<RawMatrix>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMatrix {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    expect: Option<toml::Value>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    axis: Vec<RawAxis>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawAxis {
    pub(crate) name: String,
    #[serde(default)]
    pub(crate) values: Option<Vec<toml::Value>>,
    #[serde(default)]
    pub(crate) set: Option<Vec<String>>,
    #[serde(default)]
    pub(crate) cases: Option<Vec<RawCase>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCase {
    pub(crate) label: String,
    #[serde(default)]
    pub(crate) set: toml::Table,
    #[serde(default)]
    pub(crate) unset: Vec<String>,
}

/// One value written to one target: `<file name>.<toml path>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    /// the dotted target, e.g. `scene.object.size.0`
    pub target: String,
    /// the value written
    pub value: toml::Value,
    /// where it comes from, for errors: `axis "mu"`, `matrix "shapes" set`
    pub from: String,
}

/// The value an axis takes in a run.
#[derive(Debug, Clone, PartialEq)]
pub enum AxisValue {
    /// a value of a `values` axis
    Value(toml::Value),
    /// the label of a case
    Case(String),
}

impl AxisValue {
    /// The value as a number, if it is one.
    pub fn number(&self) -> Option<f64> {
        match self {
            AxisValue::Value(toml::Value::Integer(i)) => Some(*i as f64),
            AxisValue::Value(toml::Value::Float(f)) => Some(*f),
            _ => None,
        }
    }

    /// Whether the value is `want` (numbers compared as numbers, a case by its label).
    pub fn equals(&self, want: &toml::Value) -> bool {
        match self {
            AxisValue::Case(label) => want.as_str() == Some(label),
            AxisValue::Value(v) => same_value(v, want),
        }
    }

    /// The value as a person reads it: `0.3`, `cylinder`, `[0.04, 0.05, 0.06]`.
    pub fn display(&self) -> String {
        match self {
            AxisValue::Case(label) => label.clone(),
            AxisValue::Value(v) => display_value(v),
        }
    }

    /// The value in JSON.
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            AxisValue::Case(label) => serde_json::Value::String(label.clone()),
            AxisValue::Value(v) => serde_json::to_value(v).unwrap_or(serde_json::Value::Null),
        }
    }
}

/// Whether two TOML values are equal, integers and floats compared as numbers.
pub fn same_value(a: &toml::Value, b: &toml::Value) -> bool {
    use toml::Value::{Array, Float, Integer};
    match (a, b) {
        (Integer(x), Float(y)) | (Float(y), Integer(x)) => *x as f64 == *y,
        (Array(x), Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_value(p, q))
        }
        _ => a == b,
    }
}

/// A value as a person reads it (strings without quotes).
pub fn display_value(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(f) => format!("{f}"),
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(display_value).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

/// One point of an axis: its value and what it writes.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// the value (for rules, the CSV and the map)
    pub value: AxisValue,
    /// what the point writes
    pub sets: Vec<Setting>,
    /// the keys the point removes (a case's `unset`: a box's `size` for a cylinder)
    pub unset: Vec<String>,
}

/// An axis of a matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// the name (a CSV column, a `where` key)
    pub name: String,
    /// the points, in file order
    pub points: Vec<Point>,
}

impl Axis {
    /// Whether every point is a number (so `min`/`max` apply).
    pub fn numeric(&self) -> bool {
        self.points.iter().all(|p| p.value.number().is_some())
    }
}

/// A matrix: the cartesian product of its axes, each run with the fixed settings too.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    /// the name (file names of its map)
    pub name: String,
    /// settings of every run of the matrix (the sweep's, then the matrix's own)
    pub fixed: Vec<Setting>,
    /// the axes; the first is the map's x, the second its y
    pub axes: Vec<Axis>,
    /// the expectation rules: the sweep's, then the matrix's own
    pub rules: Vec<Rule>,
}

/// How a sweep's runs execute: the base launch file's processes, in simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RunClock {
    /// every node in one process (`clock = "fused"`, the default): the results of the
    /// 11-process lockstep, byte for byte, at the compute's speed
    #[default]
    Fused,
    /// one process per node (`clock = "lockstep"`)
    Lockstep,
    /// as the base launch file says
    Launch,
}

impl RunClock {
    /// Every mode, as the sweep file and `--clock` write it.
    pub const NAMES: [&'static str; 3] = ["fused", "lockstep", "launch"];

    /// The mode called `name`.
    pub fn from_name(name: &str) -> Option<RunClock> {
        match name {
            "fused" => Some(RunClock::Fused),
            "lockstep" => Some(RunClock::Lockstep),
            "launch" => Some(RunClock::Launch),
            _ => None,
        }
    }

    /// The launch file's `[run] clock` the runs get (`None`: the base file's).
    pub fn launch_clock(self) -> Option<&'static str> {
        match self {
            RunClock::Fused => Some("fused"),
            RunClock::Lockstep => Some("lockstep"),
            RunClock::Launch => None,
        }
    }
}

/// A checked sweep file.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// the sweep file
    pub path: PathBuf,
    /// how the runs execute (`clock`, or `handarm-sweep --clock`)
    pub clock: RunClock,
    /// its file stem
    pub stem: String,
    /// the base launch file (relative paths resolved against the sweep file's folder)
    pub launch: PathBuf,
    /// the file as parsed (for `sweep.json`)
    pub doc: toml::Table,
    /// the matrices, in file order
    pub matrices: Vec<Matrix>,
}

/// Builds the [`SweepError::Invalid`] for the sweep file at `path`.
pub(crate) fn invalid(
    path: &Path,
    field: impl Into<String>,
    value: impl Into<String>,
    allowed: impl Into<String>,
) -> SweepError {
    SweepError::Invalid {
        path: path.to_owned(),
        field: field.into(),
        value: value.into(),
        allowed: allowed.into(),
    }
}

/// Whether `name` is usable as an axis or matrix name.
pub(crate) fn is_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

pub(crate) const NAME_RULE: &str = "a name is 1 or more ASCII letters, digits, '_' or '-'";

impl Sweep {
    /// Reads and checks a sweep file.
    pub fn load(path: &Path) -> Result<Sweep, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|source| SweepError::Read {
            what: "sweep file",
            path: path.to_owned(),
            source,
        })?;
        Sweep::parse(path, &text)
    }

    /// Checks the text of a sweep file that lives at `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Sweep, SweepError> {
        let parse_err = |message: String| SweepError::Parse {
            what: "sweep file",
            path: path.to_owned(),
            message,
        };
        let doc: toml::Table = toml::from_str(text).map_err(|e| parse_err(e.to_string()))?;
        let raw: RawSweep = toml::from_str(text).map_err(|e| parse_err(e.to_string()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        if raw.launch.as_os_str().is_empty() {
            return Err(invalid(
                path,
                "launch",
                "\"\"",
                "the base launch file, relative to the sweep file",
            ));
        }
        let launch = dir.join(&raw.launch);
        let clock = match &raw.clock {
            None => RunClock::default(),
            Some(c) => RunClock::from_name(c).ok_or_else(|| {
                invalid(
                    path,
                    "clock",
                    format!("{c:?}"),
                    "\"fused\" (every node in one process, the default), \"lockstep\" (one \
                     process per node) or \"launch\" (as the base launch file says)",
                )
            })?,
        };
        let stem = path
            .file_stem()
            .map_or_else(|| "sweep".to_owned(), |s| s.to_string_lossy().into_owned());
        let top_fixed = settings_of(path, "set", &raw.set, "sweep set")?;
        // (field prefix, the matrix with its name filled in)
        let mut raws: Vec<(String, RawMatrix)> = Vec::new();
        match (raw.axis.is_empty(), raw.matrix.is_empty()) {
            (false, false) => {
                return Err(invalid(
                    path,
                    "axis",
                    format!("{} top-level tables", raw.axis.len()),
                    "give either top-level [[axis]] tables (one matrix) or [[matrix]] tables with their own [[matrix.axis]], not both",
                ));
            }
            (true, true) => {
                return Err(invalid(
                    path,
                    "axis",
                    "none",
                    "a sweep needs at least one [[axis]] (or [[matrix]] with [[matrix.axis]])",
                ));
            }
            (false, true) => raws.push((
                String::new(),
                RawMatrix {
                    name: Some("main".into()),
                    expect: None,
                    set: toml::Table::new(),
                    axis: raw.axis,
                },
            )),
            (true, false) => {
                for (i, mut m) in raw.matrix.into_iter().enumerate() {
                    m.name.get_or_insert_with(|| format!("matrix{}", i + 1));
                    raws.push((format!("matrix[{i}]."), m));
                }
            }
        }
        let mut matrices = Vec::new();
        let mut names: Vec<String> = Vec::new();
        for (
            at,
            RawMatrix {
                name,
                set,
                axis: axes,
                ..
            },
        ) in &raws
        {
            let name = name.clone().unwrap_or_default();
            let name = &name;
            if !is_name(name) {
                return Err(invalid(
                    path,
                    format!("{at}name"),
                    format!("{name:?}"),
                    NAME_RULE,
                ));
            }
            if names.contains(name) {
                return Err(invalid(
                    path,
                    format!("{at}name"),
                    format!("{name:?}"),
                    "matrix names must be unique",
                ));
            }
            names.push(name.clone());
            if axes.is_empty() {
                return Err(invalid(
                    path,
                    format!("{at}axis"),
                    "none",
                    "a matrix needs at least one [[matrix.axis]]",
                ));
            }
            let own = settings_of(
                path,
                &format!("{at}set"),
                set,
                &format!("matrix {name:?} set"),
            )?;
            let mut fixed: Vec<Setting> = top_fixed
                .iter()
                .filter(|t| !own.iter().any(|o| o.target == t.target))
                .cloned()
                .collect();
            fixed.extend(own);
            let mut checked: Vec<Axis> = Vec::new();
            for (k, a) in axes.iter().enumerate() {
                let axis = axis_of(path, &format!("{at}axis[{k}]"), a)?;
                if checked.iter().any(|c| c.name == axis.name) {
                    return Err(invalid(
                        path,
                        format!("{at}axis[{k}].name"),
                        format!("{:?}", axis.name),
                        "axis names must be unique within a matrix",
                    ));
                }
                checked.push(axis);
            }
            check_overlaps(path, name, &fixed, &checked)?;
            matrices.push(Matrix {
                name: name.clone(),
                fixed,
                axes: checked,
                rules: Vec::new(),
            });
        }
        // the sweep's own rules apply to every matrix; a matrix's after them
        let top_rules = match &raw.expect {
            Some(v) => parse_expect(path, "expect", v, &matrices.iter().collect::<Vec<_>>())?,
            None => Vec::new(),
        };
        for (m, (at, RawMatrix { expect, .. })) in matrices.iter_mut().zip(&raws) {
            let mut rules = top_rules.clone();
            if let Some(v) = expect {
                rules.extend(parse_expect(path, &format!("{at}expect"), v, &[&*m])?);
            }
            m.rules = rules;
        }
        Ok(Sweep {
            path: path.to_owned(),
            clock,
            stem,
            launch,
            doc,
            matrices,
        })
    }
}
