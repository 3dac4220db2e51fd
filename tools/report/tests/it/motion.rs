//! The ramp error and the hand's share of the motion (Figs. 5.2-5.5, 5.10) on the motion
//! fixture, whose MLC error is the thesis' ramp error (or zero) and whose palm carries a
//! known fraction of the object's motion.

use crate::common::{
    BLEND_S, LIFT_SPEED, MOTION_GAINS, Motion, ROTATE_SPEED, scratch, write_motion_fixture,
};
use handarm_report::{analysis, data, motion};

fn read(name: &str, m: Motion) -> (std::path::PathBuf, data::Run) {
    let dir = scratch(name);
    let rec = dir.join("run.mcap");
    write_motion_fixture(&rec, m);
    let run = data::read_run(&rec).unwrap();
    (dir, run)
}

fn report_md(dir: &std::path::Path, run: &data::Run) -> String {
    let w = handarm_report::write_report(run, &dir.join("out")).unwrap();
    std::fs::read_to_string(w.report).unwrap()
}

fn gamma(seg: usize) -> f64 {
    MOTION_GAINS[seg][0] + MOTION_GAINS[seg][1]
}

#[test]
fn without_feed_forward_the_steady_error_is_the_ramp_error_v_over_gamma() {
    let (dir, run) = read(
        "ramp-off",
        Motion {
            feed_forward: false,
            hand: [0.125, 0.25],
            palm_state: true,
        },
    );
    let phases = analysis::phases(&run);
    let segs = motion::ramp_segments(&run, &phases);
    assert_eq!(
        segs.iter().map(|g| g.phase.as_str()).collect::<Vec<_>>(),
        ["lift", "rotate"]
    );
    let (lift, rotate) = (&segs[0], &segs[1]);
    // the constant parts lie between the blends
    for (g, start) in [(lift, 2.0), (rotate, 5.0)] {
        assert!(
            (g.cv_start_s - (start + BLEND_S)).abs() < 0.05
                && (g.cv_end_s - (start + 3.0 - BLEND_S)).abs() < 0.05,
            "{g:?}"
        );
        assert_eq!(g.feed_forward, Some(false));
    }
    assert!((lift.speed_mps - LIFT_SPEED).abs() < 1e-9, "{lift:?}");
    assert!(lift.speed_radps.abs() < 1e-9);
    assert!((lift.gamma - gamma(0)).abs() < 1e-12);
    assert!((lift.ramp_pos_m() - LIFT_SPEED / gamma(0)).abs() < 1e-9);
    // the constant part may take in a sample at the edge of a blend (0.1 % slower)
    assert!(
        (lift.steady_pos_m - LIFT_SPEED / gamma(0)).abs() < 1e-4 * LIFT_SPEED / gamma(0),
        "{lift:?}"
    );
    assert!(
        (rotate.speed_radps - ROTATE_SPEED).abs() < 1e-9,
        "{rotate:?}"
    );
    assert!((rotate.ramp_rot_rad() - ROTATE_SPEED / gamma(1)).abs() < 1e-9);
    assert!(
        (rotate.steady_rot_rad - ROTATE_SPEED / gamma(1)).abs() < 1e-4 * ROTATE_SPEED / gamma(1),
        "{rotate:?}"
    );
    assert!(rotate.steady_pos_m.abs() < 1e-12);

    let md = report_md(&dir, &run);
    assert!(
        md.contains("## Ramp error on the constant-velocity parts"),
        "{md}"
    );
    // lift: 20 mm/s at gamma 4: 5 mm analytic and measured; rotate: 200 mrad/s: 50 mrad
    assert!(
        md.contains("| off | 20.00 | 0.0 | 4.00 | 5.000 | 5.000 | 0.00 | 0.00 |"),
        "{md}"
    );
    assert!(
        md.contains("| off | 0.00 | 200.0 | 4.00 | 0.000 | 0.000 | 50.00 | 50.00 |"),
        "{md}"
    );
    let svg = std::fs::read_to_string(dir.join("out").join("ramp_error.svg")).unwrap();
    assert!(
        svg.contains("ramp error v/γ") && svg.contains("ramp error ω/γ"),
        "the analytic lines are drawn"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn with_feed_forward_the_steady_error_is_zero_under_the_same_analytic_line() {
    let (dir, run) = read(
        "ramp-on",
        Motion {
            feed_forward: true,
            hand: [0.125, 0.25],
            palm_state: true,
        },
    );
    let segs = motion::ramp_segments(&run, &analysis::phases(&run));
    assert_eq!(segs.len(), 2);
    assert!(segs[0].steady_pos_m.abs() < 1e-12 && segs[1].steady_rot_rad.abs() < 1e-12);
    assert!((segs[0].ramp_pos_m() - LIFT_SPEED / gamma(0)).abs() < 1e-9);
    assert!(segs.iter().all(|g| g.feed_forward == Some(true)));
    let md = report_md(&dir, &run);
    assert!(
        md.contains("| on | 20.00 | 0.0 | 4.00 | 5.000 | 0.000 |"),
        "{md}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_hand_share_is_the_in_hand_part_of_the_object_motion() {
    for (name, hand, ff) in [
        ("share-gains", [0.125, 0.25], true),
        ("share-other", [0.4, 0.0], true),
        ("share-lag", [0.125, 0.25], false),
    ] {
        let (dir, run) = read(
            name,
            Motion {
                feed_forward: ff,
                hand,
                palm_state: true,
            },
        );
        let segs = motion::shares(&run, &analysis::phases(&run));
        assert_eq!(
            segs.iter().map(|g| g.phase.as_str()).collect::<Vec<_>>(),
            ["lift", "rotate"],
            "{name}"
        );
        let lift = segs[0].translation.as_ref().expect("lift translates");
        assert!(segs[0].rotation.is_none(), "{name}: lift does not rotate");
        let rotate = segs[1].rotation.as_ref().expect("rotate rotates");
        assert!(
            segs[1].translation.is_none(),
            "{name}: rotate does not translate"
        );
        // 5 cm and 0.5 rad commanded; the object gets there (its error is zero at the end)
        assert!(
            (lift.commanded - 0.05).abs() < 1e-6,
            "{name}: {}",
            lift.commanded
        );
        assert!((rotate.commanded - 0.5).abs() < 1e-6, "{name}");
        for (s, h, g) in [(lift, hand[0], 0), (rotate, hand[1], 1)] {
            assert!(
                (s.hand_share() - h).abs() < 1e-6,
                "{name}: hand share {} vs {h}",
                s.hand_share()
            );
            assert!(
                (s.palm + s.hand - s.total).abs() < 1e-9 * s.total.abs().max(1.0),
                "{name}: the parts add up"
            );
            let gain_share = MOTION_GAINS[g][0] / gamma(g);
            assert!(
                (s.gain_share() - gain_share).abs() < 1e-9,
                "{name}: gain share {} vs {gain_share}",
                s.gain_share()
            );
        }
        let md = report_md(&dir, &run);
        assert!(md.contains("## The arm's and the hand's parts"), "{md}");
        if name == "share-other" {
            // lift: 40 % in the hand against the gains' 12.5 %; rotate: none against 25 %
            assert!(
                md.contains("| lift | translation | 50.00 mm |")
                    && md.contains("| 40.0 % | 12.5 % | +27.5 |"),
                "{md}"
            );
            assert!(
                md.contains("| rotate | rotation | 28.65 ° |")
                    && md.contains("| 0.0 % | 25.0 % | -25.0 |"),
                "{md}"
            );
        }
        let svg = std::fs::read_to_string(dir.join("out").join("hand_arm_share.svg")).unwrap();
        assert!(
            svg.contains("in the hand") && svg.contains("γ_H/(γ_A+γ_H)"),
            "{name}: the share figure"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn without_palm_state_the_shares_are_left_out_and_said_so() {
    let (dir, run) = read(
        "share-nopalm",
        Motion {
            feed_forward: false,
            hand: [0.125, 0.25],
            palm_state: false,
        },
    );
    assert!(motion::shares(&run, &analysis::phases(&run)).is_empty());
    let md = report_md(&dir, &run);
    assert!(md.contains("No /arm/palm_state in the recording."), "{md}");
    let svg = std::fs::read_to_string(dir.join("out").join("hand_arm_share.svg")).unwrap();
    assert!(svg.contains("no /arm/palm_state in the recording"));
    // the ramp error needs only /task/state
    assert_eq!(
        motion::ramp_segments(&run, &analysis::phases(&run)).len(),
        2
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
