//! Faults injected into a running system (real-time mode, where wall-clock freshness
//! bounds apply): a killed controller, a NaN on a topic.

use std::time::{Duration, Instant};

use handarm_msgs::PalmGoal;
use handarm_msgs::codes::{SafeReason, TaskPhase};
use handarm_runtime::monotonic_ns;
use handarm_system_tests::{Observer, Scratch};

/// vllc-finger's freshness bound on `finger/<i>/joint_vel_ref`, plus one status period
/// (status is published at 10 Hz) and scheduling slack on a shared machine.
const SAFE_WITHIN: Duration = Duration::from_millis(100 + 100 + 100);

#[test]
fn killing_an_llc_finger_makes_its_vllc_safe_and_the_launcher_name_it() {
    let s = Scratch::new("kill");
    let launcher = s.spawn("launch/sim.toml", &["--quiet"]);
    let mut obs = Observer::new(&s, "test-observer", "vllc-finger-1");
    obs.wait_for_phase(TaskPhase::Close, Duration::from_secs(60));
    let victim = s.pid_of("llc-finger-1", Duration::from_secs(5));
    let killed = Instant::now();
    // SAFETY: SIGKILL to a child of our launcher.
    unsafe { libc::kill(victim as i32, libc::SIGKILL) };
    let safe = obs.wait_for_safe(Duration::from_secs(3));
    let out = launcher.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let (when, why, _) = safe.expect("vllc-finger-1 never reported SAFE");
    let after = when - killed;
    assert!(
        after <= SAFE_WITHIN,
        "vllc-finger-1 went SAFE ({why:?}) {after:?} after the kill (bound {SAFE_WITHIN:?})"
    );
    assert!(
        matches!(why, SafeReason::StaleInput | SafeReason::Estop),
        "vllc-finger-1 SAFE for {why:?}"
    );
    assert_eq!(
        out.status.code(),
        Some(3),
        "a child's death ends the run with exit code 3"
    );
    assert!(
        err.contains("\"llc-finger-1\" died") && err.contains("SIGKILL"),
        "launcher stderr must name the child and its status:\n{err}"
    );
    drop(obs);
    s.assert_no_shm_leftovers();
}

#[test]
fn a_nan_palm_goal_is_rejected_and_llc_arm_goes_safe() {
    let s = Scratch::new("nan");
    let launcher = s.spawn("launch/sim.toml", &["--quiet"]);
    let mut obs = Observer::new(&s, "test-injector", "llc-arm");
    let mut goal = obs
        .rt
        .publisher::<PalmGoal>(&obs.rt.names().arm_palm_goal())
        .unwrap();
    obs.wait_for_phase(TaskPhase::Approach, Duration::from_secs(60));
    let mut bad = PalmGoal::default();
    bad.pose.position[2] = f64::NAN;
    // Keep injecting until llc-arm reports SAFE: a new publisher's first samples can reach
    // the subscriber only once it has seen the connection, and mlc-master (100 Hz)
    // overwrites the goal; llc-arm (500 Hz) must read one NaN sample among them.
    let t0 = Instant::now();
    let mut safe = None;
    while safe.is_none() && t0.elapsed() < Duration::from_secs(3) {
        goal.publish(monotonic_ns(), bad).unwrap();
        safe = obs.wait_for_safe(Duration::from_millis(2));
    }
    // SAFETY: SIGINT to our own child: an orderly stop.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
    let out = launcher.wait_with_output().unwrap();
    let (_, why, _) = safe.expect("llc-arm never reported SAFE after a NaN goal");
    assert_eq!(
        why,
        SafeReason::NonFinite,
        "llc-arm SAFE for the wrong reason"
    );
    assert_eq!(out.status.code(), Some(130), "Ctrl-C ends the run with 130");
    drop(goal);
    drop(obs);
    s.assert_no_shm_leftovers();
}
