//! The VLLC per-cycle calls do not allocate (house rule), counted by a global allocator.

use handarm_control::vllc::{
    JointMap, JointVector, MotorMap, MotorVector, PidGains, Vllc, VllcGains, VllcInput, VllcParams,
};
use handarm_testkit::allocations;

#[test]
fn vllc_cycles_do_not_allocate() {
    #[rustfmt::skip]
    let a = JointMap::from_row_slice(&[
        0.0, 0.006, 0.005, 0.004,
        0.0, -0.006, 0.005, 0.004,
        0.0, 0.0, -0.005, 0.004,
        0.0, 0.0, 0.0, -0.004,
        0.006, 0.0, 0.0, 0.0,
        -0.006, 0.0, 0.0, 0.0,
    ]);
    let mut b = MotorMap::zeros();
    for (m, t) in [(0, 0), (1, 3), (2, 2), (3, 1), (4, 4)] {
        b[(t, m)] = 0.008;
    }
    b[(5, 4)] = -0.008;
    let gains = VllcGains {
        lambda: 20.0,
        hold_gain: 20.0,
        pid: PidGains {
            kff: 0.5,
            kp: 0.5,
            ki: 5.0,
            kd: 0.01,
            derivative_filter: 0.002,
            u_max: 5.0,
        },
    };
    let params =
        VllcParams::new(a, b, [2.0e4; 6], [5.0, 5.0, 10.0, 20.0, 5.0, 5.0], gains).unwrap();
    let mut vllc = Vllc::new(params).unwrap();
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
