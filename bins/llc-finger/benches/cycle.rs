//! Per-cycle cost of llc-finger (the budget is the 2 ms period at 500 Hz; the law alone is
//! benched in handarm-control). `core_step`: finger forward kinematics, Jacobian (4.59) and
//! the finger law (4.58) with its null-space task on the shipped robot;
//! `cycle_through_ports`: the whole cycle with two input reads and two publishes over
//! in-process iceoryx2 ports.
//! Run: `cargo bench -p handarm-llc-finger --bench cycle`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_llc_finger::{Config, FingerCore, FingerInputs, FingerVector, LlcFinger, Safety};
use handarm_model::HandArm;
use handarm_msgs::{FingerJointState, FingertipRef, Header};
use handarm_runtime::{ClockMode, Health, Runtime, Tick};
use nalgebra::Vector3;

const I: usize = 1;

fn bench(c: &mut Criterion) {
    let model = HandArm::load_shipped().unwrap();
    let core = FingerCore::new(&model, I, &Config::default()).unwrap();
    let q0 = FingerVector::new(0.0, 0.2, 0.3, 0.2);
    let x = model.fingers[I]
        .fk(&(q0 + FingerVector::new(0.1, 0.2, 0.15, 0.1)))
        .translation
        .vector;
    let r = FingertipRef::new(Header::default(), I as u32, &x, &Vector3::zeros());
    let js = FingerJointState::new(Header::default(), I as u32, &q0, &FingerVector::zeros());
    let inputs = FingerInputs {
        joints: Some(js),
        tip_ref: Some(r),
    };
    let mut health = Health::new();
    c.bench_function("llc-finger/core_step", |b| {
        b.iter(|| black_box(core.step(black_box(&inputs), 2e-3, &mut health)))
    });

    let rt = Runtime::new(&format!("b{}-fgrcycle", std::process::id()), "bench").unwrap();
    let mut llc = LlcFinger::new(&rt, core.clone(), &Safety::default()).unwrap();
    let n = rt.names().clone();
    let mut jp = rt
        .publisher::<FingerJointState>(&n.finger_joint_state(I))
        .unwrap();
    let mut rp = rt.publisher::<FingertipRef>(&n.finger_tip_ref(I)).unwrap();
    let mut k = 0u64;
    c.bench_function("llc-finger/cycle_through_ports", |b| {
        b.iter(|| {
            k += 1;
            let t = Tick {
                k,
                t_ns: k * 2_000_000,
                dt_ns: 2_000_000,
                mode: ClockMode::Realtime,
            };
            jp.publish(t.t_ns, js).unwrap();
            rp.publish(t.t_ns, r).unwrap();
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
