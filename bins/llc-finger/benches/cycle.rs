//! Per-cycle cost of llc-finger (the budget is the 2 ms period at 500 Hz; the law alone is
//! benched in handarm-control). `core_step`: finger forward kinematics, Jacobian (4.59) and
//! the finger law (4.58) with its null-space task on the shipped robot;
//! `cycle_through_ports`: the whole cycle with two input reads and two publishes over
//! in-process iceoryx2 ports (the testkit's LLC bench).
//! Run: `cargo bench -p handarm-llc-finger --bench cycle`.

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_llc_finger::{Config, FingerCore, FingerVector};
use handarm_model::HandArm;
use handarm_msgs::{FingerJointState, FingertipRef, Header};
use handarm_runtime::llc::LlcConfig;
use handarm_testkit::llc::bench_cycle;
use nalgebra::Vector3;

/// The index finger.
const I: usize = 1;

fn bench(c: &mut Criterion) {
    let model = HandArm::load_shipped().unwrap();
    let q0 = FingerVector::new(0.0, 0.2, 0.3, 0.2);
    let x = model.fingers[I]
        .fk(&(q0 + FingerVector::new(0.1, 0.2, 0.15, 0.1)))
        .translation
        .vector;
    let tip_ref = FingertipRef::new(Header::default(), I as u32, &x, &Vector3::zeros());
    let js = FingerJointState::new(Header::default(), I as u32, &q0, &FingerVector::zeros());
    let config = Config::default();
    let core = FingerCore::new(&model, I, &config).unwrap();
    bench_cycle(c, "llc-finger", core, config.freshness(), js, tip_ref);
}

criterion_group!(benches, bench);
criterion_main!(benches);
