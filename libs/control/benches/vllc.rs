//! Per-cycle cost of the VLLC step (4.60)-(4.84) with the motor PID (target < 2 us).

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_control::vllc::{JointVector, MotorVector, Vllc, VllcInput};
use std::hint::black_box;

#[path = "../tests/it/common/mod.rs"]
mod common;
use common::fixtures::vllc_params;

fn bench(c: &mut Criterion) {
    let mut vllc = Vllc::new(vllc_params()).unwrap();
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
