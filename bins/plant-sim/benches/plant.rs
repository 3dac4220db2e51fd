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

fn parts(c: &mut Criterion) {
    use handarm_plant::dynamics::{Dynamics, TreeFactor};
    use nalgebra::{DMatrix, DVector, Vector3};
    let model = HandArm::load_shipped().expect("shipped robot description");
    let mut tree = handarm_plant::fast_tree::FastTree::new(&model.dynamics);
    let mut ws = model.dynamics.workspace();
    let q = DVector::from_fn(22, |i, _| 0.1 + 0.01 * i as f64);
    let qd = DVector::from_fn(22, |i, _| 0.2 - 0.01 * i as f64);
    let g = Vector3::new(0.0, 0.0, -9.81);
    let mut m = DMatrix::zeros(22, 22);
    let mut h = DVector::zeros(22);
    let parents = tree.parents();
    let mut packed = TreeFactor::new(&parents);
    let mut qq = q.clone();
    let mut flip = 1e-9;
    c.bench_function("fast_tree_poses_and_mass_matrix_packed", |b| {
        b.iter(|| {
            // a new configuration each time, so the cached poses are recomputed
            flip = -flip;
            qq[0] += flip;
            tree.mass_matrix_packed(&qq, &mut packed)
        })
    });
    // poses cached from the call above: the RNEA part alone
    c.bench_function("fast_tree_bias_cached_poses", |b| {
        b.iter(|| tree.bias(&q, &qd, &g, &mut h))
    });
    c.bench_function("model_tree_mass_matrix", |b| {
        b.iter(|| model.dynamics.mass_matrix(&q, &mut ws, &mut m))
    });
    let zero = DVector::zeros(22);
    c.bench_function("model_tree_rnea", |b| {
        b.iter(|| model.dynamics.rnea(&q, &qd, &zero, &g, &mut ws, &mut h))
    });
    tree.mass_matrix(&q, &mut m);
    let mut f = TreeFactor::new(&parents);
    let mut x = vec![1.0; 22];
    c.bench_function("tree_factor_solve_22", |b| {
        b.iter(|| {
            f.factor(&m).expect("spd");
            f.solve(&mut x);
        })
    });
    // the same three with the fingers in lanes (what the plant runs), 256 and 128 bits
    let hand = handarm_plant::hand_tree::HandTree::new(&model.dynamics).expect("hand-arm tree");
    for wide in [true, false] {
        let mut hand = hand.clone();
        hand.set_wide(wide);
        let bits = if hand.is_wide() { 256 } else { 128 };
        c.bench_function(
            &format!("hand_tree_{bits}_poses_and_mass_matrix_packed"),
            |b| {
                b.iter(|| {
                    flip = -flip;
                    qq[0] += flip;
                    hand.mass_matrix_packed(&qq, &mut packed)
                })
            },
        );
        c.bench_function(&format!("hand_tree_{bits}_bias_cached_poses"), |b| {
            b.iter(|| hand.bias(&qq, &qd, &g, &mut h))
        });
        hand.mass_matrix_packed(&q, &mut packed);
        c.bench_function(&format!("hand_tree_{bits}_factor_solve_22"), |b| {
            b.iter(|| {
                hand.factor(&mut packed).expect("spd");
                hand.solve(&packed, &mut x);
            })
        });
    }
}

criterion_group!(benches, step, parts);
criterion_main!(benches);
