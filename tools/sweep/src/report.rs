//! `report.md`: the counts, the runs whose verdict is not the expected one first, then per
//! matrix its success map, a grid of verdicts (two axes) and a table of every run.

use std::fmt::Write as _;

use crate::classify::Verdict;
use crate::config::Sweep;
use crate::map::{Cell, Map, MapAxis};
use crate::outputs::{RunRecord, SweepInfo};
use crate::progress::duration;

/// The map file stem of matrix `name`.
pub fn map_stem(name: &str) -> String {
    format!("map-{name}")
}

/// The success maps of the sweep's matrices of one or two axes.
pub fn maps(sweep: &Sweep, records: &[RunRecord]) -> Vec<Map> {
    sweep
        .matrices
        .iter()
        .filter(|m| (1..=2).contains(&m.axes.len()))
        .map(|m| {
            let axis = |k: usize| MapAxis {
                name: m.axes[k].name.clone(),
                labels: m.axes[k].points.iter().map(|p| p.value.display()).collect(),
            };
            let y = (m.axes.len() == 2).then(|| axis(1));
            let names: Vec<&str> = m.axes.iter().map(|a| a.name.as_str()).collect();
            Map {
                stem: map_stem(&m.name),
                title: format!("{}: {} ({})", sweep.stem, m.name, names.join(" x ")),
                x: axis(0),
                y,
                cells: records
                    .iter()
                    .filter(|r| r.matrix == m.name)
                    .map(|r| Cell {
                        x: r.coords[0],
                        y: r.coords.get(1).copied().unwrap_or(0),
                        verdict: r.verdict,
                        expected: r.expected,
                        margin: r.figures.min_friction_margin_rad,
                    })
                    .collect(),
            }
        })
        .collect()
}

fn cell_text(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

fn num(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{:.*}", digits, x * scale))
}

/// The report's text. `drawn` names the map stems that were drawn.
pub fn markdown(
    sweep: &Sweep,
    info: &SweepInfo,
    records: &[RunRecord],
    drawn: &[String],
) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Sweep {}\n", sweep.stem);
    let _ = writeln!(
        out,
        "Sweep file `{}`, base launch file `{}`: {} of {} runs finished{} in {}.\n",
        info.sweep_file.display(),
        info.launch.display(),
        records.len(),
        info.planned,
        if info.interrupted {
            " (interrupted)"
        } else {
            ""
        },
        duration(info.wall_s)
    );
    let _ = writeln!(out, "| verdict | runs |\n|---|---|");
    for v in Verdict::ALL {
        let _ = writeln!(
            out,
            "| {} | {} |",
            v.as_str(),
            records.iter().filter(|r| r.verdict == v).count()
        );
    }
    let bad: Vec<&RunRecord> = records.iter().filter(|r| !r.matched).collect();
    let _ = writeln!(out, "\n## Not as expected: {}\n", bad.len());
    if bad.is_empty() {
        let _ = writeln!(out, "Every finished run got its expected verdict.");
    } else {
        let _ = writeln!(
            out,
            "| # | matrix | run | expected | verdict | why |\n|---|---|---|---|---|---|"
        );
        for r in &bad {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} |",
                r.index,
                r.matrix,
                cell_text(&r.label),
                r.expected.as_str(),
                r.verdict.as_str(),
                cell_text(&r.text)
            );
        }
    }
    for m in &sweep.matrices {
        let rs: Vec<&RunRecord> = records.iter().filter(|r| r.matrix == m.name).collect();
        let names: Vec<&str> = m.axes.iter().map(|a| a.name.as_str()).collect();
        let _ = writeln!(out, "\n## Matrix {} ({})\n", m.name, names.join(" x "));
        let stem = map_stem(&m.name);
        if drawn.contains(&stem) {
            let _ = writeln!(out, "![success map of {}]({stem}.png)\n", m.name);
        }
        if m.axes.len() == 2 {
            grid(&mut out, m, &rs);
        }
        let _ = writeln!(
            out,
            "| # | run | verdict | expected | friction margin (rad) | max slide (mm) | slip events | least tension (N) | final position error (mm) | why |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for r in &rs {
            let f = &r.figures;
            let _ = writeln!(
                out,
                "| {} | {} | {}{} | {} | {} | {} | {} | {} | {} | {} |",
                r.index,
                cell_text(&r.label),
                r.verdict.as_str(),
                if r.matched { "" } else { " (!)" },
                r.expected.as_str(),
                num(f.min_friction_margin_rad, 1.0, 3),
                num(f.max_slide_m, 1e3, 2),
                f.slip_events.map_or("-".to_owned(), |n| n.to_string()),
                num(f.min_tension_n, 1.0, 2),
                num(f.final_pos_err_m, 1e3, 2),
                cell_text(&r.text)
            );
        }
    }
    out
}

/// A verdict grid: the second axis down, the first across.
fn grid(out: &mut String, m: &crate::config::Matrix, rs: &[&RunRecord]) {
    let (xa, ya) = (&m.axes[0], &m.axes[1]);
    let _ = write!(out, "| {} \\ {} |", ya.name, xa.name);
    for p in &xa.points {
        let _ = write!(out, " {} |", cell_text(&p.value.display()));
    }
    let _ = writeln!(out, "\n|---|{}", "---|".repeat(xa.points.len()));
    for (yi, yp) in ya.points.iter().enumerate() {
        let _ = write!(out, "| {} |", cell_text(&yp.value.display()));
        for xi in 0..xa.points.len() {
            let cell = rs
                .iter()
                .find(|r| r.coords == [xi, yi])
                .map_or("".to_owned(), |r| {
                    format!(
                        "{}{}",
                        r.verdict.as_str(),
                        if r.matched { "" } else { " (!)" }
                    )
                });
            let _ = write!(out, " {cell} |");
        }
        let _ = writeln!(out);
    }
    let _ = writeln!(out, "\n(!): not the expected verdict.\n");
}
