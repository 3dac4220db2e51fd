//! The per-cycle path does not allocate (house rule), counted by a global allocator: the
//! law part alone allocates nothing; the whole cycle through in-process ports allocates
//! only what its two `Publisher::publish` calls do inside the runtime.

use handarm_llc_finger::{Config, FingerCore, FingerInputs, FingerVector, LlcFinger, Safety};
use handarm_model::HandArm;
use handarm_msgs::{FingerJointState, FingertipRef, Header};
use handarm_runtime::{ClockMode, Health, Runtime, Tick};
use handarm_testkit::allocations;
use nalgebra::Vector3;

const I: usize = 0;

fn q0() -> FingerVector {
    FingerVector::new(0.0, 0.2, 0.3, 0.2)
}

fn js(q: &FingerVector) -> FingerJointState {
    FingerJointState::new(Header::default(), I as u32, q, &FingerVector::zeros())
}

#[test]
fn finger_cycles_do_not_allocate() {
    let model = HandArm::load_shipped().unwrap();
    let core = FingerCore::new(&model, I, &Config::default()).unwrap();
    let x = model.fingers[I]
        .fk(&(q0() + FingerVector::new(0.1, 0.2, 0.15, 0.1)))
        .translation
        .vector;
    let r = FingertipRef::new(Header::default(), I as u32, &x, &Vector3::zeros());
    let mut health = Health::new();
    let mut q = q0();
    let before = allocations();
    for _ in 0..200 {
        let out = core.step(
            &FingerInputs {
                joints: Some(js(&q)),
                tip_ref: Some(r),
            },
            2e-3,
            &mut health,
        );
        q += out.vel_ref * 2e-3;
    }
    assert_eq!(allocations() - before, 0, "the law part allocates");
    assert!(!health.is_safe());

    let domain = format!("t{}-fgralloc", std::process::id());
    let rt = Runtime::new(&domain, "test").unwrap();
    let mut llc = LlcFinger::new(&rt, core, &Safety::default()).unwrap();
    let n = rt.names().clone();
    let mut js_pub = rt
        .publisher::<FingerJointState>(&n.finger_joint_state(I))
        .unwrap();
    let mut ref_pub = rt.publisher::<FingertipRef>(&n.finger_tip_ref(I)).unwrap();
    let tick = |k: u64| Tick {
        k,
        t_ns: 1_000_000 + k * 2_000_000,
        dt_ns: 2_000_000,
        mode: ClockMode::Realtime,
    };
    // The runtime's publish allocates inside iceoryx2's send (a runtime matter): measure one
    // bare publish, and require that the cycle, which publishes twice, adds nothing to it.
    let mut worst = 0;
    let mut per_publish = usize::MAX;
    for k in 0..200 {
        let t = tick(k);
        let a = allocations();
        js_pub.publish(t.t_ns - 500_000, js(&q0())).unwrap();
        per_publish = per_publish.min(allocations() - a);
        ref_pub.publish(t.t_ns - 500_000, r).unwrap();
        let b = allocations();
        llc.cycle(&t, &mut health).unwrap();
        if k >= 3 {
            worst = worst.max(allocations() - b);
        }
    }
    assert!(
        per_publish <= 1,
        "a bare publish allocates {per_publish} times"
    );
    assert!(
        worst <= 2 * per_publish,
        "the cycle allocates {worst} times, its two publishes {}",
        2 * per_publish
    );
    assert!(!health.is_safe());
    assert!(llc.last().unwrap().law.is_some());
}
