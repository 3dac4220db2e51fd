//! The `expect` fields of a sweep file, read into [`Rule`]s and checked against the axes
//! they name (see [`crate::expect`] for what they mean).

use std::path::Path;

use crate::SweepError;
use crate::config::{Matrix, display_value, invalid};
use crate::expect::{Cond, Expect, Rule};

const RULE_FORM: &str = "expect is a word (\"ok\", ...) or an array of rules [[expect]] with `expect` and an optional `where = { <axis> = { min = x, max = y } | { is = value } }`";

fn word(path: &Path, field: &str, v: &toml::Value) -> Result<Expect, SweepError> {
    v.as_str().and_then(Expect::parse).ok_or_else(|| {
        invalid(
            path,
            field,
            v.to_string(),
            format!("allowed values are {}", Expect::ALLOWED),
        )
    })
}

/// Reads an `expect` field at `field`: a word (a rule for every run) or an array of rule
/// tables. Each condition must name an axis of one of `matrices` and fit it.
pub fn parse_expect(
    path: &Path,
    field: &str,
    v: &toml::Value,
    matrices: &[&Matrix],
) -> Result<Vec<Rule>, SweepError> {
    match v {
        toml::Value::String(_) => Ok(vec![Rule {
            conds: Vec::new(),
            expect: word(path, field, v)?,
        }]),
        toml::Value::Array(items) => items
            .iter()
            .enumerate()
            .map(|(i, item)| rule(path, &format!("{field}[{i}]"), item, matrices))
            .collect(),
        other => Err(invalid(path, field, other.to_string(), RULE_FORM)),
    }
}

fn rule(path: &Path, at: &str, v: &toml::Value, matrices: &[&Matrix]) -> Result<Rule, SweepError> {
    let t = v
        .as_table()
        .ok_or_else(|| invalid(path, at, v.to_string(), RULE_FORM))?;
    if let Some(k) = t.keys().find(|k| !matches!(k.as_str(), "where" | "expect")) {
        return Err(invalid(
            path,
            format!("{at}.{k}"),
            "unknown field",
            "a rule has `where` and `expect`",
        ));
    }
    let expect = match t.get("expect") {
        Some(e) => word(path, &format!("{at}.expect"), e)?,
        None => {
            return Err(invalid(
                path,
                format!("{at}.expect"),
                "missing",
                format!("a rule needs expect = one of {}", Expect::ALLOWED),
            ));
        }
    };
    let mut conds = Vec::new();
    if let Some(w) = t.get("where") {
        let wt = w.as_table().ok_or_else(|| {
            invalid(
                path,
                format!("{at}.where"),
                w.to_string(),
                "where = { <axis name> = <condition>, ... }",
            )
        })?;
        for (axis, c) in wt {
            let cat = format!("{at}.where.{axis}");
            let cond = cond_of(path, &cat, c)?;
            check_cond(path, &cat, axis, &cond, matrices)?;
            conds.push((axis.clone(), cond));
        }
    }
    Ok(Rule { conds, expect })
}

fn cond_of(path: &Path, at: &str, c: &toml::Value) -> Result<Cond, SweepError> {
    let Some(t) = c.as_table() else {
        return Ok(Cond {
            min: None,
            max: None,
            is: Some(c.clone()),
        });
    };
    if let Some(k) = t
        .keys()
        .find(|k| !matches!(k.as_str(), "min" | "max" | "is"))
    {
        return Err(invalid(
            path,
            format!("{at}.{k}"),
            "unknown field",
            "a condition has min and/or max (numbers, inclusive), or is (a value or case label)",
        ));
    }
    if t.is_empty() {
        return Err(invalid(
            path,
            at,
            "{}",
            "a condition has min and/or max (numbers, inclusive), or is (a value or case label)",
        ));
    }
    let num = |k: &str| -> Result<Option<f64>, SweepError> {
        match t.get(k) {
            None => Ok(None),
            Some(toml::Value::Integer(i)) => Ok(Some(*i as f64)),
            Some(toml::Value::Float(f)) if f.is_finite() => Ok(Some(*f)),
            Some(v) => Err(invalid(
                path,
                format!("{at}.{k}"),
                v.to_string(),
                "a finite number",
            )),
        }
    };
    let cond = Cond {
        min: num("min")?,
        max: num("max")?,
        is: t.get("is").cloned(),
    };
    if cond.is.is_some() && (cond.min.is_some() || cond.max.is_some()) {
        return Err(invalid(
            path,
            at,
            c.to_string(),
            "give is, or min and/or max, not both",
        ));
    }
    Ok(cond)
}

/// The condition must name an axis of some matrix, min/max only on numeric axes, and `is`
/// must be one of the axis's values (else the rule could never match: a typo).
fn check_cond(
    path: &Path,
    at: &str,
    axis: &str,
    cond: &Cond,
    matrices: &[&Matrix],
) -> Result<(), SweepError> {
    let axes: Vec<_> = matrices
        .iter()
        .flat_map(|m| m.axes.iter().filter(|a| a.name == axis))
        .collect();
    if axes.is_empty() {
        let known: Vec<String> = matrices
            .iter()
            .flat_map(|m| m.axes.iter().map(|a| a.name.clone()))
            .collect();
        return Err(invalid(
            path,
            at,
            format!("axis {axis:?}"),
            format!("no such axis; the axes are: {}", known.join(", ")),
        ));
    }
    if (cond.min.is_some() || cond.max.is_some()) && !axes.iter().any(|a| a.numeric()) {
        return Err(invalid(
            path,
            at,
            format!("min/max on axis {axis:?}"),
            "min and max apply to axes whose values are all numbers; use is = <value or case label>",
        ));
    }
    if let Some(want) = &cond.is {
        let values: Vec<String> = axes
            .iter()
            .flat_map(|a| a.points.iter().map(|p| p.value.display()))
            .collect();
        if !axes
            .iter()
            .any(|a| a.points.iter().any(|p| p.value.equals(want)))
        {
            return Err(invalid(
                path,
                format!("{at}.is"),
                display_value(want),
                format!(
                    "not a value of axis {axis:?}; its values are: {}",
                    values.join(", ")
                ),
            ));
        }
    }
    Ok(())
}
