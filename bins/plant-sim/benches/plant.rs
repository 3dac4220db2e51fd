//! Cost of one 10 kHz step of the full thesis scene (22-joint tree, 20 motors, 24 tendons,
//! 4 fingertip contacts, box on the table). The real-time factor is `100 us / (time per step)`.

#![allow(missing_docs, clippy::field_reassign_with_default)]

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_model::HandArm;
use handarm_plant::{Plant, PlantInputs, Scene};

fn step(c: &mut Criterion) {
    let model = HandArm::load_shipped().expect("shipped robot description");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
    let scene = Scene::load(&path).expect("thesis scene");
    let mut plant = Plant::new(&model, &scene).expect("plant");
    let mut inputs = PlantInputs::default();
    inputs.arm_qd_ref = [0.05, -0.05, 0.05, 0.1, -0.1, 0.1];
    inputs.motor_cmd = [[0.1, -0.1, 0.05, -0.05, 0.02]; 4];
    // warm up past the start transient
    for _ in 0..1000 {
        plant.step(&inputs).expect("step");
    }
    c.bench_function("plant_step_10khz_full_scene", |b| {
        b.iter(|| plant.step(std::hint::black_box(&inputs)).expect("step"))
    });
    c.bench_function("plant_tick_1khz_full_scene", |b| {
        b.iter(|| plant.tick(std::hint::black_box(&inputs)).expect("tick"))
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
