//! Per-cycle cost of the MLC and LLC laws (targets: MLC < 20 us, LLC < 10 us per cycle).
//!
//! `*_law` benches time the law alone on given kinematics (what the crate owns);
//! `*_with_kinematics` add the model's forward kinematics and Jacobian, as a process
//! cycle would. Each is measured twice: `wall/*` in wall-clock time, `cpu/*` in thread CPU
//! time (robust to other processes sharing the cores). Run:
//! `cargo bench -p handarm-control --bench laws`.

use std::hint::black_box;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{Criterion, criterion_group, criterion_main};
use handarm_control::errors::{DEFAULT_SIN_EPS, rotation_error};
use handarm_control::llc::{
    ArmLlc, ArmLlcConfig, ArmLlcInput, FingerLlc, FingerLlcConfig, FingerLlcInput, ToolOffset,
};
use handarm_control::mlc::{Mlc, MlcConfig, MlcGains, MlcInput};
use handarm_control::pinv::{Damping, RegularizedPinv};
use handarm_control::pose::GraspGeometry;
use handarm_model::puma260;

#[path = "../tests/it/common/mod.rs"]
mod common;
use common::fixtures::finger;
use nalgebra::{
    Isometry3, Point3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector6,
};

fn sigma4() -> [Vector3<f64>; 4] {
    [
        Vector3::new(0.03, 0.015, 0.0),
        Vector3::new(0.03, -0.015, 0.0),
        Vector3::new(0.0, 0.0, 0.03),
        Vector3::new(-0.03, 0.0, 0.0),
    ]
}

fn mlc_input<const H: usize>(sigma: &[Vector3<f64>; H]) -> MlcInput<H> {
    let palm = Isometry3::from_parts(
        Translation3::new(0.4, 0.1, 0.3),
        UnitQuaternion::from_euler_angles(0.3, -0.5, 1.0),
    );
    let obj = Isometry3::from_parts(
        Translation3::new(0.001, -0.002, 0.09),
        UnitQuaternion::from_euler_angles(0.1, 0.2, -0.3),
    );
    // slightly non-rigid tips so the distance-keeping term is not trivially zero
    let tips = std::array::from_fn(|i| {
        (obj * Point3::from(sigma[i])).coords + Vector3::new(1e-4, -5e-5, 2e-5) * i as f64
    });
    let goal = Isometry3::from_parts(
        Translation3::new(0.45, 0.12, 0.35),
        UnitQuaternion::from_euler_angles(0.5, -0.2, 0.8),
    );
    MlcInput {
        palm,
        tips,
        goal,
        goal_twist: Vector6::new(0.01, 0.0, -0.01, 0.0, 0.05, 0.0),
        gains: MlcGains::default(),
        dt: 0.01,
    }
}

fn bench_mlc<M: Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    let s4 = sigma4();
    let mut mlc4 = Mlc::new(GraspGeometry::new(s4).unwrap(), MlcConfig::default()).unwrap();
    let in4 = mlc_input(&s4);
    c.bench_function(&format!("{tag}/mlc_step_h4"), |b| {
        b.iter(|| mlc4.step(black_box(&in4)).unwrap())
    });
    let s3 = [s4[0], s4[1], s4[2]];
    let mut mlc3 = Mlc::new(GraspGeometry::new(s3).unwrap(), MlcConfig::default()).unwrap();
    let in3 = mlc_input(&s3);
    c.bench_function(&format!("{tag}/mlc_step_h3"), |b| {
        b.iter(|| mlc3.step(black_box(&in3)).unwrap())
    });
}

fn bench_llc_arm<M: Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    let arm = puma260();
    let qdot_max = SVector::<f64, 6>::from_fn(|i, _| arm.limits()[i].velocity);
    let config = ArmLlcConfig {
        tool: ToolOffset {
            translation: [0.0, 0.02, 0.09],
            rotation: [0.0, 0.0, 0.2f64.sin(), 0.2f64.cos()],
        },
        ..ArmLlcConfig::default()
    };
    let llc = ArmLlc::new(config, qdot_max).unwrap();
    let q = SVector::<f64, 6>::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2);
    let mut qg = q;
    qg[1] += 0.05;
    qg[4] -= 0.1;
    let goal = arm.fk(&qg) * llc.tool();
    let (flange, jacobian) = arm.fk_jacobian(&q);
    let input = ArmLlcInput {
        flange,
        jacobian,
        goal,
        goal_twist: Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.05),
    };
    c.bench_function(&format!("{tag}/llc_arm_step_law"), |b| {
        b.iter(|| llc.step(black_box(&input)).unwrap())
    });
    c.bench_function(&format!("{tag}/llc_arm_step_with_kinematics"), |b| {
        b.iter(|| {
            let (flange, jacobian) = arm.fk_jacobian(black_box(&q));
            llc.step(&ArmLlcInput {
                flange,
                jacobian,
                goal,
                goal_twist: input.goal_twist,
            })
            .unwrap()
        })
    });
}

fn bench_llc_finger<M: Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    let chain = finger();
    let lo = SVector::<f64, 4>::from_fn(|i, _| chain.limits()[i].lower);
    let hi = SVector::<f64, 4>::from_fn(|i, _| chain.limits()[i].upper);
    let llc = FingerLlc::new(FingerLlcConfig::default(), lo, hi).unwrap();
    let q = SVector::<f64, 4>::new(0.1, 0.6, 0.8, 0.5);
    let (pose, j) = chain.fk_jacobian(&q);
    let input = FingerLlcInput {
        q,
        jacobian: j.fixed_rows::<3>(0).into_owned(),
        tip: pose.translation.vector,
        tip_ref: pose.translation.vector + Vector3::new(0.002, -0.001, 0.001),
        tip_vel_ref: Vector3::new(0.01, 0.0, -0.005),
    };
    c.bench_function(&format!("{tag}/llc_finger_step_law"), |b| {
        b.iter(|| llc.step(black_box(&input)).unwrap())
    });
    c.bench_function(&format!("{tag}/llc_finger_step_with_kinematics"), |b| {
        b.iter(|| {
            let (pose, j) = chain.fk_jacobian(black_box(&q));
            llc.step(&FingerLlcInput {
                q,
                jacobian: j.fixed_rows::<3>(0).into_owned(),
                tip: pose.translation.vector,
                tip_ref: input.tip_ref,
                tip_vel_ref: input.tip_vel_ref,
            })
            .unwrap()
        })
    });
}

fn bench_parts<M: Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    let j6 = puma260().jacobian(&SVector::<f64, 6>::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2));
    let d = Damping::default();
    c.bench_function(&format!("{tag}/pinv_6x6"), |b| {
        b.iter(|| RegularizedPinv::new(black_box(&j6), &d, None).unwrap())
    });
    let j34 = SMatrix::<f64, 3, 4>::new(
        0.05, 0.02, 0.01, 0.0, 0.0, 0.04, 0.03, 0.01, 0.01, 0.0, 0.02, 0.03,
    );
    c.bench_function(&format!("{tag}/pinv_3x4"), |b| {
        b.iter(|| RegularizedPinv::new(black_box(&j34), &d, None).unwrap())
    });
    let r = Rotation3::from_euler_angles(0.3, -0.5, 1.0);
    let ra = Rotation3::from_euler_angles(0.1, 0.2, 0.3);
    c.bench_function(&format!("{tag}/rotation_error"), |b| {
        b.iter(|| rotation_error(black_box(&r), black_box(&ra), DEFAULT_SIN_EPS))
    });
}

/// Thread CPU time (CLOCK_THREAD_CPUTIME_ID): the cost of a cycle without the time the
/// thread spends descheduled, which dominates wall time on a loaded 2-core machine.
struct CpuTime;

fn thread_cpu_now() -> std::time::Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    std::time::Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

impl Measurement for CpuTime {
    type Intermediate = std::time::Duration;
    type Value = std::time::Duration;
    fn start(&self) -> Self::Intermediate {
        thread_cpu_now()
    }
    fn end(&self, i: Self::Intermediate) -> Self::Value {
        thread_cpu_now().saturating_sub(i)
    }
    fn add(&self, v1: &Self::Value, v2: &Self::Value) -> Self::Value {
        *v1 + *v2
    }
    fn zero(&self) -> Self::Value {
        std::time::Duration::ZERO
    }
    fn to_f64(&self, value: &Self::Value) -> f64 {
        value.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        // values are nanoseconds, as for wall time
        const WALL: &WallTime = &WallTime;
        WALL.formatter()
    }
}

fn wall(c: &mut Criterion) {
    bench_mlc(c, "wall");
    bench_llc_arm(c, "wall");
    bench_llc_finger(c, "wall");
    bench_parts(c, "wall");
}

fn cpu(c: &mut Criterion<CpuTime>) {
    bench_mlc(c, "cpu");
    bench_llc_arm(c, "cpu");
    bench_llc_finger(c, "cpu");
    bench_parts(c, "cpu");
}

criterion_group!(laws_wall, wall);
criterion_group! {
    name = laws_cpu;
    config = Criterion::default().with_measurement(CpuTime);
    targets = cpu
}
criterion_main!(laws_wall, laws_cpu);
