//! The `sim-fused` binary's command line, run as a process: a bad one fails at once, naming
//! what is wrong, and starts nothing. (Runs of the whole task are the system tests'.)

use std::process::Command;

fn sim_fused(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sim-fused"))
        .args(args)
        .output()
        .expect("sim-fused runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn an_unknown_argument_exits_2_naming_it_with_the_usage() {
    let (code, err) = sim_fused(&["--bogus"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("unknown argument \"--bogus\"") && err.contains("usage: sim-fused"),
        "{err}"
    );
}

#[test]
fn a_node_with_a_bad_command_line_is_named_with_its_binarys_error() {
    let (code, err) = sim_fused(&["--node", "the-plant", "plant-sim", "--scene", "x.toml"]);
    assert_ne!(code, Some(0), "{err}");
    assert!(
        err.contains("node \"the-plant\" (plant-sim)") && err.contains("--robot-urdf"),
        "{err}"
    );
}
