//! Scene plausibility bounds: every physical field has a range (`SCENE_BOUNDS`), the
//! explicit contacts and joint stops are checked against the integration step, and the
//! shipped scene passes with its margins stated here.

use handarm_model::HandArm;
use handarm_plant::scene::{MAX_DAMPING_DT, MAX_OMEGA_DT};
use handarm_plant::{PlantError, Scene};

const ORIGIN: &str = "scenes/x.toml";

fn thesis_text() -> String {
    std::fs::read_to_string(super::common::thesis_scene()).expect("scenes/thesis.toml")
}

/// The thesis scene with the first `from` replaced by `to` (which must differ).
fn edited(from: &str, to: &str) -> String {
    let text = thesis_text();
    assert!(text.contains(from), "thesis.toml lacks `{from}`");
    text.replacen(from, to, 1)
}

/// The error of the edited scene; it must be a value error naming `field`.
fn refused(from: &str, to: &str, field: &str) -> String {
    let e = Scene::from_toml_str(&edited(from, to), ORIGIN).expect_err("must be refused");
    match &e {
        PlantError::SceneValue { field: f, .. } => assert_eq!(f, field, "{e}"),
        other => panic!("expected a value error on {field}, got {other}"),
    }
    e.to_string()
}

fn assert_names(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "`{p}` missing from: {msg}");
    }
}

#[test]
fn absurd_object_values_are_refused_naming_file_field_value_and_range() {
    let cases: [(&str, &str, &str, &[&str]); 6] = [
        (
            "mass = 0.1",
            "mass = 1e30",
            "object.mass",
            &["1e30 kg", "[0.001, 5] kg"],
        ),
        (
            "mass = 0.1",
            "mass = -0.1",
            "object.mass",
            &["-0.1 kg", "[0.001, 5] kg"],
        ),
        (
            "mass = 0.1",
            "mass = nan",
            "object.mass",
            &["NaN kg", "[0.001, 5] kg"],
        ),
        ("mu = 0.6", "mu = 1e9", "object.mu", &["1e9", "[0, 2]"]),
        (
            "size = [0.06, 0.06, 0.06]",
            "size = [1e6, 0.06, 0.06]",
            "object.size[0]",
            &["1e6 m", "[0.005, 0.5] m"],
        ),
        (
            "size = [0.06, 0.06, 0.06]",
            "size = [0.06, 0.06, inf]",
            "object.size[2]",
            &["inf m", "[0.005, 0.5] m"],
        ),
    ];
    for (from, to, field, parts) in cases {
        let msg = refused(from, to, field);
        assert_names(&msg, &[ORIGIN, field]);
        assert_names(&msg, parts);
    }
}

#[test]
fn absurd_world_values_are_refused_naming_file_field_value_and_range() {
    let msg = refused(
        "gravity = [0.0, 0.0, -9.81]",
        "gravity = [0.0, 0.0, -1e6]",
        "sim.gravity",
    );
    assert_names(&msg, &[ORIGIN, "-1e6", "norm 1e6", "[0, 20] m/s^2"]);
    // zero-g is a scene, not an error
    Scene::from_toml_str(
        &edited("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, 0.0]"),
        ORIGIN,
    )
    .expect("zero-g is allowed");
    let msg = refused(
        "fingertip_stiffness = 2000.0",
        "fingertip_stiffness = 1e30",
        "contact.fingertip_stiffness",
    );
    assert_names(&msg, &[ORIGIN, "1e30 N/m", "[10, 1e6] N/m"]);
    let msg = refused("height = -0.08", "height = nan", "table.height");
    assert_names(&msg, &[ORIGIN, "NaN m", "[-2, 2] m"]);
    let msg = refused("rate_hz = 10000 ", "rate_hz = 10 ", "sim.rate_hz");
    assert_names(&msg, &[ORIGIN, "10 Hz", "[1000, 100000] Hz"]);
    let msg = refused(
        "q0 = [0.0, -0.2, -2.8, 0.0, 1.4, 0.0]",
        "q0 = [0.0, -0.2, -160.0, 0.0, 1.4, 0.0]",
        "arm.q0[2]",
    );
    assert_names(&msg, &["-160 rad", "[-6.3, 6.3] rad"]);
    let msg = refused(
        "joint_angle_noise = 0.0",
        "joint_angle_noise = -0.01",
        "sensors.joint_angle_noise",
    );
    assert_names(&msg, &["-0.01 rad", "[0, 0.1] rad"]);
}

#[test]
fn a_density_and_an_inertia_are_held_to_the_mass_and_the_box() {
    let msg = refused("mass = 0.1", "density = 1e5", "object.density");
    assert_names(&msg, &["100000 kg/m^3", "[10, 25000] kg/m^3"]);
    // 20000 kg/m^3 is plausible, but in a 0.5 m box it is 2500 kg
    let text = edited("mass = 0.1", "density = 20000.0").replacen(
        "size = [0.06, 0.06, 0.06]",
        "size = [0.5, 0.5, 0.5]",
        1,
    );
    let e = Scene::from_toml_str(&text, ORIGIN).expect_err("too heavy");
    assert_names(
        &e.to_string(),
        &["object.density", "2500 kg", "object.mass"],
    );
    // a 0.1 kg, 6 cm box cannot have 1 kg m^2: that is its mass 3 m from its axis
    let msg = refused(
        "mu = 0.6",
        "mu = 0.6\ninertia = [0.5, 0.5, 0.5]",
        "object.inertia[0]",
    );
    assert_names(&msg, &["0.5 kg m^2", "at most 1.8e-4 kg m^2"]);
}

#[test]
fn a_contact_too_stiff_for_the_step_is_refused_with_its_omega_dt_and_the_largest_stiffness() {
    // plausible as a material (within [100, 1e8] N/m), but the box's rocking on its corners
    // rings at omega dt = 0.77 at 10 kHz
    let msg = refused(
        "ground_stiffness = 1.0e5",
        "ground_stiffness = 1.0e6",
        "contact.ground_stiffness",
    );
    assert_names(
        &msg,
        &[
            ORIGIN,
            "1e6 N/m",
            "omega dt = 0.775",
            "the 0.1 kg object resting on a face at 10000 Hz",
            "largest stiffness allowed there is 416600 N/m",
            "at most 0.5",
        ],
    );
    // the same stiffness is fine at 100 kHz
    Scene::from_toml_str(
        &edited("ground_stiffness = 1.0e5", "ground_stiffness = 1.0e6").replacen(
            "rate_hz = 10000",
            "rate_hz = 100000",
            1,
        ),
        ORIGIN,
    )
    .expect("resolved at 100 kHz");
    let msg = refused(
        "ground_damping = 200.0",
        "ground_damping = 300.0",
        "contact.ground_damping",
    );
    assert_names(
        &msg,
        &[
            "300 N s/m",
            "c dt / m = 1.800",
            "largest damping allowed there is 250 N s/m",
        ],
    );
    // the fingertips on the box alone (no robot): 5e5 N/m is too stiff for the 0.1 kg box
    let msg = refused(
        "fingertip_stiffness = 2000.0",
        "fingertip_stiffness = 5.0e5",
        "contact.fingertip_stiffness",
    );
    assert_names(
        &msg,
        &[
            "500000 N/m",
            "held by 4 fingertips",
            "largest stiffness allowed there is 113600 N/m",
        ],
    );
}

#[test]
fn the_robot_checks_refuse_stops_and_fingertips_too_stiff_for_its_inertia() {
    let model = HandArm::load_shipped().expect("robot");
    let with = |from: &str, to: &str| {
        let s = Scene::from_toml_str(&edited(from, to), ORIGIN).expect("plausible alone");
        s.validate_with_robot(ORIGIN, &model)
            .expect_err("too stiff for the robot")
            .to_string()
    };
    // 1e5 N/m is fine for the box alone, not for a fingertip of a few grams
    let msg = with(
        "fingertip_stiffness = 2000.0",
        "fingertip_stiffness = 1.0e5",
    );
    assert_names(
        &msg,
        &[
            "contact.fingertip_stiffness",
            "100000 N/m",
            "the fingertips at hand.q0",
            "largest stiffness",
        ],
    );
    let msg = with("stiffness = 2000.0", "stiffness = 1.0e5");
    assert_names(
        &msg,
        &[
            "arm.stops.stiffness",
            "100000 N m/rad",
            "effective inertia at arm.q0",
        ],
    );
    let msg = with("stiffness = 5.0", "stiffness = 100.0");
    assert_names(&msg, &["hand.stops.stiffness", "100 N m/rad", "at hand.q0"]);
}

#[test]
fn the_shipped_scene_passes_with_its_step_margins() {
    let s = Scene::load(&super::common::thesis_scene()).expect("thesis scene");
    let model = HandArm::load_shipped().expect("robot");
    s.validate_with_robot("thesis", &model)
        .expect("valid with the robot");
    let ground = s.ground_step_load();
    let r = s.robot_step_loads(&model).expect("loads");
    let k = &s.contact;
    // margin = what the bound allows over what the scene has
    let margins = [
        (
            "ground stiffness",
            ground.max_stiffness / k.ground_stiffness,
            4.1,
        ),
        (
            "ground damping",
            ground.max_damping / k.ground_damping,
            1.24,
        ),
        (
            "fingertip stiffness",
            r.fingertips.max_stiffness / k.fingertip_stiffness,
            20.0,
        ),
        (
            "fingertip damping",
            r.fingertips.max_damping / k.fingertip_damping,
            12.0,
        ),
        (
            "arm stop stiffness",
            r.arm_stops.max_stiffness / s.arm.stops.stiffness,
            5.1,
        ),
        (
            "finger stop stiffness",
            r.finger_stops.max_stiffness / s.hand.stops.stiffness,
            2.9,
        ),
    ];
    for (what, margin, stated) in margins {
        eprintln!("{what}: the bound allows {margin:.2} times the shipped value");
        assert!(margin >= stated, "{what}: margin {margin:.3} < {stated}");
    }
    // the tightest: the box's rocking on its corners, c dt / m = 1.2 of 1.5
    assert!((ground.damping_dt - 1.2).abs() < 1e-9, "{ground:?}");
    assert!(ground.omega_dt < MAX_OMEGA_DT / 2.0 && ground.damping_dt < MAX_DAMPING_DT);
    // the most mobile fingertip point weighs a few grams
    let tip_mass = 1.0 / r.tip_inverse_mass;
    assert!((0.001..0.005).contains(&tip_mass), "{tip_mass} kg");
}

#[test]
fn every_shipped_scene_passes_with_the_shipped_robot() {
    let model = HandArm::load_shipped().expect("robot");
    let dir = super::common::thesis_scene().parent().unwrap().to_owned();
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("scenes/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            s.validate_with_robot(&path.display().to_string(), &model)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            handarm_plant::Plant::new(&model, &s)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
    }
    assert!(n >= 1, "no scene in {}", dir.display());
}
