//! The success maps, drawn to a temp dir; and the report that shows them.

use handarm_sweep::classify::Verdict;
use handarm_sweep::expand::expand;
use handarm_sweep::expect::Expect;
use handarm_sweep::map::{Cell, Map, MapAxis, draw};
use handarm_sweep::outputs::SweepInfo;
use handarm_sweep::report::{maps, markdown};

use crate::common::{HEAD, MU_MASS, fixture, parse, tmp};
use crate::outputs::record;

fn axis(name: &str, labels: &[&str]) -> MapAxis {
    MapAxis {
        name: name.into(),
        labels: labels.iter().map(|s| s.to_string()).collect(),
    }
}

fn cell(x: usize, y: usize, verdict: Verdict, expected: Expect, margin: Option<f64>) -> Cell {
    Cell {
        x,
        y,
        verdict,
        expected,
        margin,
    }
}

#[test]
fn a_two_axis_map_is_drawn_to_png_and_svg_with_its_labels() {
    let d = tmp("map2");
    let m = Map {
        stem: "map-friction".into(),
        title: "robustness: friction-mass (mu x mass)".into(),
        x: axis("mu", &["0.3", "0.6"]),
        y: Some(axis("mass", &["0.05", "0.2"])),
        cells: vec![
            cell(0, 0, Verdict::Refused, Expect::OkOrRefused, None),
            cell(0, 1, Verdict::Error, Expect::OkOrRefused, None),
            cell(1, 0, Verdict::Ok, Expect::Ok, Some(0.0497)),
            cell(1, 1, Verdict::Failed, Expect::Ok, Some(-0.01)),
        ],
    };
    let [png, svg] = draw(&m, &d).unwrap();
    assert!(png.ends_with("map-friction.png") && svg.ends_with("map-friction.svg"));
    let bytes = std::fs::read(&png).unwrap();
    assert!(
        bytes.len() > 1000 && bytes.starts_with(b"\x89PNG"),
        "{}",
        bytes.len()
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in [
        "mu",
        "mass",
        "0.05",
        "0.6",
        "friction-mass",
        "0.050 rad",
        "refused",
        "expected ok",
        "not the expected verdict",
    ] {
        assert!(text.contains(label), "the SVG should show {label:?}");
    }
}

#[test]
fn a_one_axis_map_is_a_row_of_cells() {
    let d = tmp("map1");
    let m = Map {
        stem: "map-shapes".into(),
        title: "shapes".into(),
        x: axis("object", &["cube 4 cm", "cylinder r3 h8", "sphere r3.5"]),
        y: None,
        cells: vec![
            cell(0, 0, Verdict::Ok, Expect::Ok, Some(0.1)),
            cell(2, 0, Verdict::Ok, Expect::Ok, None),
        ],
    };
    let (w, h) = m.size();
    assert!(w > h, "{w} x {h}");
    let [png, svg] = draw(&m, &d).unwrap();
    assert!(std::fs::metadata(png).unwrap().len() > 0);
    let text = std::fs::read_to_string(svg).unwrap();
    assert!(text.contains("cylinder r3 h8") && text.contains("sphere r3.5"));
}

#[test]
fn the_report_lists_mismatches_first_and_shows_the_maps_and_grid() {
    let d = fixture("report");
    let s = parse(&d, "s.toml", &format!("{HEAD}{MU_MASS}")).unwrap();
    let runs = expand(&s);
    let mut recs: Vec<_> = runs
        .iter()
        .map(|r| {
            let mut rec = record(r.index, 0.0, Verdict::Ok, r.expect, "");
            rec.matrix = "main".into();
            rec.label = r.label.clone();
            rec.coords = r.coords.clone();
            rec.values = r.values.clone();
            rec
        })
        .collect();
    recs[1].verdict = Verdict::Failed;
    recs[1].matched = false;
    recs[1].text = "task: phase lift grasp_lost".into();
    let ms = maps(&s, &recs);
    assert_eq!(ms.len(), 1);
    assert_eq!(ms[0].cells.len(), 6);
    assert_eq!(ms[0].cells[1].y, 1);
    let info = SweepInfo {
        sweep_file: "s.toml".into(),
        launch: "l.toml".into(),
        planned: 6,
        interrupted: false,
        wall_s: 90.0,
    };
    let md = markdown(&s, &info, &recs, &["map-main".into()]);
    let mism = md.find("## Not as expected: 1").unwrap();
    let matrix = md.find("## Matrix main (mu x mass)").unwrap();
    assert!(mism < matrix, "{md}");
    assert!(
        md.contains(
            "| 2 | main | mu=0.3 mass=0.2 | ok_or_refused | failed | task: phase lift grasp_lost |"
        ),
        "{md}"
    );
    assert!(md.contains("![success map of main](map-main.png)"), "{md}");
    assert!(md.contains("| mass \\ mu | 0.3 | 0.6 | 1 |"), "{md}");
    assert!(md.contains("| 0.2 | failed (!) | ok | ok |"), "{md}");
    assert!(md.contains("6 of 6 runs finished in 1m30s"), "{md}");
}
