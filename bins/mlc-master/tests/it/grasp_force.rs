//! The grasp force across objects: one task file, objects of other sizes and shapes named
//! relative to it, each planned from its own load and checked against what the hand can
//! apply; and the refusal of what it cannot.

use crate::common::*;
use handarm_mlc_master::Task;
use handarm_mlc_master::grasp_force::{check_capacity, plan_grasp};
use handarm_model::HandArm;
use nalgebra::Vector3;
use std::path::Path;

/// The thesis task with its `[object]` shape and size lines replaced by `object`, its mass
/// by `mass` and its assumed friction by `mu`.
fn variant(object: &str, mass: f64, mu: f64) -> Task {
    let text = std::fs::read_to_string(root().join("tasks/thesis.toml")).unwrap();
    let from = "shape = \"box\"\nsize = [0.06, 0.06, 0.06]\nmass = 0.1 ";
    assert!(text.contains(from), "the shipped task has no {from:?}");
    let text = text
        .replace(from, &format!("{object}\nmass = {mass} "))
        .replace("mu = 0.5\n", &format!("mu = {mu}\n"));
    Task::from_toml_str(&text, Path::new("variant.toml")).unwrap()
}

#[test]
fn objects_of_other_sizes_and_shapes_get_their_own_contacts_and_forces() {
    let model = HandArm::load_shipped().unwrap();
    let objects = [
        "shape = \"box\"\nsize = [0.04, 0.04, 0.04]",
        "shape = \"box\"\nsize = [0.05, 0.05, 0.05]",
        "shape = \"box\"\nsize = [0.07, 0.07, 0.07]",
        "shape = \"box\"\nsize = [0.08, 0.08, 0.08]",
        "shape = \"box\"\nsize = [0.05, 0.06, 0.07]",
        "shape = \"cylinder\"\nradius = 0.03\nheight = 0.08",
        "shape = \"sphere\"\nradius = 0.035",
    ];
    for object in objects {
        let task = variant(object, 0.1, 0.6);
        let sigma = task.sigma_nominal();
        let n = task.inward_normals();
        // every contact on the object's own surface, pushed along its own normal
        for i in 0..3 {
            let (c, out) = task.contact(i).unwrap();
            assert_eq!(c, sigma[i]);
            assert!((out + n[i]).norm() < 1e-12);
        }
        let plan = plan_grasp(&task).unwrap();
        let cap = check_capacity(&task, &plan, &model).unwrap_or_else(|e| panic!("{object}: {e}"));
        for (i, c) in cap.fingers.iter().enumerate() {
            eprintln!(
                "{}: finger {i} normal {:.2} N needs {:.2} N of {:.2} N",
                object.replace('\n', " "),
                plan.normal_force[i],
                c.needed_n,
                c.available_n
            );
        }
    }
}

#[test]
fn what_the_thumb_cannot_press_is_refused_naming_needed_and_available() {
    let model = HandArm::load_shipped().unwrap();
    let task = variant("shape = \"box\"\nsize = [0.06, 0.06, 0.06]", 0.3, 0.4);
    let plan = plan_grasp(&task).unwrap();
    let msg = check_capacity(&task, &plan, &model)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("variant.toml")
            && msg.contains("the hand cannot hold this object")
            && msg.contains("finger thumb")
            && msg.contains("must press")
            && msg.contains("at most"),
        "{msg}"
    );
}

/// The whole task in a kinematic loop whose fingertips press through the control crate's
/// force loop on a 2000 N/m contact: close ends only once every normal force is within the
/// task's tolerance of the plan, the coordinated phases keep the planned refs along inward
/// normals, and release drops them.
#[test]
fn the_sequencer_presses_with_the_planned_force_until_release() {
    use handarm_control::force::{ForceLoop, ForceLoopConfig};
    use handarm_mlc_master::{Sequencer, Status};
    use handarm_msgs::codes::TaskPhase;

    const K: f64 = 2000.0;
    let task = thesis_task();
    let plan = plan_grasp(&task).unwrap();
    let tol = task.grasp.force_tol;
    let mut seq = Sequencer::new(task.clone(), None)
        .unwrap()
        .with_grasp_force(plan.normal_force);
    let mut loops = [ForceLoop::new(ForceLoopConfig::default()).unwrap(); 4];
    let mut x = initial_state();
    let mut s = [0.0f64; 4];
    let (mut t, mut k) = (0.0, 0u64);
    let mut close_end = None;
    let mut saw_coordinated_force = false;
    while seq.status() == Status::Running && t < 80.0 {
        let out = seq.step(t, DT, &x);
        let phase = out.state.phase;
        if close_end.is_none()
            && TaskPhase::try_from(phase as u32).ok() != Some(TaskPhase::Close)
            && out.state.grasp_closed[0]
        {
            close_end = Some(t);
            // close ended: every normal force within the tolerance of the plan
            for i in 0..3 {
                let n = out.state.normal_force[i];
                assert!(
                    (n - plan.normal_force[i]).abs() <= tol * plan.normal_force[i] + 1e-9,
                    "finger {i}: {n} N against {} N",
                    plan.normal_force[i]
                );
            }
        }
        if phase.is_coordinated() {
            saw_coordinated_force = true;
            for i in 0..3 {
                assert_eq!(out.tip_force[i], plan.normal_force[i]);
                let n = out.tip_normal[i];
                assert!((n.norm() - 1.0).abs() < 1e-9);
            }
            // thumb and index push against each other
            assert!(out.tip_normal[0].dot(&out.tip_normal[1]) < -0.9);
        }
        if phase == TaskPhase::Home {
            assert!(
                out.tip_force.iter().all(|f| *f == 0.0),
                "released: no force"
            );
        }
        // the fingertips: at the ref plus the force loop's offset; the contact pushes back
        // with k s while the finger presses into it
        for i in 0..4 {
            let base = out.tip_ref[i] + out.tip_vel[i] * DT;
            let force = if s[i] > 0.0 && out.state.grasp_closed[i] {
                out.tip_normal[i] * K * s[i]
            } else {
                Vector3::zeros()
            };
            let o = loops[i].step(&force, &out.tip_normal[i], out.tip_force[i], s[i], DT);
            s[i] = o.squeeze;
            x.tips[i] = base + out.tip_normal[i] * s[i];
            x.forces[i] = force;
            x.squeeze[i] = s[i];
        }
        x.palm = handarm_control::frames::integrate_pose(&out.palm_goal, &out.palm_twist, DT);
        k += 1;
        t = k as f64 * DT;
    }
    assert_eq!(seq.status(), Status::Done, "{:?}", seq.failure());
    assert!(close_end.is_some() && saw_coordinated_force);
}
