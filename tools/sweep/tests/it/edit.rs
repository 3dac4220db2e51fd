//! Key editing: index paths, array values, new keys, kinds, and the run folder's files.

use handarm_sweep::edit::{Wrote, set, unset};
use handarm_sweep::expand::expand;
use handarm_sweep::prepare::Base;

use crate::common::{HEAD, MU_MASS, SCENE, fixture, parse};

fn scene() -> toml::Table {
    toml::from_str(SCENE).unwrap()
}

fn v(text: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("x = {text}")).unwrap()["x"].clone()
}

#[test]
fn an_index_path_writes_one_element_of_an_array() {
    let mut d = scene();
    assert_eq!(
        set(&mut d, &["object", "size", "2"], &v("0.08")),
        Ok(Wrote::Replaced)
    );
    assert_eq!(d["object"]["size"], v("[0.06, 0.06, 0.08]"));
}

#[test]
fn a_whole_array_value_replaces_the_array() {
    let mut d = scene();
    set(&mut d, &["object", "size"], &v("[0.05, 0.06, 0.07]")).unwrap();
    assert_eq!(d["object"]["size"], v("[0.05, 0.06, 0.07]"));
}

#[test]
fn a_new_key_in_an_existing_table_is_added() {
    let mut d = scene();
    assert_eq!(
        set(&mut d, &["object", "radius"], &v("0.03")),
        Ok(Wrote::Added)
    );
    assert_eq!(d["object"]["radius"], v("0.03"));
}

#[test]
fn integers_become_floats_where_the_file_has_floats() {
    let mut d = scene();
    set(&mut d, &["object", "mu"], &v("1")).unwrap();
    assert_eq!(d["object"]["mu"], toml::Value::Float(1.0));
    set(&mut d, &["sim", "seed"], &v("7.0")).unwrap();
    assert_eq!(d["sim"]["seed"], toml::Value::Integer(7));
    set(&mut d, &["object", "size"], &v("[1, 2, 3]")).unwrap();
    assert_eq!(d["object"]["size"], v("[1.0, 2.0, 3.0]"));
}

#[test]
fn paths_that_do_not_exist_are_refused_with_what_does() {
    let cases: [(&[&str], &str, &str); 5] = [
        (
            &["objekt", "mu"],
            "0.5",
            "the top level has no key \"objekt\" (its keys are: ",
        ),
        (
            &["object", "size", "3"],
            "0.5",
            "[object.size] is an array of 3: index 3 is out of range (0 to 2)",
        ),
        (
            &["object", "size", "x"],
            "0.5",
            "[object.size] is an array: \"x\" is not an index",
        ),
        (
            &["object", "mu", "a"],
            "0.5",
            "[object.mu] is a number, not a table or an array: it has no \"a\"",
        ),
        (
            &["object", "mu"],
            "\"high\"",
            "[object.mu] is a number in the file, the sweep gives a string",
        ),
    ];
    for (path, value, want) in cases {
        let err = set(&mut scene(), path, &v(value)).unwrap_err();
        assert!(err.contains(want), "{path:?}: {err:?} should say {want:?}");
    }
}

#[test]
fn a_run_folder_has_the_edited_files_and_a_launch_file_with_absolute_paths() {
    let d = fixture("edit-folder");
    let s = parse(&d, "s.toml", &format!("{HEAD}{MU_MASS}")).unwrap();
    let runs = expand(&s);
    let mut base = Base::load(&s).unwrap();
    let e = base.edit(&s, &runs[5]).unwrap();
    assert!(e.added.is_empty());
    let dir = d.join("out/run6");
    let launch = base.write(&e, &dir).unwrap();
    let l: toml::Table = toml::from_str(&std::fs::read_to_string(&launch).unwrap()).unwrap();
    let files = l["run"]["files"].as_table().unwrap();
    let scene_path = files["scene"].as_str().unwrap();
    assert_eq!(scene_path, dir.join("scene.toml").display().to_string());
    assert_eq!(
        files["task"].as_str().unwrap(),
        dir.join("task.toml").display().to_string()
    );
    let robot = std::path::Path::new(files["robot"].as_str().unwrap());
    assert!(robot.is_absolute() && robot.exists(), "{robot:?}");
    // the rest of the launch file as it was
    assert_eq!(l["process"][0]["args"][1].as_str(), Some("{scene}"));
    let scene: toml::Table = toml::from_str(&std::fs::read_to_string(scene_path).unwrap()).unwrap();
    assert_eq!(scene["object"]["mu"], toml::Value::Float(1.0));
    assert_eq!(scene["object"]["mass"], toml::Value::Float(0.2));
    assert_eq!(scene["object"]["position"], v("[0.394, 0.127, -0.05]"));
    let task: toml::Table =
        toml::from_str(&std::fs::read_to_string(dir.join("task.toml")).unwrap()).unwrap();
    assert_eq!(task["object"]["mass"], toml::Value::Float(0.2));
}

#[test]
fn a_run_that_changes_only_the_scene_keeps_the_original_task() {
    let d = fixture("edit-scene-only");
    let s = parse(
        &d,
        "s.toml",
        &format!("{HEAD}[[axis]]\nname = \"mu\"\nvalues = [0.5]\nset = [\"scene.object.mu\"]\n"),
    )
    .unwrap();
    let mut base = Base::load(&s).unwrap();
    let e = base.edit(&s, &expand(&s)[0]).unwrap();
    let launch = base.write(&e, &d.join("out/r")).unwrap();
    let l: toml::Table = toml::from_str(&std::fs::read_to_string(launch).unwrap()).unwrap();
    let task = l["run"]["files"]["task"].as_str().unwrap();
    assert_eq!(
        std::path::Path::new(task),
        d.join("launch/task.toml").canonicalize().unwrap()
    );
    assert!(!d.join("out/r/task.toml").exists());
}

#[test]
fn a_target_that_does_not_fit_names_the_sweep_axis_target_and_file() {
    let d = fixture("edit-errors");
    let cases = [
        (
            "scene.object.muu.x",
            "axis \"mu\": target \"scene.object.muu.x\": [object] has no key \"muu\"",
            "scene.toml",
        ),
        (
            "scenery.object.mu",
            "the launch file's [run.files] has no \"scenery\" (it has: robot, scene, task)",
            "base.toml",
        ),
        (
            "robot.link.mass",
            "it is not a TOML file the sweep can edit",
            "robot.urdf",
        ),
        (
            "task.grasp.mu",
            "target \"task.grasp.mu\": the top level has no key \"grasp\"",
            "task.toml",
        ),
    ];
    for (target, want, file) in cases {
        let text = format!("{HEAD}[[axis]]\nname = \"mu\"\nvalues = [0.5]\nset = [\"{target}\"]\n");
        let s = parse(&d, "typo.toml", &text).unwrap();
        let mut base = Base::load(&s).unwrap();
        let msg = base.edit(&s, &expand(&s)[0]).unwrap_err().to_string();
        assert!(msg.contains("typo.toml"), "{msg}");
        assert!(msg.contains(want), "{msg:?} should say {want:?}");
        assert!(msg.contains(file), "{msg:?} should name {file}");
    }
}

#[test]
fn a_new_key_is_reported_and_written() {
    let d = fixture("edit-new-key");
    let text = format!(
        "{HEAD}[[axis]]\nname = \"shape\"\ncases = [{{ label = \"cylinder\", set = {{ \"scene.object.shape\" = \"cylinder\", \"scene.object.radius\" = 0.03 }} }}]\n"
    );
    let s = parse(&d, "s.toml", &text).unwrap();
    let mut base = Base::load(&s).unwrap();
    let e = base.edit(&s, &expand(&s)[0]).unwrap();
    let mut added = e.added.clone();
    added.sort();
    assert_eq!(added, ["scene.object.radius", "scene.object.shape"]);
    assert_eq!(e.docs["scene"]["object"]["radius"], v("0.03"));
}

#[test]
fn a_missing_launch_file_or_run_file_is_named() {
    let d = fixture("edit-launch");
    let s = parse(&d, "s.toml", &format!("launch = \"nope.toml\"\n{MU_MASS}")).unwrap();
    let msg = Base::load(&s).unwrap_err().to_string();
    assert!(
        msg.contains("nope.toml") && msg.contains("launch file"),
        "{msg}"
    );
    std::fs::remove_file(d.join("launch/task.toml")).unwrap();
    let s = parse(&d, "s.toml", &format!("{HEAD}{MU_MASS}")).unwrap();
    let msg = Base::load(&s).unwrap_err().to_string();
    assert!(
        msg.contains("run.files.task") && msg.contains("does not exist"),
        "{msg}"
    );
}

#[test]
fn unset_removes_an_existing_key_and_refuses_a_missing_one() {
    let mut d = scene();
    unset(&mut d, &["object", "size"]).unwrap();
    assert!(d["object"].get("size").is_none() && d["object"].get("mu").is_some());
    let err = unset(&mut d, &["object", "size"]).unwrap_err();
    assert!(
        err.contains("[object] has no key \"size\" to remove"),
        "{err}"
    );
    let err = unset(&mut d, &["object", "mu", "x"]).unwrap_err();
    assert!(
        err.contains("[object.mu] is a number, not a table"),
        "{err}"
    );
}

#[test]
fn a_case_that_unsets_a_key_leaves_it_out_of_the_copy() {
    let d = fixture("edit-unset");
    let text = format!(
        "{HEAD}[[axis]]\nname = \"shape\"\ncases = [{{ label = \"ball\", unset = [\"scene.object.size\", \"task.object.size\"], set = {{ \"scene.object.shape\" = \"sphere\" }} }}]\n"
    );
    let s = parse(&d, "s.toml", &text).unwrap();
    let mut base = Base::load(&s).unwrap();
    let e = base.edit(&s, &expand(&s)[0]).unwrap();
    assert!(e.docs["scene"]["object"].get("size").is_none());
    assert!(e.docs["task"]["object"].get("size").is_none());
    assert_eq!(e.docs["scene"]["object"]["shape"].as_str(), Some("sphere"));
    let typo = text.replace("\"task.object.size\"", "\"task.object.sise\"");
    let s = parse(&d, "s.toml", &typo).unwrap();
    let msg = Base::load(&s)
        .unwrap()
        .edit(&s, &expand(&s)[0])
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("axis \"shape\" case \"ball\": target \"task.object.sise\"")
            && msg.contains("no key \"sise\" to remove")
            && msg.contains("task.toml"),
        "{msg}"
    );
}

/// The `[run] clock` of run 1's launch file for a sweep file starting with `head`.
fn run_clock(tag: &str, head: &str) -> Result<String, String> {
    let d = fixture(tag);
    let s = parse(&d, "s.toml", &format!("{HEAD}{head}{MU_MASS}")).map_err(|e| e.to_string())?;
    let runs = expand(&s);
    let mut base = Base::load(&s).map_err(|e| e.to_string())?;
    let e = base.edit(&s, &runs[0]).unwrap();
    let launch = base.write(&e, &d.join("out/run1")).unwrap();
    let l: toml::Table = toml::from_str(&std::fs::read_to_string(&launch).unwrap()).unwrap();
    Ok(l["run"]["clock"].as_str().unwrap().to_owned())
}

#[test]
fn runs_execute_in_one_process_unless_the_sweep_says_otherwise() {
    // the fixture's base launch file is a lockstep one
    assert_eq!(run_clock("clock-default", "").unwrap(), "fused");
    assert_eq!(
        run_clock("clock-lockstep", "clock = \"lockstep\"\n").unwrap(),
        "lockstep"
    );
    assert_eq!(
        run_clock("clock-launch", "clock = \"launch\"\n").unwrap(),
        "lockstep"
    );
    let e = run_clock("clock-bad", "clock = \"fast\"\n").unwrap_err();
    assert!(
        e.contains("clock") && e.contains("\"fast\"") && e.contains("\"fused\""),
        "{e}"
    );
}

#[test]
fn a_real_time_base_is_refused_in_one_process_mode_and_run_as_it_is_when_asked() {
    let d = fixture("clock-realtime");
    let base = std::fs::read_to_string(d.join("launch/base.toml")).unwrap();
    std::fs::write(
        d.join("launch/base.toml"),
        base.replacen("clock = \"lockstep\"", "clock = \"realtime\"", 1),
    )
    .unwrap();
    let s = parse(&d, "s.toml", &format!("{HEAD}{MU_MASS}")).unwrap();
    let msg = Base::load(&s).unwrap_err().to_string();
    assert!(
        msg.contains("run.clock = \"realtime\"") && msg.contains("clock = \"launch\""),
        "{msg}"
    );
    let s = parse(
        &d,
        "s.toml",
        &format!("{HEAD}clock = \"launch\"\n{MU_MASS}"),
    )
    .unwrap();
    assert!(Base::load(&s).is_ok());
}
