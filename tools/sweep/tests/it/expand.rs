//! The cartesian expansion: count, order, labels, folder names, settings, expectations; and
//! the shipped robustness sweep.

use std::path::Path;

use handarm_sweep::config::Sweep;
use handarm_sweep::expand::{expand, slugify};
use handarm_sweep::expect::Expect;

use crate::common::{HEAD, MU_MASS, fixture, parse};

#[test]
fn a_matrix_is_the_cartesian_product_first_axis_slowest() {
    let d = fixture("exp-product");
    let s = parse(&d, "s.toml", &format!("{HEAD}{MU_MASS}")).unwrap();
    let runs = expand(&s);
    assert_eq!(runs.len(), 6);
    let labels: Vec<&str> = runs.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "mu=0.3 mass=0.05",
            "mu=0.3 mass=0.2",
            "mu=0.6 mass=0.05",
            "mu=0.6 mass=0.2",
            "mu=1 mass=0.05",
            "mu=1 mass=0.2"
        ]
    );
    assert_eq!(runs[3].coords, [1, 1]);
    assert_eq!(runs[3].index, 4);
    assert_eq!(runs[3].slug, "004-mu0.6-mass0.2");
    let targets: Vec<(&str, String)> = runs[3]
        .sets
        .iter()
        .map(|s| (s.target.as_str(), s.value.to_string()))
        .collect();
    assert_eq!(
        targets,
        [
            ("scene.object.mu", "0.6".to_owned()),
            ("scene.object.mass", "0.2".to_owned()),
            ("task.object.mass", "0.2".to_owned())
        ]
    );
}

#[test]
fn runs_of_several_matrices_are_numbered_across_the_sweep() {
    let d = fixture("exp-matrices");
    let text = format!(
        r#"{HEAD}
[[matrix]]
name = "one"
[[matrix.axis]]
name = "mu"
values = [0.3, 0.6]
set = ["scene.object.mu"]

[[matrix]]
name = "two"
set = {{ "scene.object.mu" = 0.6 }}
[[matrix.axis]]
name = "size"
values = [[0.04, 0.04, 0.04], [0.05, 0.06, 0.07]]
set = ["scene.object.size"]
[[matrix.axis]]
name = "shape"
cases = [{{ label = "cylinder r3 h8", set = {{ "scene.object.shape" = "cylinder" }} }}]
"#
    );
    let runs = expand(&parse(&d, "s.toml", &text).unwrap());
    assert_eq!(runs.len(), 4);
    assert_eq!(
        runs.iter().map(|r| r.matrix).collect::<Vec<_>>(),
        [0, 0, 1, 1]
    );
    assert_eq!(runs[3].index, 4);
    assert_eq!(
        runs[3].label,
        "size=[0.05, 0.06, 0.07] shape=cylinder r3 h8"
    );
    assert_eq!(runs[3].slug, "004-size0.05x0.06x0.07-cylinder-r3-h8");
    // the fixed setting first, then each axis's
    assert_eq!(runs[3].sets[0].target, "scene.object.mu");
    assert_eq!(runs[3].sets[2].target, "scene.object.shape");
}

#[test]
fn a_negative_value_keeps_its_sign_in_the_run_folder() {
    let d = fixture("exp-sign");
    let text = format!(
        "{HEAD}[[matrix]]\nname = \"m\"\n[[matrix.axis]]\nname = \"x\"\n\
         values = [-0.4, 0.4]\nset = [\"scene.object.mass\"]\n"
    );
    let runs = expand(&parse(&d, "s.toml", &text).unwrap());
    assert_eq!(runs[0].slug, "001-xm0.4");
    assert_eq!(runs[1].slug, "002-x0.4");
}

#[test]
fn slugs_keep_only_file_name_characters() {
    assert_eq!(slugify("box 5x6x7 cm"), "box-5x6x7-cm");
    assert_eq!(slugify("  a//b  "), "a-b");
    assert_eq!(slugify("r=3.5"), "r-3.5");
}

#[test]
fn the_shipped_robustness_sweep_expands_to_24_7_and_12_runs() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps/robustness.toml");
    let s = Sweep::load(&path).unwrap();
    assert_eq!(s.matrices.len(), 3);
    let runs = expand(&s);
    let first: Vec<_> = runs.iter().filter(|r| r.matrix == 0).collect();
    let second: Vec<_> = runs.iter().filter(|r| r.matrix == 1).collect();
    let third: Vec<_> = runs.iter().filter(|r| r.matrix == 2).collect();
    assert_eq!((first.len(), second.len(), third.len()), (24, 7, 12));
    // the poses: ok turned 0 to 0.4 rad (3 yaws at 2 places), refused or ok elsewhere
    assert_eq!(third.iter().filter(|r| r.expect == Expect::Ok).count(), 6);
    assert!(
        third
            .iter()
            .filter(|r| r.label.starts_with("yaw=-"))
            .all(|r| r.expect == Expect::OkOrRefused)
    );
    // ok where mu >= 0.4 and mass <= 0.2: 5 x 3 cells
    let ok: Vec<&str> = first
        .iter()
        .filter(|r| r.expect == Expect::Ok)
        .map(|r| r.label.as_str())
        .collect();
    assert_eq!(ok.len(), 15, "{ok:?}");
    assert!(ok.contains(&"mu=0.4 mass=0.2") && !ok.contains(&"mu=0.3 mass=0.05"));
    assert!(
        first
            .iter()
            .filter(|r| r.expect != Expect::Ok)
            .all(|r| r.expect == Expect::OkOrRefused)
    );
    assert!(second.iter().all(|r| r.expect == Expect::Ok));
    // each value goes to the world and to the controller's prior (after the sweep-wide
    // ground damping)
    let targets: Vec<&str> = first[0].sets.iter().map(|s| s.target.as_str()).collect();
    assert_eq!(
        targets,
        [
            "scene.contact.ground_damping",
            "scene.object.mu",
            "task.grasp.mu",
            "scene.object.mass",
            "task.object.mass"
        ]
    );
    assert!(second.iter().all(|r| {
        r.sets
            .iter()
            .any(|s| s.target == "task.grasp.mu" && s.value.as_float() == Some(0.6))
    }));
}

#[test]
fn the_crate_docs_example_is_a_valid_sweep_file() {
    let docs = include_str!("../../src/lib.rs");
    let start = docs.find("//! ```toml\n").unwrap() + "//! ```toml\n".len();
    let end = start + docs[start..].find("//! ```\n").unwrap();
    let text: String = docs[start..end]
        .lines()
        .map(|l| l.strip_prefix("//! ").or(l.strip_prefix("//!")).unwrap())
        .map(|l| format!("{l}\n"))
        .collect();
    let s = Sweep::parse(Path::new("sweeps/example.toml"), &text).unwrap();
    let runs = expand(&s);
    assert_eq!(runs.len(), 3 * 3 + 2);
    assert_eq!(runs[10].unset.len(), 2);
    assert_eq!(runs[0].sets[0].target, "scene.sim.seed");
}
