//! Per-cycle cost of llc-arm (the budget is the 2 ms period at 500 Hz; the law alone is
//! benched in handarm-control). `core_step`: forward kinematics, Jacobian and the arm law
//! (4.53)-(4.57) on the shipped robot; `cycle_through_ports`: the whole cycle with two
//! input reads and two publishes over in-process iceoryx2 ports.
//! Run: `cargo bench -p handarm-llc-arm --bench cycle`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_llc_arm::{ArmCore, ArmInputs, Config, LlcArm, Safety};
use handarm_model::HandArm;
use handarm_msgs::{ArmJointState, Header, PalmGoal, Pose, Twist};
use handarm_runtime::{ClockMode, Health, Runtime, Tick};
use nalgebra::Vector6;

fn q0() -> Vector6<f64> {
    Vector6::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2)
}

fn bench(c: &mut Criterion) {
    let model = HandArm::load_shipped().unwrap();
    let core = ArmCore::new(&model, &Config::default()).unwrap();
    let q_goal = q0() + Vector6::new(0.05, -0.1, 0.1, 0.05, -0.05, 0.1);
    let goal = PalmGoal {
        header: Header::default(),
        pose: Pose::from(&model.palm_chain().fk(&q_goal)),
        twist: Twist::default(),
    };
    let inputs = ArmInputs {
        joints: Some(ArmJointState::new(
            Header::default(),
            &q0(),
            &Vector6::zeros(),
        )),
        goal: Some(goal),
    };
    let mut health = Health::new();
    c.bench_function("llc-arm/core_step", |b| {
        b.iter(|| black_box(core.step(black_box(&inputs), 2e-3, &mut health)))
    });

    let rt = Runtime::new(&format!("b{}-armcycle", std::process::id()), "bench").unwrap();
    let mut llc = LlcArm::new(&rt, core.clone(), &Safety::default()).unwrap();
    let n = rt.names().clone();
    let mut js = rt.publisher::<ArmJointState>(&n.arm_joint_state()).unwrap();
    let mut gp = rt.publisher::<PalmGoal>(&n.arm_palm_goal()).unwrap();
    let mut k = 0u64;
    c.bench_function("llc-arm/cycle_through_ports", |b| {
        b.iter(|| {
            k += 1;
            let t = Tick {
                k,
                t_ns: k * 2_000_000,
                dt_ns: 2_000_000,
                mode: ClockMode::Realtime,
            };
            js.publish(t.t_ns, inputs.joints.unwrap()).unwrap();
            gp.publish(t.t_ns, goal).unwrap();
            black_box(llc.cycle(&t, &mut health).unwrap())
        })
    });
    assert!(
        !health.is_safe(),
        "the benched cycle must be the tracking one"
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
