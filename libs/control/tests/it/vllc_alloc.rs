//! The VLLC per-cycle calls do not allocate (house rule), counted by a global allocator.

use handarm_control::vllc::{JointVector, MotorVector, Vllc, VllcInput};
use handarm_testkit::allocations;

use crate::common::fixtures::vllc_params;

#[test]
fn vllc_cycles_do_not_allocate() {
    let mut vllc = Vllc::new(vllc_params()).unwrap();
    let mut input = VllcInput {
        q: JointVector::new(0.1, 0.2, -0.3, 0.4),
        q_dot_ref: JointVector::new(0.5, -0.2, 0.3, 0.1),
        alpha: MotorVector::new(0.1, 0.2, 0.3, 0.4, 0.5),
        alpha_dot: MotorVector::zeros(),
    };
    let before = allocations();
    let mut sum = 0.0;
    for k in 0..1000 {
        input.alpha[0] = if k % 2 == 0 { 0.1 } else { 0.3 };
        let out = vllc.step(&input, 1e-3).unwrap();
        sum += out.motor_cmd.sum();
        let out = vllc
            .safe_step(None, &input.alpha, &input.alpha_dot, 1e-3)
            .unwrap();
        sum += out.motor_cmd.sum();
    }
    let after = allocations();
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "the VLLC allocated per cycle");
}
