//! Per-cycle cost of llc-arm (the budget is the 2 ms period at 500 Hz; the law alone is
//! benched in handarm-control). `core_step`: forward kinematics, Jacobian and the arm law
//! (4.53)-(4.57) on the shipped robot; `cycle_through_ports`: the whole cycle with two
//! input reads and two publishes over in-process iceoryx2 ports (the testkit's LLC bench).
//! Run: `cargo bench -p handarm-llc-arm --bench cycle`.

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_llc_arm::{ArmCore, Config};
use handarm_model::HandArm;
use handarm_msgs::{ArmJointState, Header, PalmGoal, Pose, Twist};
use handarm_runtime::llc::LlcConfig;
use handarm_testkit::llc::bench_cycle;
use nalgebra::Vector6;

fn bench(c: &mut Criterion) {
    let model = HandArm::load_shipped().unwrap();
    let q0 = Vector6::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2);
    let q_goal = q0 + Vector6::new(0.05, -0.1, 0.1, 0.05, -0.05, 0.1);
    let goal = PalmGoal {
        header: Header::default(),
        pose: Pose::from(&model.palm_chain().fk(&q_goal)),
        twist: Twist::default(),
    };
    let joints = ArmJointState::new(Header::default(), &q0, &Vector6::zeros());
    let config = Config::default();
    let core = ArmCore::new(&model, &config).unwrap();
    bench_cycle(c, "llc-arm", core, config.freshness(), joints, goal);
}

criterion_group!(benches, bench);
criterion_main!(benches);
