//! `report.md`: run facts, the summary table (the recording's `summary` metadata if it has
//! one, else computed from the channels), every plot inline, loop timing, and the channels.

use std::fmt::Write as _;

use handarm_msgs::codes::TaskPhase;
use serde_json::Value;

use crate::analysis::{self, Computed, Phase};
use crate::data::{FINGERS, Run};
use crate::motion::{self, Split};

/// Captions of the plots, by figure name.
fn caption(name: &str) -> &'static str {
    match name {
        "object_position" => {
            "Object position: reference (red), true pose from the simulator (black), MLC estimate from the fingertips (blue, dashed), frame 0"
        }
        "object_position_error" => {
            "Position error d = x - x_ref (2.20): the MLC's (estimate) and the true one"
        }
        "object_orientation" => {
            "Object orientation as the axis-angle vector θu (rad, frame 0) against the reference"
        }
        "object_orientation_error" => {
            "Rotation error ρ (2.22), the axis-angle vector of R R_ref^T: the MLC's and the true one"
        }
        "fingertip_distances" => {
            "Fingertip mutual distances d_ij (4.4) in the palm frame, with the grasp distances held during the coordinated phases (dashed)"
        }
        "fingertip_distance_errors" => {
            "Distance errors d_ij - d_ij(grasp) during the coordinated phases"
        }
        "ramp_error" => {
            "The MLC's |d| and |ρ| in the coordinated phases against the thesis' ramp error v/(γ_A+γ_H), ω/(γ_A+γ_H) on each constant-velocity part (red, dashed: what the law without feed-forward settles at), and the measured mean over the last half of each part (black)"
        }
        "joint_velocity_refs" => "Joint velocity references of the arm and of each finger",
        "hand_arm_share" => {
            "Per coordinated phase, from its start: the object's rotation about the commanded axis and translation along the commanded direction, the part the palm carried (pT_b held) and the in-hand part (pT_b's change), against γ_H/(γ_A+γ_H) of the object's motion (red, dashed); below, the hand's share so far"
        }
        "friction_cone" => {
            "Angle between each contact force and its contact normal, active contacts only, against the friction-cone half-angle atan(μ)"
        }
        "tendon_tensions" => "Tendon tensions T1-T6 of each finger with the zero line",
        "loop_lateness" => {
            "Per process: histogram over the 10 Hz status windows of the 99th-percentile wake-up lateness"
        }
        "loop_compute" => {
            "Per process: histogram over the 10 Hz status windows of the 99th-percentile compute time"
        }
        _ => "",
    }
}

fn f(v: &Value, scale: f64, digits: usize) -> String {
    v.as_f64()
        .map_or("-".into(), |x| format!("{:.*}", digits, x * scale))
}

/// `x` with `digits` decimals, without a minus sign on a value that rounds to zero.
fn fixed(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_owned(),
        _ => s,
    }
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{:.*}", digits, x * scale))
}

/// The report text; `plots` are the figure names, files `<name>.png` / `.svg` beside it.
pub fn render(run: &Run, phases: &[Phase], computed: &Computed, plots: &[String]) -> String {
    let mut o = String::new();
    let file = run.path.file_name().map_or_else(
        || run.path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let _ = writeln!(o, "# handarm run report: `{file}`\n");

    // Run facts.
    let meta_run = run.metadata.get("run");
    let get = |k: &str| meta_run.and_then(|m| m.get(k)).map_or("-", |s| s.as_str());
    let clock = match get("clock") {
        "-" => match run
            .status
            .values()
            .find_map(|s| s.v.last())
            .map(|w| w.clock_mode)
        {
            Some(1) => "realtime",
            Some(2) => "lockstep",
            _ => "-",
        },
        c => c,
    };
    let summary = analysis::summary_json(run);
    let result = summary
        .as_ref()
        .and_then(|s| {
            let r = s["task"]["result"].as_str()?;
            Some(match s["outcome"].as_str() {
                Some(out) => format!("{r} ({out})"),
                None => r.to_owned(),
            })
        })
        .unwrap_or_else(|| match phases.last().map(|p| p.kind) {
            Some(7) => "ok (task reached done)".into(),
            Some(8) => "failed (task reached failed)".into(),
            Some(_) => format!(
                "unknown (last phase: {})",
                phases.last().map_or("-", |p| p.name.as_str())
            ),
            None => "-".into(),
        });
    let _ = writeln!(o, "| run | |\n|---|---|");
    let _ = writeln!(o, "| recording | `{}` |", run.path.display());
    let _ = writeln!(o, "| launch | `{}` |", get("launch"));
    let _ = writeln!(o, "| clock | {clock} |");
    let _ = writeln!(o, "| domain | `{}` |", get("domain"));
    let _ = writeln!(o, "| duration | {:.3} s |", run.duration_s());
    let _ = writeln!(o, "| result | {result} |");
    let messages: u64 = run.channels.iter().map(|c| c.messages).sum();
    let _ = writeln!(
        o,
        "| messages | {messages} on {} channels |\n",
        run.channels.len()
    );

    // Phases.
    let _ = writeln!(o, "## Phases\n");
    let conv: Vec<Option<bool>> = phases
        .iter()
        .map(|p| {
            if TaskPhase::try_from(p.kind).is_ok_and(TaskPhase::is_end) {
                return None;
            }
            summary.as_ref().and_then(|s| {
                s["task"]["phases"]
                    .as_array()?
                    .get(p.index as usize)?
                    .get("converged")?
                    .as_bool()
            })
        })
        .collect();
    let _ = writeln!(o, "| # | phase | kind | start (s) | end (s) | converged |");
    let _ = writeln!(o, "|---|---|---|---|---|---|");
    for (p, c) in phases.iter().zip(conv) {
        let _ = writeln!(
            o,
            "| {} | {} | {} | {:.3} | {:.3} | {} |",
            p.index,
            p.name,
            analysis::phase_kind_name(p.kind),
            p.start_s,
            p.end_s,
            c.map_or("-", |c| if c { "yes" } else { "no" })
        );
    }
    let _ = writeln!(o);

    // Summary.
    match &summary {
        Some(s) => summary_from_metadata(&mut o, s),
        None => summary_computed(&mut o, computed),
    }

    ramp_section(&mut o, run, phases);
    share_section(&mut o, run, phases);

    // Plots.
    let _ = writeln!(o, "## Plots\n");
    let _ = writeln!(
        o,
        "Time is s of the run's clock (lockstep: simulated time from tick 0; real time: since \
         the first message); vertical lines mark the phase starts. Each plot \
         is also an SVG beside its PNG.\n"
    );
    for name in plots {
        let _ = writeln!(o, "### {}\n", name.replace('_', " "));
        let _ = writeln!(o, "{} ([SVG]({name}.svg))\n", caption(name));
        let _ = writeln!(o, "![{name}]({name}.png)\n");
    }

    // Loop timing.
    let _ = writeln!(o, "## Loop timing (from /status/<process>)\n");
    let _ = writeln!(
        o,
        "| process | windows | period (µs) | lateness p50 median (µs) | lateness p99 max (µs) | lateness max (µs) | compute p99 max (µs) | overruns |"
    );
    let _ = writeln!(o, "|---|---|---|---|---|---|---|---|");
    for (name, s) in &run.status {
        let mut p50: Vec<u64> = s.v.iter().map(|w| w.lateness_p50_ns).collect();
        p50.sort_unstable();
        let us = |ns: u64| ns as f64 * 1e-3;
        let _ = writeln!(
            o,
            "| {name} | {} | {:.0} | {:.1} | {:.1} | {:.1} | {:.1} | {} |",
            s.len(),
            us(s.v.last().map_or(0, |w| w.nominal_period_ns)),
            us(p50.get(p50.len() / 2).copied().unwrap_or(0)),
            us(s.v.iter().map(|w| w.lateness_p99_ns).max().unwrap_or(0)),
            us(s.v.iter().map(|w| w.lateness_max_ns).max().unwrap_or(0)),
            us(s.v.iter().map(|w| w.compute_p99_ns).max().unwrap_or(0)),
            s.v.last().map_or(0, |w| w.overruns)
        );
    }
    if clock == "lockstep" {
        let _ = writeln!(
            o,
            "\nLockstep runs have no wall-clock deadlines: lateness is only measured in \
             real-time runs; compute times are wall-clock."
        );
    }
    let _ = writeln!(o);

    // Channels.
    let recording = run.metadata.get("recording");
    let _ = writeln!(o, "## Channels\n");
    let _ = writeln!(o, "| topic | type | messages read | recorded / lost |");
    let _ = writeln!(o, "|---|---|---|---|");
    for c in &run.channels {
        let rec = recording
            .and_then(|r| r.get(&c.topic))
            .map_or("-".to_owned(), |v| v.replace(' ', " / "));
        let _ = writeln!(
            o,
            "| `{}` | `{}` | {} | {} |",
            c.topic, c.schema, c.messages, rec
        );
    }
    if !run.attachments.is_empty() {
        let names: Vec<String> = run
            .attachments
            .iter()
            .map(|a| format!("`{}`", a.name))
            .collect();
        let _ = writeln!(o, "\nAttachments: {}.", names.join(", "));
    }
    o
}

fn summary_from_metadata(o: &mut String, s: &Value) {
    let _ = writeln!(o, "## Summary (from the run's summary.json)\n");
    let task = &s["task"];
    if let Some(fail) = task.get("failure").filter(|v| !v.is_null()) {
        let _ = writeln!(o, "**Failure**: `{fail}`\n");
    }
    if let Some(segs) = task["segments"].as_array().filter(|a| !a.is_empty()) {
        let _ = writeln!(
            o,
            "| segment | max \\|d\\| (mm) | max \\|ρ\\| (mrad) | steady \\|d\\| (mm) | steady \\|ρ\\| (mrad) | γ_A | γ_H | feed-forward |"
        );
        let _ = writeln!(o, "|---|---|---|---|---|---|---|---|");
        for g in segs {
            let _ = writeln!(
                o,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                g["phase"].as_str().unwrap_or("?"),
                f(&g["max_pos_err_m"], 1e3, 3),
                f(&g["max_rot_err_rad"], 1e3, 2),
                f(&g["steady_pos_err_m"], 1e3, 4),
                f(&g["steady_rot_err_rad"], 1e3, 3),
                f(&g["gamma_a"], 1.0, 2),
                f(&g["gamma_h"], 1.0, 2),
                g["feed_forward"]
                    .as_bool()
                    .map_or("-", |b| if b { "on" } else { "off" })
            );
        }
        let _ = writeln!(o);
    }
    let plant = &s["plant"];
    let _ = writeln!(o, "| figure | value |\n|---|---|");
    let _ = writeln!(
        o,
        "| fingertip distance error RMS / max (µm) | {} / {} |",
        f(&task["distance_rms_m"], 1e6, 2),
        f(&task["distance_max_m"], 1e6, 2)
    );
    let _ = writeln!(
        o,
        "| final object error on the support (mm / mrad) | {} / {} |",
        f(&plant["final_pos_err_m"], 1e3, 3),
        f(&plant["final_rot_err_rad"], 1e3, 3)
    );
    let _ = writeln!(
        o,
        "| smallest friction margin (deg) | {} |",
        f(
            &plant["min_friction_margin_rad"],
            180.0 / std::f64::consts::PI,
            2
        )
    );
    let list = |v: &Value, scale: f64, digits: usize| {
        v.as_array().map_or("-".into(), |a| {
            a.iter()
                .map(|x| f(x, scale, digits))
                .collect::<Vec<_>>()
                .join(", ")
        })
    };
    let _ = writeln!(
        o,
        "| smallest tension T1-T4 per finger (N) | {} |",
        list(&plant["min_tension_t1_t4_n"], 1.0, 2)
    );
    let _ = writeln!(
        o,
        "| slip events per finger | {} |",
        list(&plant["slip_events"], 1.0, 0)
    );
    let _ = writeln!(
        o,
        "| largest arm joint speed / limit | {} |",
        f(&plant["max_arm_qdot_ratio"], 1.0, 3)
    );
    let _ = writeln!(
        o,
        "| simulated time (s) | {} |\n",
        f(&plant["sim_time_s"], 1.0, 3)
    );
}

fn summary_computed(o: &mut String, c: &Computed) {
    let _ = writeln!(
        o,
        "## Summary (computed from the recording: it has no summary metadata)\n"
    );
    if !c.tracking.is_empty() {
        let _ = writeln!(
            o,
            "| coordinated stretch | max \\|d\\| (mm) | max \\|ρ\\| (mrad) |\n|---|---|---|"
        );
        for (a, b, d, r) in &c.tracking {
            let _ = writeln!(o, "| {a:.3}-{b:.3} s | {:.3} | {:.2} |", d * 1e3, r * 1e3);
        }
        let _ = writeln!(o);
    }
    let _ = writeln!(o, "| figure | value |\n|---|---|");
    let _ = writeln!(
        o,
        "| fingertip distance error RMS / max (µm) | {} / {} |",
        opt(c.distance_rms_max.map(|x| x.0), 1e6, 2),
        opt(c.distance_rms_max.map(|x| x.1), 1e6, 2)
    );
    let _ = writeln!(
        o,
        "| final object error vs last reference (mm / mrad) | {} / {} |",
        opt(c.final_error.map(|x| x.0), 1e3, 3),
        opt(c.final_error.map(|x| x.1), 1e3, 3)
    );
    let _ = writeln!(
        o,
        "| smallest friction margin (deg) | {} |",
        opt(c.min_friction_margin, 180.0 / std::f64::consts::PI, 2)
    );
    let tensions: Vec<String> = (0..FINGERS)
        .map(|i| opt(c.min_tension_t1_t4[i], 1.0, 2))
        .collect();
    let _ = writeln!(
        o,
        "| smallest tension T1-T4 per finger (N) | {} |",
        tensions.join(", ")
    );
    let _ = writeln!(
        o,
        "| slip events per finger | {} |\n",
        c.slip_events.map_or("-".into(), |s| format!(
            "{}, {}, {}, {}",
            s[0], s[1], s[2], s[3]
        ))
    );
}

/// Per constant-velocity part: the thesis' ramp error against the measured steady error.
fn ramp_section(o: &mut String, run: &Run, phases: &[Phase]) {
    let segs = motion::ramp_segments(run, phases);
    let _ = writeln!(
        o,
        "## Ramp error on the constant-velocity parts (Figs. 5.2-5.5)\n"
    );
    if segs.is_empty() {
        let _ = writeln!(
            o,
            "No coordinated phase with a constant-velocity reference in this run.\n"
        );
        return;
    }
    let _ = writeln!(
        o,
        "While the reference moves at constant (v, ω), the thesis' law (no feed-forward of \
         q_a_dot) settles at e = -(v, ω)/(γ_A+γ_H) (4.32); feed-forward removes it. Steady: \
         the MLC's mean \\|d\\|, \\|ρ\\| over the last half of the constant-velocity part.\n"
    );
    let _ = writeln!(
        o,
        "| segment | constant part (s) | feed-forward | v (mm/s) | ω (mrad/s) | γ_A+γ_H (1/s) | v/γ (mm) | steady \\|d\\| (mm) | ω/γ (mrad) | steady \\|ρ\\| (mrad) |"
    );
    let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|---|");
    for g in &segs {
        let _ = writeln!(
            o,
            "| {} | {:.2}-{:.2} | {} | {:.2} | {:.1} | {:.2} | {:.3} | {:.3} | {:.2} | {:.2} |",
            g.phase,
            g.cv_start_s,
            g.cv_end_s,
            g.feed_forward.map_or("-", |b| if b { "on" } else { "off" }),
            g.speed_mps * 1e3,
            g.speed_radps * 1e3,
            g.gamma,
            g.ramp_pos_m() * 1e3,
            g.steady_pos_m * 1e3,
            g.ramp_rot_rad() * 1e3,
            g.steady_rot_rad * 1e3,
        );
    }
    let _ = writeln!(o);
}

/// Per coordinated phase: the arm's and the hand's parts of the object's motion.
fn share_section(o: &mut String, run: &Run, phases: &[Phase]) {
    let _ = writeln!(
        o,
        "## The arm's and the hand's parts of the object's motion (Fig. 5.10)\n"
    );
    if run.palm.is_empty() {
        let _ = writeln!(o, "No /arm/palm_state in the recording.\n");
        return;
    }
    let segs = motion::shares(run, phases);
    if segs.is_empty() {
        let _ = writeln!(
            o,
            "No coordinated phase that moves the object in this run.\n"
        );
        return;
    }
    let _ = writeln!(
        o,
        "From each phase's start, from {} and the palm pose (/arm/palm_state): the \
         object's motion about the commanded axis or along the commanded direction, the part \
         the palm carried (pT_b held) and the in-hand part (pT_b's change). The gains' share \
         is γ_H/(γ_A+γ_H) weighted over the motion, what (4.32) gives the hand when \
         q_b_H and q_b_A are in proportion to their gains.\n",
        motion::object_source(run).describe()
    );
    let _ = writeln!(
        o,
        "| segment | motion | commanded | object | palm (arm) | in the hand | hand share | γ_H/(γ_A+γ_H) | difference (points) |"
    );
    let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|");
    let row = |o: &mut String, phase: &str, what: &str, s: &Split, scale: f64, unit: &str| {
        let _ = writeln!(
            o,
            "| {phase} | {what} | {} {unit} | {} {unit} | {} {unit} | {} {unit} | {} % | {} % | {}{} |",
            fixed(s.commanded * scale, 2),
            fixed(s.total * scale, 2),
            fixed(s.palm * scale, 2),
            fixed(s.hand * scale, 2),
            fixed(100.0 * s.hand_share(), 1),
            fixed(100.0 * s.gain_share(), 1),
            if s.hand_share() >= s.gain_share() {
                "+"
            } else {
                ""
            },
            fixed(100.0 * (s.hand_share() - s.gain_share()), 1),
        );
    };
    for g in &segs {
        if let Some(s) = &g.rotation {
            row(
                o,
                &g.phase,
                "rotation",
                s,
                180.0 / std::f64::consts::PI,
                "°",
            );
        }
        if let Some(s) = &g.translation {
            row(o, &g.phase, "translation", s, 1e3, "mm");
        }
    }
    let _ = writeln!(o);
}
