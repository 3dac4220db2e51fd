//! Expectations: what verdict each run should get, and whether it got it.
//!
//! A run expects `ok_or_refused` unless a rule says otherwise. Rules come from the sweep
//! file's top level, then from the run's matrix, in file order; the last rule whose `where`
//! matches the run's axis values wins. A rule without `where` matches every run, so
//! `expect = "ok"` is a rule too. A condition on an axis is `{ min = x }`, `{ max = x }`
//! (numbers, inclusive; both may be given) or `{ is = value }` (a value of the axis, or a
//! case label); a bare value is short for `{ is = value }`.

use serde::Serialize;

use crate::classify::Verdict;
use crate::config::AxisValue;

/// The verdict a run is expected to get.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// the task succeeds
    Ok,
    /// mlc-master refuses the task in its preflight (the hand cannot hold the object, or
    /// the arm cannot reach it)
    Refused,
    /// either of the two: never a failed run
    OkOrRefused,
    /// the task runs and fails
    Failed,
}

impl Expect {
    /// The words a sweep file may use, in the order shown in errors.
    pub const ALLOWED: &'static str = "\"ok\", \"refused\", \"ok_or_refused\", \"failed\"";

    /// Parses a sweep file's word.
    pub fn parse(s: &str) -> Option<Expect> {
        Some(match s {
            "ok" => Expect::Ok,
            "refused" => Expect::Refused,
            "ok_or_refused" => Expect::OkOrRefused,
            "failed" => Expect::Failed,
            _ => return None,
        })
    }

    /// The word.
    pub fn as_str(self) -> &'static str {
        match self {
            Expect::Ok => "ok",
            Expect::Refused => "refused",
            Expect::OkOrRefused => "ok_or_refused",
            Expect::Failed => "failed",
        }
    }

    /// Whether `verdict` is what this expects (an error never is).
    pub fn admits(self, verdict: Verdict) -> bool {
        matches!(
            (self, verdict),
            (Expect::Ok, Verdict::Ok)
                | (Expect::Refused, Verdict::Refused)
                | (Expect::OkOrRefused, Verdict::Ok | Verdict::Refused)
                | (Expect::Failed, Verdict::Failed)
        )
    }
}

/// A condition on one axis's value.
#[derive(Debug, Clone, PartialEq)]
pub struct Cond {
    /// inclusive lower bound of a numeric axis
    pub min: Option<f64>,
    /// inclusive upper bound of a numeric axis
    pub max: Option<f64>,
    /// the value (or case label) the axis must have
    pub is: Option<toml::Value>,
}

impl Cond {
    /// Whether `v` satisfies the condition.
    pub fn matches(&self, v: &AxisValue) -> bool {
        let num = v.number();
        let in_min = self.min.is_none_or(|m| num.is_some_and(|x| x >= m));
        let in_max = self.max.is_none_or(|m| num.is_some_and(|x| x <= m));
        let is = self.is.as_ref().is_none_or(|want| v.equals(want));
        in_min && in_max && is
    }
}

/// One rule: where it applies and what it expects there.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    /// conditions by axis name, all of which must hold (none: every run)
    pub conds: Vec<(String, Cond)>,
    /// the expected verdict where they hold
    pub expect: Expect,
}

impl Rule {
    /// Whether the rule applies to a run with these axis values (name, value). A condition
    /// on an axis the run does not have fails.
    pub fn matches(&self, values: &[(&str, &AxisValue)]) -> bool {
        self.conds.iter().all(|(axis, cond)| {
            values
                .iter()
                .find(|(n, _)| n == axis)
                .is_some_and(|(_, v)| cond.matches(v))
        })
    }
}

/// The expectation of a run: the last rule that matches, else `ok_or_refused`.
pub fn expected(rules: &[Rule], values: &[(&str, &AxisValue)]) -> Expect {
    rules
        .iter()
        .rev()
        .find(|r| r.matches(values))
        .map_or(Expect::OkOrRefused, |r| r.expect)
}
