//! Per-cycle cost of the VLLC step (4.60)-(4.84) with the motor PID (target < 2 us).

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_control::vllc::{
    JointMap, JointVector, MotorMap, MotorVector, PidGains, Vllc, VllcGains, VllcInput, VllcParams,
};
use std::hint::black_box;

/// An n+1 routing on joints 2-4 plus the T5/T6 pair of joint 1 (as in tests/it/vllc_law.rs).
fn params() -> VllcParams {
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
    VllcParams::new(a, b, [2.0e4; 6], [5.0, 5.0, 10.0, 20.0, 5.0, 5.0], gains).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut vllc = Vllc::new(params()).unwrap();
    let mut input = VllcInput {
        q: JointVector::new(0.1, 0.2, -0.3, 0.4),
        q_dot_ref: JointVector::new(0.5, -0.2, 0.3, 0.1),
        alpha: MotorVector::new(0.1, 0.2, 0.3, 0.4, 0.5),
        alpha_dot: MotorVector::new(0.5, 0.4, 0.3, 0.2, 0.1),
    };
    let mut k = 0u64;
    c.bench_function("vllc_step", |bch| {
        bch.iter(|| {
            // alternate between slack and taut so both branches of (4.84) are timed
            k += 1;
            input.alpha[0] = if k.is_multiple_of(2) { 0.1 } else { 0.3 };
            black_box(vllc.step(black_box(&input), 1e-3).unwrap())
        })
    });
    c.bench_function("vllc_safe_step", |bch| {
        bch.iter(|| {
            black_box(
                vllc.safe_step(
                    None,
                    black_box(&input.alpha),
                    black_box(&input.alpha_dot),
                    1e-3,
                )
                .unwrap(),
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
