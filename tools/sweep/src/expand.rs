//! The runs of a sweep: each matrix's cartesian product of its axes, in file order (the
//! first axis varies slowest), numbered from 1 across the whole sweep.

use crate::config::{AxisValue, Setting, Sweep};
use crate::expect::{Expect, expected};

/// One run of the sweep, before it is prepared.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// 1-based, across the sweep
    pub index: usize,
    /// index of its matrix in [`Sweep::matrices`]
    pub matrix: usize,
    /// per axis of the matrix, the index of the point taken
    pub coords: Vec<usize>,
    /// per axis of the matrix, (axis name, value)
    pub values: Vec<(String, AxisValue)>,
    /// `mu=0.3 mass=0.05`
    pub label: String,
    /// the run folder's name: `007-mu0.3-mass0.05`
    pub slug: String,
    /// everything the run writes: the fixed settings, then each axis's
    pub sets: Vec<Setting>,
    /// the keys the run removes: (target, where it comes from)
    pub unset: Vec<(String, String)>,
    /// the verdict the run should get
    pub expect: Expect,
}

/// A string made safe for a file name: ASCII letters, digits, '.', '_' kept, runs of
/// anything else made one '-'.
pub fn slugify(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
            out.push(c);
        } else if !out.ends_with('-') {
            out.push('-');
        }
    }
    out.trim_matches('-').to_owned()
}

fn slug_value(v: &AxisValue) -> String {
    match v {
        // a number keeps its sign: yaw -0.4 and yaw 0.4 are different runs
        AxisValue::Value(toml::Value::Float(_) | toml::Value::Integer(_)) => {
            slugify(&v.display().replace('-', "m"))
        }
        AxisValue::Value(toml::Value::Array(a)) => a
            .iter()
            .map(|x| slug_value(&AxisValue::Value(x.clone())))
            .collect::<Vec<_>>()
            .join("x"),
        other => slugify(&other.display()),
    }
}

/// Every run of the sweep, numbered.
pub fn expand(sweep: &Sweep) -> Vec<RunPlan> {
    let total: usize = sweep
        .matrices
        .iter()
        .map(|m| m.axes.iter().map(|a| a.points.len()).product::<usize>())
        .sum();
    let width = total.to_string().len().max(3);
    let mut runs = Vec::with_capacity(total);
    for (mi, m) in sweep.matrices.iter().enumerate() {
        let n: usize = m.axes.iter().map(|a| a.points.len()).product();
        for k in 0..n {
            // mixed radix, the last axis fastest
            let mut rest = k;
            let mut coords = vec![0; m.axes.len()];
            for (ai, a) in m.axes.iter().enumerate().rev() {
                coords[ai] = rest % a.points.len();
                rest /= a.points.len();
            }
            let mut sets = m.fixed.clone();
            let mut unset = Vec::new();
            let mut values = Vec::new();
            let mut label = Vec::new();
            let mut slug = Vec::new();
            for (a, &c) in m.axes.iter().zip(&coords) {
                let p = &a.points[c];
                sets.extend(p.sets.iter().cloned());
                let from = format!("axis {:?} case {:?}", a.name, p.value.display());
                unset.extend(p.unset.iter().map(|t| (t.clone(), from.clone())));
                values.push((a.name.clone(), p.value.clone()));
                label.push(format!("{}={}", a.name, p.value.display()));
                slug.push(match &p.value {
                    AxisValue::Case(_) => slug_value(&p.value),
                    v => format!("{}{}", a.name, slug_value(v)),
                });
            }
            let named: Vec<(&str, &AxisValue)> =
                values.iter().map(|(n, v)| (n.as_str(), v)).collect();
            let expect = expected(&m.rules, &named);
            let index = runs.len() + 1;
            runs.push(RunPlan {
                index,
                matrix: mi,
                coords,
                label: label.join(" "),
                slug: format!("{index:0width$}-{}", slugify(&slug.join("-"))),
                values,
                sets,
                unset,
                expect,
            });
        }
    }
    runs
}
