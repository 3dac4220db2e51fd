//! Per-cycle cost of the sequencer in a coordinated phase (the MLC law (4.1)-(4.32) plus the
//! task logic), on the shipped task in the ideal kinematic loop.

use criterion::{Criterion, criterion_group, criterion_main};
use handarm_control::frames::integrate_pose;
use handarm_mlc_master::{SeqInput, Sequencer, Task};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let task = Task::load(&root.join("tasks/thesis.toml")).unwrap();
    let palm0 = Isometry3::from_parts(
        Translation3::new(0.37, 0.127, 0.084),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, std::f64::consts::FRAC_PI_2),
    );
    let open = task.open_tips();
    let mut seq = Sequencer::new(task, None).unwrap();
    let mut x = SeqInput::kinematic(palm0, open);
    let dt = 0.01;
    let mut t = 0.0;
    // run the ideal loop into the lift
    while seq.phase_index() < 2 {
        let o = seq.step(t, dt, &x);
        x.palm = integrate_pose(&o.palm_goal, &o.palm_twist, dt);
        for i in 0..4 {
            x.tips[i] = o.tip_ref[i] + o.tip_vel[i] * dt;
        }
        t += dt;
    }
    c.bench_function("sequencer step, coordinated (lift)", |b| {
        // the same inputs each iteration: p' keeps integrating, the cost is that of a cycle
        b.iter(|| black_box(seq.step(black_box(t), dt, black_box(&x))))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
