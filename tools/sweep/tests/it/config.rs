//! Sweep files: what parses, and every error naming the file, the field and the value.

use handarm_sweep::config::AxisValue;
use handarm_sweep::expect::Expect;

use crate::common::{HEAD, MU_MASS, fixture, parse, parse_err};

#[test]
fn a_sweep_of_top_level_axes_is_one_matrix_named_main() {
    let d = fixture("cfg-main");
    let s = parse(&d, "s.toml", &format!("{HEAD}{MU_MASS}")).unwrap();
    assert_eq!(s.matrices.len(), 1);
    let m = &s.matrices[0];
    assert_eq!(m.name, "main");
    assert_eq!(
        m.axes.iter().map(|a| a.name.as_str()).collect::<Vec<_>>(),
        ["mu", "mass"]
    );
    assert_eq!(m.axes[1].points[1].sets.len(), 2);
    assert_eq!(m.axes[1].points[1].sets[1].target, "task.object.mass");
    assert_eq!(s.stem, "s");
    assert!(
        s.launch.ends_with("sweeps/../launch/base.toml"),
        "{}",
        s.launch.display()
    );
}

#[test]
fn matrices_carry_their_fixed_settings_cases_and_rules() {
    let d = fixture("cfg-matrix");
    let text = format!(
        r#"{HEAD}
expect = "ok_or_refused"
set = {{ "scene.sim.seed" = 7, "scene.object.mu" = 0.5 }}

[[matrix]]
name = "a"
[[matrix.axis]]
name = "mass"
values = [0.05, 0.2]
set = ["scene.object.mass"]
[[matrix.expect]]
where = {{ mass = {{ max = 0.1 }} }}
expect = "ok"

[[matrix]]
set = {{ scene.object.mu = 0.6 }}
expect = "failed"
[[matrix.axis]]
name = "shape"
cases = [
  {{ label = "cube 4 cm", set = {{ "scene.object.size" = [0.04, 0.04, 0.04] }} }},
  {{ label = "cylinder", set = {{ "scene.object.shape" = "cylinder", "scene.object.radius" = 0.03 }} }},
]
"#
    );
    let s = parse(&d, "s.toml", &text).unwrap();
    let (a, b) = (&s.matrices[0], &s.matrices[1]);
    assert_eq!(b.name, "matrix2");
    // the sweep's set in both; the matrix's own mu (an unquoted dotted key) replaces it
    assert_eq!(a.fixed.len(), 2);
    let mu = b
        .fixed
        .iter()
        .find(|f| f.target == "scene.object.mu")
        .unwrap();
    assert_eq!(mu.value, toml::Value::Float(0.6));
    assert_eq!(b.fixed.len(), 2);
    assert_eq!(
        b.axes[0].points[1].value,
        AxisValue::Case("cylinder".into())
    );
    assert_eq!(b.axes[0].points[1].sets.len(), 2);
    // the sweep's rule first, then the matrix's
    assert_eq!(a.rules.len(), 2);
    assert_eq!(a.rules[0].expect, Expect::OkOrRefused);
    assert_eq!(a.rules[1].expect, Expect::Ok);
    assert_eq!(b.rules.last().unwrap().expect, Expect::Failed);
}

fn check(text: &str, wants: &[&str]) {
    let d = fixture("cfg-err");
    let msg = parse_err(&d, &format!("{HEAD}{text}"));
    assert!(
        msg.contains("bad.toml"),
        "{msg:?} should name the sweep file"
    );
    for w in wants {
        assert!(msg.contains(w), "{msg:?} should say {w:?}");
    }
}

#[test]
fn unknown_fields_are_refused_wherever_they_are() {
    check(
        &format!("lanch = \"x\"\n{MU_MASS}"),
        &["unknown field", "lanch"],
    );
    check(
        &MU_MASS.replace("values =", "valuez ="),
        &["unknown field", "valuez"],
    );
    check(
        "[[axis]]\nname = \"s\"\ncases = [{ label = \"a\", set = { \"scene.object.mu\" = 1 }, colour = 2 }]\n",
        &["unknown field", "colour"],
    );
    check(
        &format!("{MU_MASS}\n[[expect]]\nexpect = \"ok\"\nwhen = {{ mu = 1 }}\n"),
        &[
            "expect[0].when",
            "unknown field",
            "a rule has `where` and `expect`",
        ],
    );
    check(
        &format!("{MU_MASS}\n[[expect]]\nexpect = \"ok\"\nwhere = {{ mu = {{ minimum = 1 }} }}\n"),
        &["expect[0].where.mu.minimum", "unknown field"],
    );
}

#[test]
fn a_bad_expect_names_the_allowed_values() {
    check(
        &format!("expect = \"okay\"\n{MU_MASS}"),
        &[
            "expect = \"okay\"",
            "\"ok\", \"refused\", \"ok_or_refused\", \"failed\"",
        ],
    );
    check(
        &format!("{MU_MASS}\n[[expect]]\nexpect = \"pass\"\n"),
        &["expect[0].expect = \"pass\"", "ok_or_refused"],
    );
    check(
        &format!("{MU_MASS}\n[[expect]]\nwhere = {{ mu = 1.0 }}\n"),
        &["expect[0].expect = missing"],
    );
    check(&format!("expect = 3\n{MU_MASS}"), &["expect = 3", "a word"]);
}

#[test]
fn a_rule_must_fit_the_axes_it_names() {
    check(
        &format!("{MU_MASS}\n[[expect]]\nwhere = {{ muu = {{ min = 0.4 }} }}\nexpect = \"ok\"\n"),
        &[
            "expect[0].where.muu",
            "axis \"muu\"",
            "no such axis",
            "mu, mass",
        ],
    );
    check(
        &format!("{MU_MASS}\n[[expect]]\nwhere = {{ mu = {{ is = 0.7 }} }}\nexpect = \"ok\"\n"),
        &[
            "where.mu.is = 0.7",
            "not a value of axis \"mu\"",
            "0.3, 0.6, 1",
        ],
    );
    check(
        "[[axis]]\nname = \"shape\"\ncases = [{ label = \"a\", set = { \"scene.object.mu\" = 1 } }]\n[[expect]]\nwhere = { shape = { min = 1 } }\nexpect = \"ok\"\n",
        &["min/max on axis \"shape\"", "all numbers"],
    );
    check(
        &format!(
            "{MU_MASS}\n[[expect]]\nwhere = {{ mu = {{ min = 0.4, is = 0.6 }} }}\nexpect = \"ok\"\n"
        ),
        &["not both"],
    );
}

#[test]
fn bad_targets_and_values_are_named() {
    check(
        &MU_MASS.replace("\"scene.object.mu\"", "\"mu\""),
        &["axis[0].set[0] = \"mu\"", "<file name>.<toml path>"],
    );
    check(
        &MU_MASS.replace("\"scene.object.mu\"", "\"scene..mu\""),
        &["\"scene..mu\""],
    );
    check(
        &MU_MASS.replace("[0.3, 0.6, 1.0]", "[]"),
        &["axis[0].values = []", "at least one value"],
    );
    check(
        &MU_MASS.replace("[0.3, 0.6, 1.0]", "[0.3, 0.3]"),
        &["axis[0].values[1] = 0.3", "must differ"],
    );
    check(
        &MU_MASS.replace("[0.3, 0.6, 1.0]", "[0.3, { a = 1 }]"),
        &["axis[0].values[1]", "a number, a string"],
    );
    check(
        &MU_MASS.replace("set = [\"scene.object.mu\"]\n", ""),
        &["axis[0].set = []", "needs set"],
    );
    check(
        &MU_MASS.replace("name = \"mass\"", "name = \"mu\""),
        &["axis[1].name = \"mu\"", "unique"],
    );
    check(
        &MU_MASS.replace("name = \"mass\"", "name = \"m a s s\""),
        &["axis[1].name", "ASCII letters"],
    );
    check(
        &MU_MASS.replace("values = [0.05, 0.2]", "values = [0.05, 0.2]\ncases = []"),
        &["values and cases", "not both"],
    );
}

#[test]
fn two_settings_of_one_key_are_refused() {
    check(
        &MU_MASS.replace(
            "[\"scene.object.mass\", \"task.object.mass\"]",
            "[\"scene.object.mu\"]",
        ),
        &[
            "\"scene.object.mu\" and \"scene.object.mu\"",
            "axis \"mu\" and axis \"mass\"",
        ],
    );
    check(
        &format!("set = {{ \"scene.object\" = 1 }}\n{MU_MASS}"),
        &[
            "\"scene.object\" and \"scene.object.mu\"",
            "the fixed settings (set) and axis \"mu\"",
        ],
    );
}

#[test]
fn one_axis_may_not_write_a_key_and_a_part_of_it() {
    check(
        &MU_MASS.replace(
            "[\"scene.object.mu\"]",
            "[\"scene.object.size\", \"scene.object.size.0\"]",
        ),
        &[
            "\"scene.object.size\" and \"scene.object.size.0\"",
            "axis \"mu\" write the same key",
        ],
    );
}

#[test]
fn a_case_may_not_set_and_unset_one_key() {
    check(
        "[[axis]]\nname = \"s\"\ncases = [{ label = \"a\", set = { \"scene.object.size.0\" = 1 }, unset = [\"scene.object.size\"] }]\n",
        &[
            "axis[0].cases[0].unset[0] = \"scene.object.size\"",
            "also sets \"scene.object.size.0\"",
        ],
    );
    check(
        "[[axis]]\nname = \"s\"\ncases = [{ label = \"a\" }]\n",
        &["axis[0].cases[0].set", "at least one target"],
    );
}

#[test]
fn the_matrix_form_and_the_axis_form_do_not_mix() {
    check(
        &format!(
            "{MU_MASS}\n[[matrix]]\n[[matrix.axis]]\nname = \"x\"\nvalues = [1]\nset = [\"scene.sim.seed\"]\n"
        ),
        &["either top-level [[axis]]", "not both"],
    );
    check("", &["axis = none", "at least one [[axis]]"]);
    check("[[matrix]]\nname = \"m\"\n", &["matrix[0].axis = none"]);
}
