//! Validation errors: each is produced by a broken copy of a shipped file, written to a
//! unique temporary folder (removed afterwards).

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::{HandArm, ModelError, shipped_toml, shipped_urdf};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A temporary copy of the shipped pair, removed on drop.
struct Copy {
    dir: PathBuf,
    urdf: PathBuf,
    toml: PathBuf,
}

impl Drop for Copy {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Copies the shipped files, replacing the first occurrence of `from` by `to` in the URDF
/// (`in_urdf`) or the TOML; panics if `from` is not there (the test would be vacuous).
fn broken(in_urdf: bool, from: &str, to: &str) -> Copy {
    let dir = std::env::temp_dir().join(format!(
        "handarm-model-test-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::SeqCst)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let mut u = std::fs::read_to_string(shipped_urdf()).unwrap();
    let mut t = std::fs::read_to_string(shipped_toml()).unwrap();
    let target = if in_urdf { &mut u } else { &mut t };
    assert!(target.contains(from), "`{from}` not in the shipped file");
    *target = target.replacen(from, to, 1);
    let c = Copy {
        urdf: dir.join("handarm.urdf"),
        toml: dir.join("handarm.toml"),
        dir,
    };
    std::fs::write(&c.urdf, u).unwrap();
    std::fs::write(&c.toml, t).unwrap();
    c
}

fn load(c: &Copy) -> ModelError {
    match HandArm::load(&c.urdf, &c.toml) {
        Ok(_) => panic!("the broken copy loaded"),
        Err(e) => e,
    }
}

#[test]
fn unbroken_copy_loads() {
    // the harness itself: a copy with a no-op change loads
    let c = broken(true, "<robot name=\"handarm\">", "<robot name=\"handarm\">");
    HandArm::load(&c.urdf, &c.toml).unwrap();
}

#[test]
fn missing_chain() {
    let c = broken(
        true,
        "<parent link=\"ring_link4\"/>",
        "<parent link=\"base_link\"/>",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::MissingChain { chain, from, to, .. }
            if chain == "finger ring" && from == "palm" && to == "ring_tip"),
        "{e:?}"
    );
    assert!(e.to_string().contains(&c.urdf.display().to_string()), "{e}");
}

#[test]
fn missing_link_named_by_the_toml() {
    let c = broken(false, "tip = \"middle_tip\"", "tip = \"middle_tipp\"");
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::MissingLink { link, .. } if link == "middle_tipp"),
        "{e:?}"
    );
}

#[test]
fn wrong_joint_count_for_a_finger() {
    let c = broken(
        true,
        "<joint name=\"index_joint3\" type=\"revolute\">",
        "<joint name=\"index_joint3\" type=\"fixed\">",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::WrongJointCount { chain, expected: 4, found: 3, .. }
            if chain == "finger index"),
        "{e:?}"
    );
}

#[test]
fn limit_with_min_above_max() {
    let c = broken(
        true,
        "lower=\"-0.35\" upper=\"0.35\"",
        "lower=\"0.35\" upper=\"-0.35\"",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::BadLimit { joint, .. } if joint == "index_joint1"),
        "{e:?}"
    );
    assert!(e.to_string().contains("lower 0.35 > upper -0.35"), "{e}");
}

#[test]
fn unsupported_joint_type() {
    let c = broken(
        true,
        "<joint name=\"arm_joint4\" type=\"revolute\">",
        "<joint name=\"arm_joint4\" type=\"prismatic\">",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::UnsupportedJoint { joint, .. } if joint == "arm_joint4"),
        "{e:?}"
    );
}

#[test]
fn negative_mass() {
    let c = broken(true, "<mass value=\"0.4\"/>", "<mass value=\"-0.4\"/>");
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::BadInertia { link, .. } if link == "palm"),
        "{e:?}"
    );
}

#[test]
fn tendon_matrix_of_the_wrong_shape() {
    let c = broken(
        false,
        "  [-0.006,   0.0,     0.0,     0.0  ],  # T6: joint 1, the antagonist side\n",
        "",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::TendonShape { finger, matrix, rows: 5, exp_rows: 6, exp_cols: 4, .. }
            if finger == "thumb" && matrix == "a"),
        "{e:?}"
    );
    assert!(e.to_string().contains(&c.toml.display().to_string()), "{e}");
}

#[test]
fn motor_matrix_row_of_the_wrong_length() {
    let c = broken(
        false,
        "  [ 0.008,  0.0,    0.0,    0.0,    0.0  ],",
        "  [ 0.008,  0.0,    0.0,    0.0  ],",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::TendonShape { matrix, cols: 4, exp_cols: 5, .. } if matrix == "b"),
        "{e:?}"
    );
}

#[test]
fn tendon_matrix_not_of_full_rank() {
    // no tendon acts on joint 4 any more: column 4 of A is zero
    let c = broken(
        false,
        "  [ 0.0,    -0.006,  -0.005,  -0.004],  # T1: flexor of joints 2-4, anchored on link 4\n  [ 0.0,    -0.006,  -0.005,   0.004],",
        "  [ 0.0,    -0.006,  -0.005,   0.0],\n  [ 0.0,    -0.006,  -0.005,   0.0],",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::TendonRank { finger, matrix, rank: 3, needed: 4, .. }
            if finger == "thumb" && matrix == "a"),
        "{e:?}"
    );
}

#[test]
fn no_strictly_positive_pretension_direction() {
    // T4 flexes joint 2 like the others: nothing can pull joint 2 back, ker(A_sub^T) not > 0
    let c = broken(
        false,
        "  [ 0.0,     0.012,   0.0,     0.0  ],",
        "  [ 0.0,    -0.012,   0.0,     0.0  ],",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::NoPretension { finger, .. } if finger == "thumb"),
        "{e:?}"
    );
}

#[test]
fn t5_t6_not_antagonistic_on_motor_5() {
    let c = broken(
        false,
        "  [ 0.0,    0.0,    0.0,    0.0,   -0.008],",
        "  [ 0.0,    0.0,    0.0,    0.0,    0.008],",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::TendonStructure { reason, .. } if reason.contains("motor 5")),
        "{e:?}"
    );
}

#[test]
fn pretension_off_the_kernel() {
    let c = broken(
        false,
        "pretension = [3.0, 3.0, 6.0, 6.0,",
        "pretension = [3.0, 3.0, 6.0, 5.0,",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::BadValue { element, .. } if element.contains("pretension")),
        "{e:?}"
    );
}

#[test]
fn unknown_toml_field() {
    let c = broken(
        false,
        "gear_ratio = 110.0",
        "gear_ratio = 110.0\ngear_ration = 3.0",
    );
    let e = load(&c);
    assert!(matches!(&e, ModelError::TomlParse { .. }), "{e:?}");
}

#[test]
fn malformed_urdf() {
    let c = broken(true, "</robot>", "");
    let e = load(&c);
    assert!(matches!(&e, ModelError::UrdfParse { .. }), "{e:?}");
}

#[test]
fn an_inertia_short_of_the_triangle_inequality_by_round_off_is_refused() {
    // I_xx + I_zz = I_yy - 1e-12: what other URDF consumers refuse, so this loader does too
    let c = broken(
        true,
        "ixx=\"0.004013537623\" ixy=\"0\" ixz=\"0\" iyy=\"0.008027075245\" iyz=\"0\" izz=\"0.004013537623\"",
        "ixx=\"0.004013537622\" ixy=\"0\" ixz=\"0\" iyy=\"0.008027075245\" iyz=\"0\" izz=\"0.004013537622\"",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::BadInertia { link, .. } if link == "arm_link1"),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("triangle inequality") && text.contains("1e-12"),
        "the error names the rule and its tolerance: {text}"
    );
}

#[test]
fn an_inertia_that_is_not_positive_definite_is_refused() {
    let c = broken(
        true,
        "ixx=\"0.000346666667\" ixy=\"0\" ixz=\"0\" iyy=\"0.000283333333\" iyz=\"0\" izz=\"0.000603333333\"",
        "ixx=\"0.000346666667\" ixy=\"0.0005\" ixz=\"0\" iyy=\"0.000283333333\" iyz=\"0\" izz=\"0.000603333333\"",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::BadInertia { link, .. } if link == "palm"),
        "{e:?}"
    );
    assert!(e.to_string().contains("positive definite"), "{e}");
}

#[test]
fn a_massive_link_without_inertia_is_refused() {
    let c = broken(
        true,
        "ixx=\"0.000346666667\" ixy=\"0\" ixz=\"0\" iyy=\"0.000283333333\" iyz=\"0\" izz=\"0.000603333333\"",
        "ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"",
    );
    let e = load(&c);
    assert!(
        matches!(&e, ModelError::BadInertia { link, .. } if link == "palm"),
        "{e:?}"
    );
}

#[test]
fn every_shipped_inertia_keeps_the_triangle_inequality_exactly() {
    // the shipped file loads unchanged where the check has no tolerance at all
    let robot = urdf_rs::read_file(shipped_urdf()).unwrap();
    for l in &robot.links {
        let i = &l.inertial.inertia;
        if l.inertial.mass.value == 0.0 {
            continue;
        }
        assert!(
            i.ixy == 0.0 && i.ixz == 0.0 && i.iyz == 0.0,
            "{}: principal axes along the inertial frame",
            l.name
        );
        let (a, b, c) = (i.ixx, i.iyy, i.izz);
        assert!(
            a > 0.0 && b > 0.0 && c > 0.0 && a + b >= c && a + c >= b && b + c >= a,
            "{}: ({a}, {b}, {c})",
            l.name
        );
    }
}

/// The error of the broken copy must be of `kind`, and its text must hold every part.
fn refused(c: &Copy, parts: &[&str]) -> ModelError {
    let e = load(c);
    let text = e.to_string();
    for p in parts {
        assert!(text.contains(p), "`{p}` missing from: {text}");
    }
    e
}

#[test]
fn a_link_mass_of_1e30_is_refused_naming_file_link_value_and_range() {
    let c = broken(true, "<mass value=\"0.4\"/>", "<mass value=\"1e30\"/>");
    let file = c.urdf.display().to_string();
    let e = refused(&c, &[&file, "palm", "mass = 1e30 kg", "[0, 50] kg"]);
    assert!(
        matches!(&e, ModelError::BadInertia { link, .. } if link == "palm"),
        "{e:?}"
    );
    let c = broken(true, "<mass value=\"0.4\"/>", "<mass value=\"NaN\"/>");
    refused(&c, &["palm", "mass = NaN kg", "[0, 50] kg"]);
}

#[test]
fn an_inertia_beyond_the_mass_at_the_links_radius_is_refused() {
    // 0.4 kg cannot have 10 kg m^2: that is its mass 5 m from the axis
    let c = broken(
        true,
        "ixx=\"0.000346666667\" ixy=\"0\" ixz=\"0\" iyy=\"0.000283333333\" iyz=\"0\" izz=\"0.000603333333\"",
        "ixx=\"10\" ixy=\"0\" ixz=\"0\" iyy=\"10\" iyz=\"0\" izz=\"10\"",
    );
    refused(
        &c,
        &["palm", "principal moment = 10 kg m^2", "[0, 0.4] kg m^2"],
    );
    // a centre of mass 100 m off its link frame
    let c = broken(
        true,
        "<origin xyz=\"0.0 0.0 -0.01\" rpy=\"0.0 0.0 0.0\"/>\n      <mass value=\"0.4\"/>",
        "<origin xyz=\"100 0.0 -0.01\" rpy=\"0.0 0.0 0.0\"/>\n      <mass value=\"0.4\"/>",
    );
    refused(&c, &["inertial.origin.xyz[0] = 100 m", "[-1, 1] m"]);
}

#[test]
fn joint_limits_and_offsets_out_of_range_are_refused_naming_the_joint_and_field() {
    let cases: [(&str, &str, &[&str]); 4] = [
        (
            "lower=\"-0.35\" upper=\"0.35\" velocity=\"4.0\"",
            "lower=\"-0.35\" upper=\"0.35\" velocity=\"0\"",
            &[
                "index_joint1",
                "limit.velocity = 0 rad/s",
                "[0.001, 50] rad/s",
            ],
        ),
        (
            "lower=\"-0.35\" upper=\"0.35\" velocity=\"4.0\" effort=\"0.15\"",
            "lower=\"-0.35\" upper=\"0.35\" velocity=\"4.0\" effort=\"1e9\"",
            &["index_joint1", "limit.effort = 1e9 N m", "[0.001, 500] N m"],
        ),
        (
            "lower=\"-0.35\" upper=\"0.35\"",
            "lower=\"-1e3\" upper=\"0.35\"",
            &["index_joint1", "limit.lower = -1000 rad", "[-6.3, 6.3] rad"],
        ),
        (
            "lower=\"-0.35\" upper=\"0.35\"",
            "lower=\"-0.35\" upper=\"inf\"",
            &["index_joint1", "limit.upper = inf rad"],
        ),
    ];
    for (from, to, parts) in cases {
        let c = broken(true, from, to);
        let e = refused(&c, parts);
        assert!(matches!(&e, ModelError::BadLimit { .. }), "{e:?}");
    }
}

#[test]
fn tendon_and_motor_figures_out_of_range_are_refused_naming_finger_and_field() {
    let c = broken(
        false,
        "stiffness = [2.0e4, 2.0e4,",
        "stiffness = [2.0e4, 1e30,",
    );
    let file = c.toml.display().to_string();
    refused(
        &c,
        &[&file, "thumb", "stiffness[1]", "1e30 N/m", "[100, 1e7] N/m"],
    );
    let c = broken(
        false,
        "  [ 0.008,  0.0,    0.0,    0.0,    0.0  ],",
        "  [ 8.0,  0.0,    0.0,    0.0,    0.0  ],",
    );
    refused(&c, &["thumb", "b[0][0] = 8 m", "[-0.05, 0.05] m"]);
    let c = broken(false, "gear_ratio = 110.0", "gear_ratio = 0.5");
    refused(
        &c,
        &["motor.gear_ratio", "motor.gear_ratio = 0.5", "[1, 10000]"],
    );
    let c = broken(false, "stall_torque = 0.25", "stall_torque = 1e6");
    refused(&c, &["motor.stall_torque = 1e6 N m", "[0.001, 10] N m"]);
}

#[test]
fn the_shipped_description_is_within_every_bound_and_every_bound_says_why() {
    HandArm::load_shipped().expect("shipped description");
    for b in crate::bounds::ROBOT_BOUNDS {
        assert!(b.min <= b.max && !b.why.is_empty(), "{}", b.field);
    }
}
