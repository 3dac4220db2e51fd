//! The per-cycle calls of the plant do not allocate (house rule): a counting global
//! allocator watches this thread while the plant steps, ticks and is read.

use handarm_model::HandArm;
use handarm_plant::{Plant, PlantInputs, Scene};

#[test]
fn stepping_ticking_and_reading_do_not_allocate() {
    let model = HandArm::load_shipped().expect("shipped robot description");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
    let mut scene = Scene::load(&path).expect("thesis scene");
    scene.sensors.joint_angle_noise = 1e-3;
    scene.sensors.joint_angle_quantum = 1e-3;
    let mut plant = Plant::new(&model, &scene).expect("plant");
    let inputs = PlantInputs {
        arm_qd_ref: [0.05, -0.05, 0.05, 0.1, -0.1, 0.1],
        motor_cmd: [[0.1, -0.1, 0.05, -0.05, 0.02]; 4],
        open: [false; 4],
    };
    plant.step(&inputs).expect("step"); // warm up
    let before = handarm_testkit::allocations();
    let mut acc = 0.0;
    for _ in 0..50 {
        plant.tick(&inputs).expect("tick");
        acc += plant.arm_state().0[0] + plant.finger_sensors(1).joint_angles[0];
        acc += plant.truth().object_position[2] + plant.tendon_tensions(2)[0];
    }
    plant
        .advance_to(plant.time() + 0.01, &inputs)
        .expect("advance");
    let allocs = handarm_testkit::allocations() - before;
    assert!(acc.is_finite());
    assert_eq!(allocs, 0, "allocations in the per-cycle calls");
}
