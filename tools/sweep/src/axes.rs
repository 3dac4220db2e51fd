//! The axes and fixed settings of a sweep file, checked from the file alone: target forms,
//! writable values, unique values and labels, and no two settings of a run writing the same
//! key.

use std::path::Path;

use crate::SweepError;
use crate::config::{Axis, AxisValue, NAME_RULE, Point, RawAxis, Setting, invalid, is_name};

/// Checks a target's form: `<file name>.<key>[.<key or index>]...`.
pub fn check_target_form(path: &Path, field: &str, target: &str) -> Result<(), SweepError> {
    let parts: Vec<&str> = target.split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(invalid(
            path,
            field,
            format!("{target:?}"),
            "a target is \"<file name>.<toml path>\": a name of the launch file's [run.files], then keys (or array indices) joined by '.', e.g. \"scene.object.mu\" or \"scene.object.size.0\"",
        ));
    }
    Ok(())
}

/// Checks that a value can be written: a number, string, boolean or array of them.
fn check_value(path: &Path, field: &str, v: &toml::Value) -> Result<(), SweepError> {
    let ok = match v {
        toml::Value::Table(_) | toml::Value::Datetime(_) => false,
        toml::Value::Array(a) => a
            .iter()
            .all(|x| !matches!(x, toml::Value::Table(_) | toml::Value::Datetime(_))),
        _ => true,
    };
    if ok {
        Ok(())
    } else {
        Err(invalid(
            path,
            field,
            v.to_string(),
            "a value is a number, a string, a boolean or an array of them",
        ))
    }
}

/// The settings of a `set` table (`{ "scene.object.mu" = 0.6 }`; unquoted dotted keys, which
/// TOML makes nested tables, are joined back into targets).
pub(crate) fn settings_of(
    path: &Path,
    field: &str,
    set: &toml::Table,
    from: &str,
) -> Result<Vec<Setting>, SweepError> {
    fn flatten(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => flatten(&key, inner, out),
                other => out.push((key, other.clone())),
            }
        }
    }
    let mut flat = Vec::new();
    flatten("", set, &mut flat);
    flat.into_iter()
        .map(|(target, value)| {
            let at = format!("{field}.{target:?}");
            check_target_form(path, &at, &target)?;
            check_value(path, &at, &value)?;
            Ok(Setting {
                target,
                value,
                from: from.to_owned(),
            })
        })
        .collect()
}

pub(crate) fn axis_of(path: &Path, at: &str, a: &RawAxis) -> Result<Axis, SweepError> {
    if !is_name(&a.name) {
        return Err(invalid(
            path,
            format!("{at}.name"),
            format!("{:?}", a.name),
            NAME_RULE,
        ));
    }
    let from = format!("axis {:?}", a.name);
    let points = match (&a.values, &a.cases) {
        (Some(values), None) => {
            let targets = a.set.as_deref().unwrap_or_default();
            if targets.is_empty() {
                return Err(invalid(
                    path,
                    format!("{at}.set"),
                    "[]",
                    "an axis with values needs set = [\"<file>.<toml path>\", ...]: the keys each value is written to",
                ));
            }
            for (i, t) in targets.iter().enumerate() {
                check_target_form(path, &format!("{at}.set[{i}]"), t)?;
            }
            if values.is_empty() {
                return Err(invalid(
                    path,
                    format!("{at}.values"),
                    "[]",
                    "an axis needs at least one value",
                ));
            }
            let mut points: Vec<Point> = Vec::new();
            for (i, v) in values.iter().enumerate() {
                check_value(path, &format!("{at}.values[{i}]"), v)?;
                if points.iter().any(|p| p.value.equals(v)) {
                    return Err(invalid(
                        path,
                        format!("{at}.values[{i}]"),
                        v.to_string(),
                        "the values of an axis must differ",
                    ));
                }
                let sets = targets
                    .iter()
                    .map(|t| Setting {
                        target: t.clone(),
                        value: v.clone(),
                        from: from.clone(),
                    })
                    .collect();
                points.push(Point {
                    value: AxisValue::Value(v.clone()),
                    sets,
                    unset: Vec::new(),
                });
            }
            points
        }
        (None, Some(cases)) => {
            if a.set.is_some() {
                return Err(invalid(
                    path,
                    format!("{at}.set"),
                    "a list",
                    "an axis with cases gives each case its own set = { \"<target>\" = value, ... }; remove the axis's set",
                ));
            }
            if cases.is_empty() {
                return Err(invalid(
                    path,
                    format!("{at}.cases"),
                    "[]",
                    "an axis needs at least one case",
                ));
            }
            let mut points: Vec<Point> = Vec::new();
            for (i, c) in cases.iter().enumerate() {
                let cat = format!("{at}.cases[{i}]");
                if c.label.trim().is_empty() {
                    return Err(invalid(
                        path,
                        format!("{cat}.label"),
                        "\"\"",
                        "a case needs a label",
                    ));
                }
                if points
                    .iter()
                    .any(|p| p.value == AxisValue::Case(c.label.clone()))
                {
                    return Err(invalid(
                        path,
                        format!("{cat}.label"),
                        format!("{:?}", c.label),
                        "case labels must be unique within an axis",
                    ));
                }
                let sets = settings_of(
                    path,
                    &format!("{cat}.set"),
                    &c.set,
                    &format!("{from} case {:?}", c.label),
                )?;
                for (k, t) in c.unset.iter().enumerate() {
                    let field = format!("{cat}.unset[{k}]");
                    check_target_form(path, &field, t)?;
                    if let Some(s) = sets.iter().find(|s| overlap(&s.target, t)) {
                        return Err(invalid(
                            path,
                            field,
                            format!("{t:?}"),
                            format!(
                                "the case also sets {:?}: a key is set or removed, not both",
                                s.target
                            ),
                        ));
                    }
                }
                if sets.is_empty() && c.unset.is_empty() {
                    return Err(invalid(
                        path,
                        format!("{cat}.set"),
                        "{}",
                        "a case sets (or unsets) at least one target",
                    ));
                }
                points.push(Point {
                    value: AxisValue::Case(c.label.clone()),
                    sets,
                    unset: c.unset.clone(),
                });
            }
            points
        }
        (Some(_), Some(_)) => {
            return Err(invalid(
                path,
                at,
                "values and cases",
                "an axis has either values (with set) or cases, not both",
            ));
        }
        (None, None) => {
            return Err(invalid(
                path,
                at,
                "neither values nor cases",
                "an axis has values = [...] with set = [...], or cases = [{ label, set }, ...]",
            ));
        }
    };
    Ok(Axis {
        name: a.name.clone(),
        points,
    })
}

/// Whether two targets write the same key or one a part of the other.
fn overlap(a: &str, b: &str) -> bool {
    let (pa, pb): (Vec<&str>, Vec<&str>) = (a.split('.').collect(), b.split('.').collect());
    let n = pa.len().min(pb.len());
    pa[..n] == pb[..n]
}

/// No two sources of one run (the fixed settings, each axis) may write overlapping
/// targets, nor one run's point of an axis: which would win is not obvious from the file.
/// Different points of one axis (cases) never meet in a run and may share targets.
pub(crate) fn check_overlaps(
    path: &Path,
    matrix: &str,
    fixed: &[Setting],
    axes: &[Axis],
) -> Result<(), SweepError> {
    let clash = |a: &str, b: &str, by: String| {
        invalid(
            path,
            format!("matrix {matrix:?}"),
            format!("{a:?} and {b:?}"),
            format!(
                "{by} write the same key (or one inside the other); each key may be written once per run"
            ),
        )
    };
    // per source, per point, the targets; a source's union for the checks across sources
    let fixed_name = "the fixed settings (set)".to_owned();
    let mut sources: Vec<(String, Vec<Vec<&str>>)> = vec![(
        fixed_name,
        vec![fixed.iter().map(|s| s.target.as_str()).collect()],
    )];
    for a in axes {
        let points = a
            .points
            .iter()
            .map(|p| {
                p.sets
                    .iter()
                    .map(|s| s.target.as_str())
                    .chain(p.unset.iter().map(String::as_str))
                    .collect()
            })
            .collect();
        sources.push((format!("axis {:?}", a.name), points));
    }
    for (name, points) in &sources {
        for ts in points {
            for (x, a) in ts.iter().enumerate() {
                if let Some(b) = ts[x + 1..].iter().find(|b| overlap(a, b)) {
                    return Err(clash(a, b, name.clone()));
                }
            }
        }
    }
    for (i, (si, pi)) in sources.iter().enumerate() {
        for (sj, pj) in &sources[i + 1..] {
            for a in pi.iter().flatten() {
                if let Some(b) = pj.iter().flatten().find(|b| overlap(a, b)) {
                    return Err(clash(a, b, format!("{si} and {sj}")));
                }
            }
        }
    }
    Ok(())
}
