//! A kinematic closed loop without processes: perfect LLCs. The palm follows the goal frame
//! p' exactly (one MLC period later it is where p' moves to, (4.29)), each fingertip reaches
//! its position ref moved by its velocity ref over the period. The start is the shipped
//! robot at the scene's initial posture.

#![allow(dead_code)]

use handarm_control::frames::integrate_pose;
use handarm_mlc_master::{SeqInput, Sequencer, Status, Task};
use handarm_model::HandArm;
use nalgebra::{Isometry3, SVector, Vector3};
use std::path::{Path, PathBuf};

pub(crate) const DT: f64 = 0.01;

pub(crate) fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub(crate) fn thesis_task() -> Task {
    Task::load(&root().join("tasks/thesis.toml")).expect("tasks/thesis.toml")
}

pub(crate) fn scene() -> toml::Value {
    let text = std::fs::read_to_string(root().join("scenes/thesis.toml")).unwrap();
    toml::from_str(&text).unwrap()
}

fn floats(v: &toml::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| {
            x.as_float()
                .or_else(|| x.as_integer().map(|i| i as f64))
                .unwrap()
        })
        .collect()
}

pub(crate) fn scene_floats(path: &[&str]) -> Vec<f64> {
    let mut cur = scene();
    for p in path {
        cur = cur[p].clone();
    }
    if cur.is_array() {
        floats(&cur)
    } else {
        vec![cur.as_float().unwrap()]
    }
}

/// Initial palm pose and fingertips of the scene's initial posture.
pub(crate) fn initial_state() -> SeqInput {
    let ha = HandArm::load_shipped().unwrap();
    let q_arm = SVector::<f64, 6>::from_iterator(scene_floats(&["arm", "q0"]));
    let palm = ha.arm.fk(&q_arm) * ha.tool;
    let hand = scene()["hand"]["q0"].clone();
    let tips = std::array::from_fn(|i| {
        let q = SVector::<f64, 4>::from_iterator(floats(&hand.as_array().unwrap()[i]));
        ha.fingers[i].fk(&q).translation.vector
    });
    SeqInput::kinematic(palm, tips)
}

/// One run of the ideal loop; `stuck_palm` leaves the palm where it starts.
pub(crate) struct Run {
    pub(crate) seq: Sequencer,
    pub(crate) end_t: f64,
    pub(crate) palm: Isometry3<f64>,
    pub(crate) tips: [Vector3<f64>; 4],
    pub(crate) max_palm_speed: f64,
}

pub(crate) fn run(task: Task, ff: Option<bool>, stuck_palm: bool, t_max: f64) -> Run {
    let mut seq = Sequencer::new(task, ff).unwrap();
    let mut x = initial_state();
    let mut t = 0.0;
    let mut k = 0u64;
    let mut max_palm_speed: f64 = 0.0;
    while seq.status() == Status::Running && t < t_max {
        let out = seq.step(t, DT, &x);
        if !stuck_palm {
            x.palm = integrate_pose(&out.palm_goal, &out.palm_twist, DT);
        }
        max_palm_speed = max_palm_speed.max(out.palm_twist.fixed_rows::<3>(0).norm());
        for i in 0..4 {
            x.tips[i] = out.tip_ref[i] + out.tip_vel[i] * DT;
        }
        k += 1;
        t = k as f64 * DT;
    }
    Run {
        seq,
        end_t: t,
        palm: x.palm,
        tips: x.tips,
        max_palm_speed,
    }
}

/// The loop with lagging LLCs: five 2 ms substeps per MLC period, in which the palm follows
/// p' (brought forward by its twist) with a proportional gain `k_arm` plus the twist as
/// feed-forward, and each fingertip its ref likewise with `k_finger` (like the LLC laws
/// (4.53)-(4.59) with ideal joint servos).
pub(crate) fn run_lagged(
    task: Task,
    ff: Option<bool>,
    k_arm: f64,
    k_finger: f64,
    t_max: f64,
) -> Run {
    let mut seq = Sequencer::new(task, ff).unwrap();
    let mut x = initial_state();
    let mut k = 0u64;
    let mut t = 0.0;
    let sub = 5;
    let h = DT / sub as f64;
    let mut max_palm_speed: f64 = 0.0;
    while seq.status() == Status::Running && t < t_max {
        let out = seq.step(t, DT, &x);
        for j in 0..sub {
            let age = j as f64 * h;
            let goal = integrate_pose(&out.palm_goal, &out.palm_twist, age);
            let dp = goal.translation.vector - x.palm.translation.vector;
            let dr = (goal.rotation * x.palm.rotation.inverse()).scaled_axis();
            let v = out.palm_twist.fixed_rows::<3>(0) + dp * k_arm;
            let w = out.palm_twist.fixed_rows::<3>(3) + dr * k_arm;
            let tw = nalgebra::Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
            max_palm_speed = max_palm_speed.max(v.norm());
            x.palm = integrate_pose(&x.palm, &tw, h);
            for i in 0..4 {
                let r = out.tip_ref[i] + out.tip_vel[i] * age;
                x.tips[i] += (out.tip_vel[i] + (r - x.tips[i]) * k_finger) * h;
            }
        }
        k += 1;
        t = k as f64 * DT;
    }
    Run {
        seq,
        end_t: t,
        palm: x.palm,
        tips: x.tips,
        max_palm_speed,
    }
}
