//! Expectations: rules, the last match winning, bounds inclusive, cases by label.

use handarm_sweep::classify::Verdict;
use handarm_sweep::config::AxisValue;
use handarm_sweep::expand::expand;
use handarm_sweep::expect::{Cond, Expect, Rule, expected};

use crate::common::{HEAD, fixture, parse};

fn num(x: f64) -> AxisValue {
    AxisValue::Value(toml::Value::Float(x))
}

#[test]
fn the_last_matching_rule_wins_and_bounds_are_inclusive() {
    let rules = vec![
        Rule {
            conds: vec![],
            expect: Expect::Refused,
        },
        Rule {
            conds: vec![(
                "mu".into(),
                Cond {
                    min: Some(0.4),
                    max: None,
                    is: None,
                },
            )],
            expect: Expect::Ok,
        },
        Rule {
            conds: vec![
                (
                    "mass".into(),
                    Cond {
                        min: None,
                        max: Some(0.2),
                        is: None,
                    },
                ),
                (
                    "mu".into(),
                    Cond {
                        min: Some(0.8),
                        max: Some(0.8),
                        is: None,
                    },
                ),
            ],
            expect: Expect::Failed,
        },
    ];
    let at = |mu: f64, mass: f64| {
        let (a, b) = (num(mu), num(mass));
        expected(&rules, &[("mu", &a), ("mass", &b)])
    };
    assert_eq!(at(0.3, 0.1), Expect::Refused);
    assert_eq!(at(0.4, 0.1), Expect::Ok);
    assert_eq!(at(0.8, 0.2), Expect::Failed);
    assert_eq!(at(0.8, 0.3), Expect::Ok);
    assert_eq!(expected(&[], &[]), Expect::OkOrRefused);
}

#[test]
fn case_axes_match_by_label_and_integers_equal_floats() {
    let cyl = Cond {
        min: None,
        max: None,
        is: Some(toml::Value::String("cylinder".into())),
    };
    assert!(cyl.matches(&AxisValue::Case("cylinder".into())));
    assert!(!cyl.matches(&AxisValue::Case("sphere".into())));
    let one = Cond {
        min: None,
        max: None,
        is: Some(toml::Value::Integer(1)),
    };
    assert!(one.matches(&num(1.0)));
    let lo = Cond {
        min: Some(1.0),
        max: None,
        is: None,
    };
    assert!(!lo.matches(&AxisValue::Value(toml::Value::String("x".into()))));
}

#[test]
fn verdicts_are_admitted_by_their_expectations_only() {
    use Verdict::*;
    let table = [
        (Expect::Ok, [true, false, false, false]),
        (Expect::Refused, [false, true, false, false]),
        (Expect::OkOrRefused, [true, true, false, false]),
        (Expect::Failed, [false, false, true, false]),
    ];
    for (e, admits) in table {
        for (v, want) in [Ok, Refused, Failed, Error].into_iter().zip(admits) {
            assert_eq!(e.admits(v), want, "{e:?} {v:?}");
        }
    }
}

#[test]
fn a_sweep_files_rules_give_each_run_its_expectation() {
    let d = fixture("expect-file");
    let text = format!(
        r#"{HEAD}
expect = [{{ expect = "failed" }}]
[[matrix]]
[[matrix.axis]]
name = "mu"
values = [0.3, 0.4, 0.6]
set = ["scene.object.mu"]
[[matrix.axis]]
name = "shape"
cases = [{{ label = "cube", set = {{ "scene.object.size.0" = 0.05 }} }}, {{ label = "cylinder", set = {{ "scene.object.shape" = "cylinder" }} }}]
[[matrix.expect]]
where = {{ mu = {{ min = 0.4 }} }}
expect = "ok"
[[matrix.expect]]
where = {{ mu = {{ max = 0.4 }}, shape = "cylinder" }}
expect = "refused"
"#
    );
    let runs = expand(&parse(&d, "s.toml", &text).unwrap());
    let got: Vec<(&str, Expect)> = runs.iter().map(|r| (r.label.as_str(), r.expect)).collect();
    assert_eq!(
        got,
        [
            ("mu=0.3 shape=cube", Expect::Failed),
            ("mu=0.3 shape=cylinder", Expect::Refused),
            ("mu=0.4 shape=cube", Expect::Ok),
            ("mu=0.4 shape=cylinder", Expect::Refused),
            ("mu=0.6 shape=cube", Expect::Ok),
            ("mu=0.6 shape=cylinder", Expect::Ok),
        ]
    );
}
