//! The thesis figures on our run, as [`Figure`]s: object position and orientation against
//! their references and the errors (Figs. 2.6, 5.2-5.5, 5.9), fingertip mutual distances and
//! their errors (Figs. 5.6-5.7), the tracking error on the constant-velocity parts against
//! the thesis' ramp error (Section 5.1), joint velocity references and the hand's and the
//! arm's parts of the object's motion (Fig. 5.10), contact force angles against the friction
//! cone (Fig. 2.7), tendon tensions, and loop timing histograms.

use crate::analysis::{self, GraspInterval, Phase};
use crate::data::{FINGERS, Run, Series};
use crate::motion::{self, RampSegment, ShareSegment, Split};
use crate::plot::{
    EST_BLUE, Figure, HLine, Line, PALETTE, Panel, PanelKind, REF_RED, TRUE_BLACK, histogram,
    log_histogram,
};

/// Every figure name, in report order.
pub const NAMES: [&str; 13] = [
    "object_position",
    "object_position_error",
    "object_orientation",
    "object_orientation_error",
    "ramp_error",
    "fingertip_distances",
    "fingertip_distance_errors",
    "joint_velocity_refs",
    "hand_arm_share",
    "friction_cone",
    "tendon_tensions",
    "loop_lateness",
    "loop_compute",
];

const AXES: [&str; 3] = ["x", "y", "z"];

/// Splits a series into the parts inside `keep` intervals (all of it if `keep` is empty).
fn pieces<T>(s: &Series<T>, keep: &[GraspInterval], f: impl Fn(&T) -> f64) -> Vec<Vec<(f64, f64)>> {
    if keep.is_empty() {
        return vec![s.t.iter().zip(&s.v).map(|(t, v)| (*t, f(v))).collect()];
    }
    keep.iter()
        .map(|g| {
            s.t.iter()
                .zip(&s.v)
                .filter(|(t, _)| g.contains(**t))
                .map(|(t, v)| (*t, f(v)))
                .collect()
        })
        .collect()
}

fn all<T>(s: &Series<T>, f: impl Fn(&T) -> f64) -> Vec<(f64, f64)> {
    s.t.iter().zip(&s.v).map(|(t, v)| (*t, f(v))).collect()
}

fn time_panel(title: String, y_label: &str, lines: Vec<Line>, hlines: Vec<HLine>) -> Panel {
    let empty = lines
        .iter()
        .all(|l| l.segments.iter().all(|s| s.is_empty()));
    Panel {
        title,
        y_label: y_label.to_owned(),
        kind: PanelKind::Time { lines, hlines },
        note: if empty {
            "no samples in the recording".into()
        } else {
            String::new()
        },
    }
}

fn zero_line() -> HLine {
    HLine {
        label: String::new(),
        y: 0.0,
        color: RGBA_GREY,
    }
}
const RGBA_GREY: plotters::style::RGBColor = plotters::style::RGBColor(110, 110, 110);

/// Builds every figure of [`NAMES`] (in that order).
pub fn build(run: &Run, phases: &[Phase], grasp: &[GraspInterval]) -> Vec<Figure> {
    let t_range = (0.0, run.duration_s().max(1e-3));
    let fig = |name: &str, title: &str, cols: usize, panels: Vec<Panel>| Figure {
        name: name.to_owned(),
        title: title.to_owned(),
        panels,
        cols,
        t_range,
    };
    let task = &run.task;
    let truth = &run.truth;
    let grasp_note = if grasp.is_empty() {
        " (no coordinated phase: whole run)"
    } else {
        " (estimate during the coordinated phases)"
    };

    // Figs. 2.6 (left), 5.2, 5.9: position.
    let position = (0..3)
        .map(|k| {
            time_panel(
                format!("object position {}{}", AXES[k], grasp_note),
                &format!("{} (m, frame 0)", AXES[k]),
                vec![
                    Line::new(
                        "reference",
                        REF_RED,
                        all(task, |s| s.object_ref.position[k]),
                    )
                    .width(2),
                    Line::new(
                        "true (sim/truth)",
                        TRUE_BLACK,
                        all(truth, |s| s.object_pose.position[k]),
                    ),
                    Line::new("estimate (fingertips)", EST_BLUE, vec![])
                        .segments(pieces(task, grasp, |s| s.object_est.position[k]))
                        .dashed(),
                ],
                vec![],
            )
        })
        .collect();
    // Figs. 5.3, 5.9: position error d = x - x_a (2.20).
    let position_error = (0..3)
        .map(|k| {
            time_panel(
                format!("position error d_{} = x - x_ref{}", AXES[k], grasp_note),
                &format!("d_{} (mm)", AXES[k]),
                vec![
                    Line::new("MLC error (estimate)", EST_BLUE, vec![]).segments(pieces(
                        task,
                        grasp,
                        |s| 1e3 * s.error[k],
                    )),
                    Line::new("true error", TRUE_BLACK, vec![]).segments(truth_error_pieces(
                        run,
                        grasp,
                        |tr, re| 1e3 * analysis::position_error(tr, re)[k],
                    )),
                ],
                vec![zero_line()],
            )
        })
        .collect();
    // Figs. 2.6 (right), 5.4: orientation as the axis-angle vector theta u.
    let orientation = (0..3)
        .map(|k| {
            time_panel(
                format!(
                    "object orientation, axis-angle θu_{}{}",
                    AXES[k], grasp_note
                ),
                &format!("θu_{} (rad, frame 0)", AXES[k]),
                vec![
                    Line::new(
                        "reference",
                        REF_RED,
                        all(task, |s| analysis::axis_angle(&s.object_ref)[k]),
                    )
                    .width(2),
                    Line::new(
                        "true (sim/truth)",
                        TRUE_BLACK,
                        all(truth, |s| analysis::axis_angle(&s.object_pose)[k]),
                    ),
                    Line::new("estimate (fingertips)", EST_BLUE, vec![])
                        .segments(pieces(task, grasp, |s| {
                            analysis::axis_angle(&s.object_est)[k]
                        }))
                        .dashed(),
                ],
                vec![],
            )
        })
        .collect();
    // Figs. 5.5, 5.9: rotation error rho of R R_ref^T (2.22).
    let orientation_error = (0..3)
        .map(|k| {
            time_panel(
                format!(
                    "rotation error ρ_{} (axis-angle of R R_ref^T){}",
                    AXES[k], grasp_note
                ),
                &format!("ρ_{} (mrad)", AXES[k]),
                vec![
                    Line::new("MLC error (estimate)", EST_BLUE, vec![]).segments(pieces(
                        task,
                        grasp,
                        |s| 1e3 * s.error[3 + k],
                    )),
                    Line::new("true error", TRUE_BLACK, vec![]).segments(truth_error_pieces(
                        run,
                        grasp,
                        |tr, re| 1e3 * analysis::rotation_error(tr, re)[k],
                    )),
                ],
                vec![zero_line()],
            )
        })
        .collect();

    // Figs. 5.6, 5.7: mutual distances (4.4) and their errors.
    let pairs = analysis::distance_pairs(run, grasp);
    let mut dist_lines = Vec::new();
    let mut dist_ref = Vec::new();
    let mut err_lines = Vec::new();
    for (n, &(i, j)) in pairs.iter().enumerate() {
        let c = PALETTE[n % PALETTE.len()];
        let d = analysis::mutual_distance(run, i, j);
        dist_lines.push(Line::new(format!("d_{i}{j}"), c, all(&d, |v| 1e3 * v)));
        let errs = analysis::distance_error(&d, grasp);
        let refs: Vec<Vec<(f64, f64)>> = grasp
            .iter()
            .zip(&errs)
            .filter_map(|(g, e)| {
                let d0 = d.v[d.index_at(g.start_s).unwrap_or(0)];
                (!e.is_empty()).then(|| vec![(g.start_s, 1e3 * d0), (g.end_s, 1e3 * d0)])
            })
            .collect();
        dist_ref.push(
            Line::new(format!("grasp d_{i}{j}"), c, vec![])
                .segments(refs)
                .dashed(),
        );
        err_lines.push(
            Line::new(format!("d_{i}{j} - grasp"), c, vec![])
                .segments(errs.iter().map(|e| all(e, |v| 1e6 * v)).collect()),
        );
    }
    dist_lines.extend(dist_ref);
    let distances = vec![time_panel(
        "fingertip mutual distances d_ij = |x_j - x_i| (palm frame) and the grasp distances".into(),
        "d_ij (mm)",
        dist_lines,
        vec![],
    )];
    let mut distance_errors = vec![time_panel(
        "distance errors d_ij - d_ij(grasp), coordinated phases".into(),
        "error (µm)",
        err_lines,
        vec![zero_line()],
    )];
    if grasp.is_empty()
        && let Some(p) = distance_errors.first_mut()
    {
        p.note = "no coordinated phase: no grasp distances".into();
    }

    // Fig. 5.10: joint velocity references.
    let mut vel = vec![time_panel(
        "arm joint velocity references (llc-arm)".into(),
        "joint velocity ref (rad/s)",
        (0..6)
            .map(|k| {
                Line::new(
                    format!("joint {}", k + 1),
                    PALETTE[k],
                    all(&run.arm_vel_ref, |s| s.q_dot_ref[k]),
                )
            })
            .collect(),
        vec![zero_line()],
    )];
    for i in 0..FINGERS {
        vel.push(time_panel(
            format!("finger {i} joint velocity references (llc-finger-{i})"),
            "joint velocity ref (rad/s)",
            (0..4)
                .map(|k| {
                    Line::new(
                        format!("joint {}", k + 1),
                        PALETTE[k],
                        all(&run.finger_vel_ref[i], |s| s.q_dot_ref[k]),
                    )
                })
                .collect(),
            vec![zero_line()],
        ));
    }

    // Fig. 2.7 (right): force angle to the normal against the cone half-angle.
    let mu = analysis::friction_mu(run);
    let cone = (0..FINGERS)
        .map(|i| {
            let mut segs: Vec<Vec<(f64, f64)>> = Vec::new();
            let mut open = false;
            for (t, s) in truth.t.iter().zip(&truth.v) {
                if s.contact_active[i] == 0 {
                    open = false;
                    continue;
                }
                let y = match mu {
                    Some(mu) => analysis::force_angle(mu, s.friction_margin[i]).to_degrees(),
                    None => s.friction_margin[i].to_degrees(),
                };
                if !open {
                    segs.push(Vec::new());
                    open = true;
                }
                if let Some(seg) = segs.last_mut() {
                    seg.push((*t, y));
                }
            }
            let (label, y_label, h) = match mu {
                Some(mu) => (
                    "angle to the normal",
                    "angle (deg)",
                    HLine {
                        label: format!("cone atan(μ={mu}) = {:.1}°", mu.atan().to_degrees()),
                        y: mu.atan().to_degrees(),
                        color: REF_RED,
                    },
                ),
                None => (
                    "friction margin atan(μ) - angle",
                    "margin (deg)",
                    HLine {
                        label: "cone surface".into(),
                        y: 0.0,
                        color: REF_RED,
                    },
                ),
            };
            let mut p = time_panel(
                format!("finger {i}: contact force angle vs friction cone (active contact)"),
                y_label,
                vec![Line::new(label, PALETTE[i], vec![]).segments(segs)],
                vec![h, zero_line()],
            );
            if p.note.starts_with("no samples") && !truth.is_empty() {
                p.note = "no contact in this run".into();
            }
            p
        })
        .collect();

    // Tendon tensions with the zero line: a slack tendon (tension <= 0) loses the joint.
    let tendons = (0..FINGERS)
        .map(|i| {
            time_panel(
                format!("finger {i} tendon tensions (vllc-finger-{i} estimate)"),
                "tension (N)",
                (0..6)
                    .map(|k| {
                        Line::new(
                            format!("T{}", k + 1),
                            PALETTE[k],
                            all(&run.tendons[i], |s| s.tension[k]),
                        )
                    })
                    .collect(),
                vec![HLine {
                    label: "zero".into(),
                    y: 0.0,
                    color: TRUE_BLACK,
                }],
            )
        })
        .collect();

    // Loop timing: per-process histograms of the per-window 99th percentiles.
    let timing = |pick: fn(&crate::data::StatusSample) -> u64, what: &str| -> Vec<Panel> {
        run.status
            .iter()
            .map(|(name, s)| {
                let us: Vec<f64> = s.v.iter().map(|w| pick(w) as f64 * 1e-3).collect();
                let nominal = s.v.last().map_or(0, |w| w.nominal_period_ns);
                let overruns = s.v.last().map_or(0, |w| w.overruns);
                let lockstep = s.v.last().is_some_and(|w| w.clock_mode == 2);
                let max = us.iter().copied().fold(0.0f64, f64::max);
                let mut sorted = us.clone();
                sorted.sort_by(f64::total_cmp);
                let med = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
                let mut note = format!(
                    "{} windows, median {med:.1} µs, max {max:.1} µs\nperiod {:.0} µs, overruns {overruns}",
                    us.len(),
                    nominal as f64 * 1e-3
                );
                if lockstep && max == 0.0 {
                    note.push_str("\nlockstep: no wall-clock deadlines");
                }
                let (bins, log_x) = log_histogram(&us, 24);
                Panel {
                    title: name.clone(),
                    y_label: "windows".into(),
                    kind: PanelKind::Histogram {
                        bins,
                        x_label: format!(
                            "{what} p99 per 0.1 s window (µs{})",
                            if log_x { ", log scale" } else { "" }
                        ),
                        log_x,
                    },
                    note,
                }
            })
            .collect()
    };
    let mut lateness = timing(|w| w.lateness_p99_ns, "lateness");
    let mut compute = timing(|w| w.compute_p99_ns, "compute time");
    for p in [&mut lateness, &mut compute] {
        if p.is_empty() {
            p.push(Panel {
                title: "no /status/<process> channel".into(),
                y_label: "windows".into(),
                kind: PanelKind::Histogram {
                    bins: histogram(&[], 1),
                    x_label: "µs".into(),
                    log_x: false,
                },
                note: "no status samples in the recording".into(),
            });
        }
    }

    let ramp = ramp_panels(run, grasp, &motion::ramp_segments(run, phases));
    let share = share_panels(run, grasp, &motion::shares(run, phases));

    vec![
        fig(
            "object_position",
            "Object position vs reference (Figs. 2.6, 5.2, 5.9)",
            1,
            position,
        ),
        fig(
            "object_position_error",
            "Object position error (Figs. 5.3, 5.9)",
            1,
            position_error,
        ),
        fig(
            "object_orientation",
            "Object orientation vs reference, axis-angle vector (Figs. 2.6, 5.4)",
            1,
            orientation,
        ),
        fig(
            "object_orientation_error",
            "Object rotation error ρ (Figs. 5.5, 5.9)",
            1,
            orientation_error,
        ),
        fig(
            "ramp_error",
            "Tracking error on the constant-velocity parts vs the thesis' ramp error (Figs. 5.3, 5.5)",
            1,
            ramp,
        ),
        fig(
            "fingertip_distances",
            "Fingertip mutual distances (Fig. 5.6)",
            1,
            distances,
        ),
        fig(
            "fingertip_distance_errors",
            "Fingertip distance errors (Fig. 5.7)",
            1,
            distance_errors,
        ),
        fig(
            "joint_velocity_refs",
            "Joint velocity references of arm and fingers (Fig. 5.10)",
            1,
            vel,
        ),
        fig(
            "hand_arm_share",
            "The arm's and the hand's parts of the object's motion (Fig. 5.10, (4.32))",
            1,
            share,
        ),
        fig(
            "friction_cone",
            "Contact force angle vs friction cone (Fig. 2.7)",
            2,
            cone,
        ),
        fig("tendon_tensions", "Tendon tensions T1-T6", 2, tendons),
        fig(
            "loop_lateness",
            "Loop wake-up lateness per process",
            4,
            lateness,
        ),
        fig("loop_compute", "Loop compute time per process", 4, compute),
    ]
}

/// |d| and |rho| of the MLC in the coordinated phases, the thesis' ramp error |v| / gamma,
/// |w| / gamma (with gamma of each sample) over each constant-velocity part, and the
/// measured mean over the steady window.
fn ramp_panels(run: &Run, grasp: &[GraspInterval], segs: &[RampSegment]) -> Vec<Panel> {
    let task = &run.task;
    let norm = |e: &[f64]| (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let panel = |lin: bool| {
        let (scale, unit, sym, speed): (f64, &str, &str, fn(&RampSegment) -> f64) = if lin {
            (1e3, "mm", "|d|", |g| g.speed_mps)
        } else {
            (1e3, "mrad", "|ρ|", |g| g.speed_radps)
        };
        let off = if lin { 0 } else { 3 };
        let analytic: Vec<Vec<(f64, f64)>> = segs
            .iter()
            .filter(|g| speed(g) > 0.0)
            .map(|g| {
                task.t
                    .iter()
                    .zip(&task.v)
                    .filter(|(t, _)| **t >= g.cv_start_s && **t <= g.cv_end_s)
                    .filter_map(|(t, s)| {
                        let gamma = s.gains[0] + s.gains[1];
                        (gamma > 0.0).then(|| (*t, scale * speed(g) / gamma))
                    })
                    .collect()
            })
            .collect();
        let steady: Vec<Vec<(f64, f64)>> = segs
            .iter()
            .filter(|g| speed(g) > 0.0)
            .map(|g| {
                let y = scale
                    * if lin {
                        g.steady_pos_m
                    } else {
                        g.steady_rot_rad
                    };
                vec![(g.steady_start_s(), y), (g.cv_end_s, y)]
            })
            .collect();
        let what = if lin { "v" } else { "ω" };
        let mut p = time_panel(
            format!(
                "MLC {sym} in the coordinated phases; thesis ramp error {what}/(γ_A+γ_H) on the constant-velocity parts"
            ),
            &format!("{sym} ({unit})"),
            vec![
                Line::new(format!("MLC {sym} (estimate)"), EST_BLUE, vec![]).segments(pieces(
                    task,
                    grasp,
                    |s| scale * norm(&s.error[off..off + 3]),
                )),
                Line::new(format!("ramp error {what}/γ"), REF_RED, vec![])
                    .segments(analytic)
                    .dashed()
                    .width(2),
                Line::new("measured steady mean", TRUE_BLACK, vec![])
                    .segments(steady)
                    .width(3),
            ],
            vec![zero_line()],
        );
        if p.note.is_empty() && !segs.iter().any(|g| speed(g) > 0.0) {
            p.note = format!(
                "no constant-velocity {} in this run",
                if lin { "translation" } else { "rotation" }
            );
        }
        p
    };
    vec![panel(true), panel(false)]
}

/// Per coordinated phase, from its start: the object's rotation about the commanded axis and
/// translation along the commanded direction, the palm's and the hand's parts, the hand's
/// part at the gains' share, and the hand's share so far against gamma_H / (gamma_A + gamma_H).
fn share_panels(run: &Run, grasp: &[GraspInterval], segs: &[ShareSegment]) -> Vec<Panel> {
    let source = motion::object_source(run).describe();
    let motion_panel = |rot: bool| {
        let (scale, unit, what) = if rot {
            (
                180.0 / std::f64::consts::PI,
                "deg",
                "rotation about the commanded axis",
            )
        } else {
            (1e3, "mm", "translation along the commanded direction")
        };
        let pick = |g: &ShareSegment| {
            if rot {
                g.rotation.clone()
            } else {
                g.translation.clone()
            }
        };
        let splits: Vec<Split> = segs.iter().filter_map(pick).collect();
        let col = |f: fn(&(f64, f64, f64, f64, f64)) -> f64| -> Vec<Vec<(f64, f64)>> {
            splits
                .iter()
                .map(|s| s.series.iter().map(|x| (x.0, scale * f(x))).collect())
                .collect()
        };
        let mut p = time_panel(
            format!("object {what} since each phase start ({source})"),
            &format!("{} ({unit})", if rot { "angle" } else { "displacement" }),
            vec![
                Line::new("object", TRUE_BLACK, vec![])
                    .segments(col(|x| x.1))
                    .width(2),
                Line::new("carried by the palm (arm)", EST_BLUE, vec![]).segments(col(|x| x.2)),
                Line::new("in the hand", PALETTE[1], vec![])
                    .segments(col(|x| x.3))
                    .width(2),
                Line::new("γ_H/(γ_A+γ_H) of the object", REF_RED, vec![])
                    .segments(col(|x| x.4))
                    .dashed(),
            ],
            vec![zero_line()],
        );
        if run.palm.is_empty() {
            p.note = "no /arm/palm_state in the recording".into();
        } else if splits.is_empty() && p.note.is_empty() {
            p.note = format!(
                "no commanded {} in a coordinated phase",
                if rot { "rotation" } else { "translation" }
            );
        }
        p
    };
    // The hand's share so far, once the motion is a tenth of the phase's.
    let share_of = |rot: bool| -> Vec<Vec<(f64, f64)>> {
        segs.iter()
            .filter_map(|g| {
                if rot {
                    g.rotation.as_ref()
                } else {
                    g.translation.as_ref()
                }
            })
            .map(|s| {
                s.series
                    .iter()
                    .filter(|x| x.1.abs() >= 0.1 * s.total.abs() && x.1 != 0.0)
                    .map(|x| (x.0, 100.0 * x.3 / x.1))
                    .collect()
            })
            .collect()
    };
    let mut share = time_panel(
        "the hand's share of the object's motion so far vs γ_H/(γ_A+γ_H)".into(),
        "hand share (%)",
        vec![
            Line::new("of the rotation", PALETTE[1], vec![])
                .segments(share_of(true))
                .width(2),
            Line::new("of the translation", PALETTE[2], vec![])
                .segments(share_of(false))
                .width(2),
            Line::new("γ_H/(γ_A+γ_H)", REF_RED, vec![])
                .segments(pieces(&run.task, grasp, |s| {
                    100.0 * motion::hand_gain_share(s.gains)
                }))
                .dashed(),
        ],
        vec![zero_line()],
    );
    if run.palm.is_empty() {
        share.note = "no /arm/palm_state in the recording".into();
    }
    vec![motion_panel(true), motion_panel(false), share]
}

/// True-pose error against the reference at each `/task/state` sample (with the latest
/// `/sim/truth` sample at or before it: the same stamp in lockstep), inside the grasp
/// intervals (whole run without any). Sampling at the reference's own rate avoids the
/// staircase a 100 Hz reference held against a 1 kHz truth would draw.
fn truth_error_pieces(
    run: &Run,
    grasp: &[GraspInterval],
    f: impl Fn(&crate::data::PoseSample, &crate::data::PoseSample) -> f64,
) -> Vec<Vec<(f64, f64)>> {
    let truth = &run.truth;
    let mut all_pts = Vec::new();
    let mut k = 0usize;
    if truth.is_empty() {
        return vec![];
    }
    for (t, s) in run.task.t.iter().zip(&run.task.v) {
        while k + 1 < truth.t.len() && truth.t[k + 1] <= *t {
            k += 1;
        }
        if truth.t[k] > *t {
            continue;
        }
        all_pts.push((*t, f(&truth.v[k].object_pose, &s.object_ref)));
    }
    if grasp.is_empty() {
        return vec![all_pts];
    }
    grasp
        .iter()
        .map(|g| {
            all_pts
                .iter()
                .copied()
                .filter(|(t, _)| g.contains(*t))
                .collect()
        })
        .collect()
}
