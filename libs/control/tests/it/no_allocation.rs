//! House rule "no allocation in per-cycle calls": a counting global allocator shows that
//! one MLC step, one arm LLC step and one finger LLC step allocate nothing (the
//! allocator counts per thread, so the other tests of the binary do not count).

use handarm_control::llc::{
    ArmLlc, ArmLlcConfig, ArmLlcInput, FingerLlc, FingerLlcConfig, FingerLlcInput,
};
use handarm_control::mlc::{Mlc, MlcConfig, MlcGains, MlcInput};
use handarm_control::pose::GraspGeometry;
use nalgebra::{
    Isometry3, Point3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector6,
};

fn allocations_in(f: impl FnOnce()) -> usize {
    handarm_testkit::allocations_during(f).1
}

#[test]
fn per_cycle_calls_do_not_allocate() {
    let sigma = [
        Vector3::new(0.03, 0.015, 0.0),
        Vector3::new(0.03, -0.015, 0.0),
        Vector3::new(0.0, 0.0, 0.03),
        Vector3::new(-0.03, 0.0, 0.0),
    ];
    let mut mlc = Mlc::new(GraspGeometry::new(sigma).unwrap(), MlcConfig::default()).unwrap();
    let obj = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.09),
        UnitQuaternion::from_euler_angles(0.1, 0.2, -0.3),
    );
    let input = MlcInput {
        palm: Isometry3::from_parts(
            Translation3::new(0.4, 0.1, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -0.5, 1.0),
        ),
        tips: std::array::from_fn(|i| (obj * Point3::from(sigma[i])).coords),
        goal: Isometry3::translation(0.45, 0.1, 0.4),
        goal_twist: Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.1),
        gains: MlcGains::default(),
        dt: 0.01,
    };
    mlc.step(&input).unwrap(); // first step initialises p'
    assert_eq!(
        allocations_in(|| {
            std::hint::black_box(mlc.step(&input).unwrap());
        }),
        0,
        "MLC step"
    );

    let arm = handarm_model::puma260();
    let llc = ArmLlc::new(ArmLlcConfig::default(), Vector6::repeat(2.0)).unwrap();
    let q = SVector::<f64, 6>::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2);
    let (flange, jacobian) = arm.fk_jacobian(&q);
    let arm_in = ArmLlcInput {
        flange,
        jacobian,
        goal: arm.fk(&(q * 1.05)),
        goal_twist: Vector6::zeros(),
    };
    assert_eq!(
        allocations_in(|| {
            std::hint::black_box(llc.step(&arm_in).unwrap());
        }),
        0,
        "arm LLC step"
    );

    let finger = FingerLlc::new(
        FingerLlcConfig::default(),
        SVector::<f64, 4>::repeat(-1.0),
        SVector::<f64, 4>::repeat(1.5),
    )
    .unwrap();
    let fin = FingerLlcInput {
        q: SVector::<f64, 4>::new(0.1, 0.6, 0.8, 0.5),
        jacobian: SMatrix::<f64, 3, 4>::new(
            0.05, 0.02, 0.01, 0.0, 0.0, 0.04, 0.03, 0.01, 0.01, 0.0, 0.02, 0.03,
        ),
        tip: Vector3::zeros(),
        tip_ref: Vector3::new(0.001, 0.0, -0.002),
        tip_vel_ref: Vector3::zeros(),
    };
    assert_eq!(
        allocations_in(|| {
            std::hint::black_box(finger.step(&fin).unwrap());
        }),
        0,
        "finger LLC step"
    );

    // the counter works: a Vec allocates
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
}
