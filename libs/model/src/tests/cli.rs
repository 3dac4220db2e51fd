//! The `handarm-model` CLI through its library entry point.

use crate::cli::run;

fn call(args: &[&str]) -> (Result<(), crate::ModelError>, String) {
    let mut out = Vec::new();
    let mut argv = vec!["handarm-model"];
    argv.extend_from_slice(args);
    let r = run(argv, &mut out);
    (r, String::from_utf8(out).unwrap())
}

#[test]
fn check_shipped_prints_chains_and_pretension() {
    let (r, out) = call(&["check"]);
    r.unwrap();
    assert!(out.contains("ok, 22 DOF"), "{out}");
    assert!(out.contains("chain index (palm -> tip): 4 joints"), "{out}");
    assert!(out.contains("margin 0.3162"), "{out}");
}

#[test]
fn check_json_names_files() {
    let urdf = crate::shipped_urdf();
    let (r, out) = call(&["check", "--json", urdf.to_str().unwrap()]);
    r.unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v[0]["dof"], 22);
    assert_eq!(v[0]["chains"].as_array().unwrap().len(), 5);
    let d = v[0]["pretension"][0]["pretension_direction"]
        .as_array()
        .unwrap();
    assert!(d.iter().all(|x| x.as_f64().unwrap() > 0.0));
}

#[test]
fn fk_json_matches_the_check_value() {
    let (r, out) = call(&[
        "fk",
        "--chain",
        "arm",
        "--q",
        "0.1,0.2,0.3,0.4,0.5,0.6",
        "--json",
    ]);
    r.unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p: Vec<f64> = v["pose"]["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (p[0] - 0.03866).abs() < 1e-5
            && (p[1] - 0.11960).abs() < 1e-5
            && (p[2] - 0.58436).abs() < 1e-5
    );
}

#[test]
fn jacobian_gravity_mass_shapes() {
    let (r, out) = call(&["jacobian", "--chain", "thumb", "--json"]);
    r.unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["jacobian"].as_array().unwrap().len(), 6);
    assert_eq!(v["jacobian"][0].as_array().unwrap().len(), 4);
    let (r, out) = call(&["gravity", "--chain", "all", "--json"]);
    r.unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["tau"].as_array().unwrap().len(), 22);
    let (r, out) = call(&["mass", "--chain", "arm"]);
    r.unwrap();
    assert_eq!(out.trim().lines().count(), 6);
}

#[test]
fn usage_errors_exit_2_and_invalid_files_exit_1() {
    let (r, _) = call(&["fk", "--chain", "nose"]);
    assert_eq!(r.unwrap_err().exit_code(), 2);
    let (r, _) = call(&["fk", "--chain", "arm", "--q", "1,2"]);
    assert_eq!(r.unwrap_err().exit_code(), 2);
    let (r, _) = call(&["frobnicate"]);
    assert_eq!(r.unwrap_err().exit_code(), 2);
    let (r, _) = call(&["check", "README.txt"]);
    assert_eq!(r.unwrap_err().exit_code(), 2);
    let (r, _) = call(&["check", "/nonexistent/robot.urdf"]);
    assert_eq!(r.unwrap_err().exit_code(), 1);
    let (r, out) = call(&["--help"]);
    r.unwrap();
    assert!(out.contains("Usage"));
}
