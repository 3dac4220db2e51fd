//! The per-cycle path does not allocate (house rule), counted by a global allocator: the
//! law part alone allocates nothing; the whole cycle through in-process ports allocates
//! only what its two `Publisher::publish` calls do inside the runtime.

use handarm_llc_arm::{ArmCore, ArmInputs, Config, LlcArm, Safety};
use handarm_model::HandArm;
use handarm_msgs::{ArmJointState, Header, PalmGoal, Pose, Twist};
use handarm_runtime::{ClockMode, Health, Runtime, Tick};
use handarm_testkit::allocations;
use nalgebra::Vector6;

fn q0() -> Vector6<f64> {
    Vector6::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2)
}

fn goal(model: &HandArm) -> PalmGoal {
    let q = q0() + Vector6::new(0.05, -0.1, 0.1, 0.05, -0.05, 0.1);
    PalmGoal {
        header: Header::default(),
        pose: Pose::from(&model.palm_chain().fk(&q)),
        twist: Twist::default(),
    }
}

#[test]
fn arm_cycles_do_not_allocate() {
    let model = HandArm::load_shipped().unwrap();
    let core = ArmCore::new(&model, &Config::default()).unwrap();
    let g = goal(&model);
    let mut health = Health::new();
    let mut q = q0();
    let before = allocations();
    for _ in 0..200 {
        let js = ArmJointState::new(Header::default(), &q, &Vector6::zeros());
        let out = core.step(
            &ArmInputs {
                joints: Some(js),
                goal: Some(g),
            },
            2e-3,
            &mut health,
        );
        q += out.vel_ref * 2e-3;
    }
    assert_eq!(allocations() - before, 0, "the law part allocates");
    assert!(!health.is_safe());

    // the whole cycle through ports (after a warm-up cycle that may set up connections)
    let domain = format!("t{}-armalloc", std::process::id());
    let rt = Runtime::new(&domain, "test").unwrap();
    let mut llc = LlcArm::new(&rt, core, &Safety::default()).unwrap();
    let n = rt.names().clone();
    let mut js_pub = rt.publisher::<ArmJointState>(&n.arm_joint_state()).unwrap();
    let mut goal_pub = rt.publisher::<PalmGoal>(&n.arm_palm_goal()).unwrap();
    let tick = |k: u64| Tick {
        k,
        t_ns: 1_000_000 + k * 2_000_000,
        dt_ns: 2_000_000,
        mode: ClockMode::Realtime,
    };
    // The runtime's publish allocates inside iceoryx2's send (a runtime matter): measure one
    // bare publish, and require that the cycle, which publishes twice, adds nothing to it.
    let mut worst = 0;
    let mut per_publish = usize::MAX;
    for k in 0..200 {
        let t = tick(k);
        let js = ArmJointState::new(Header::default(), &q0(), &Vector6::zeros());
        let a = allocations();
        js_pub.publish(t.t_ns - 500_000, js).unwrap();
        per_publish = per_publish.min(allocations() - a);
        goal_pub.publish(t.t_ns - 500_000, g).unwrap();
        let b = allocations();
        llc.cycle(&t, &mut health).unwrap();
        // after warm-up cycles that may set up connections
        if k >= 3 {
            worst = worst.max(allocations() - b);
        }
    }
    assert!(
        per_publish <= 1,
        "a bare publish allocates {per_publish} times"
    );
    assert!(
        worst <= 2 * per_publish,
        "the cycle allocates {worst} times, its two publishes {}",
        2 * per_publish
    );
    assert!(!health.is_safe());
    assert!(llc.last().unwrap().law.is_some());
}
