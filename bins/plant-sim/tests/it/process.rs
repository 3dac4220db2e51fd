//! The `plant-sim` process: real-time publishing and orderly stop, lockstep ticks exactly as
//! acked and byte-identical summaries, a silent participant is a fault naming it, bad
//! scene and tick-rate mismatch fail at once.

use std::time::{Duration, Instant};

use crate::common::{Domain, Participant, PlantSim, Scratch, participate, thesis_scene};
use handarm_msgs::codes::{ProcessState, TaskPhase};
use handarm_msgs::{ArmJointState, FingerSensors};
use handarm_runtime::{InputKind, Runtime};

#[test]
fn realtime_publishes_at_the_tick_rate_and_stops_on_sigterm_writing_the_summary() {
    let domain = Domain::new("rt");
    let dir = Scratch::new(&domain);
    let rt = Runtime::new(&domain.0, "test-watch").unwrap();
    let names = rt.names().clone();
    let mut joints = rt
        .subscriber::<ArmJointState>(&names.arm_joint_state(), InputKind::Sensor)
        .unwrap();
    let mut sensors = rt
        .subscriber::<FingerSensors>(&names.hw_finger_sensors(2), InputKind::Sensor)
        .unwrap();
    let run_dir = dir.0.display().to_string();
    let mut sim = PlantSim::spawn(&domain.0, &thesis_scene(), &["--run-dir", &run_dir]);
    // wait for the first sample, then watch for 1 s
    let deadline = Instant::now() + Duration::from_secs(10);
    let first = loop {
        if let Some(s) = joints.latest().unwrap().copied() {
            break s;
        }
        assert!(Instant::now() < deadline, "no arm/joint_state within 10 s");
        std::thread::sleep(Duration::from_millis(1));
    };
    let first_sensor = loop {
        if let Some(s) = sensors.latest().unwrap().copied() {
            break s;
        }
        assert!(Instant::now() < deadline, "no hw/finger/2/sensors");
        std::thread::sleep(Duration::from_millis(1));
    };
    std::thread::sleep(Duration::from_secs(1));
    let last = *joints.latest().unwrap().unwrap();
    let last_sensor = *sensors.latest().unwrap().unwrap();
    let rate = |s0: u64, s1: u64, t0: u64, t1: u64| (s1 - s0) as f64 / ((t1 - t0) as f64 * 1e-9);
    let r = rate(
        first.header.seq,
        last.header.seq,
        first.header.stamp_ns,
        last.header.stamp_ns,
    );
    let rs = rate(
        first_sensor.header.seq,
        last_sensor.header.seq,
        first_sensor.header.stamp_ns,
        last_sensor.header.stamp_ns,
    );
    assert_eq!(last_sensor.finger, 2);
    // One sample per cycle of the 1 kHz loop: never faster; a loaded 2-core machine (other
    // builds running) makes it skip deadlines (overruns), so the lower bound is loose.
    assert!((500.0..=1010.0).contains(&r), "joint_state at {r} Hz");
    assert!((500.0..=1010.0).contains(&rs), "sensors at {rs} Hz");
    let wall_s = (last.header.stamp_ns - first.header.stamp_ns) as f64 * 1e-9;
    sim.term();
    let (status, err) = sim.wait(Duration::from_secs(5));
    assert!(status.success(), "plant-sim exit {status}: {err}");
    let json: serde_json::Value = serde_json::from_str(&dir.summary()).unwrap();
    let ticks = json["ticks"].as_u64().unwrap();
    let sim_s = json["sim_time_s"].as_f64().unwrap();
    assert!(
        (sim_s - ticks as f64 * 1e-3).abs() < 1e-9,
        "{sim_s} s for {ticks} ticks"
    );
    // it advanced with the wall clock (at least the watched second, at most a few more)
    assert!(
        sim_s > 0.9 * wall_s && sim_s < wall_s + 5.0,
        "sim {sim_s} s, watched {wall_s} s"
    );
    // no commands ever came: the watchdog held the servo at zero velocity
    assert!(err.contains("watchdog"), "{err}");
    assert!(json["max_arm_qdot_ratio"].as_f64().unwrap() < 0.05);
}

fn lockstep_run(tag: &str, ticks: u64) -> (String, Vec<u64>) {
    let domain = Domain::new(tag);
    let dir = Scratch::new(&domain);
    let run_dir = dir.0.display().to_string();
    let mut sim = PlantSim::lockstep(&domain.0, 1, &["--run-dir", &run_dir]);
    let seen = participate(
        &domain.0,
        "test-ctl",
        Participant::acking(Some(ticks), Duration::from_secs(10)),
    );
    let (status, err) = sim.wait(Duration::from_secs(10));
    assert!(status.success(), "plant-sim exit {status}: {err}");
    assert!(seen.stamps_ok, "a joint_state sample not stamped t_k");
    // the clock master reports itself running once it ticks, not "starting" for ever
    assert!(
        seen.plant_states
            .iter()
            .any(|&s| s == ProcessState::Running.code()),
        "status/plant-sim states {:?}",
        seen.plant_states
    );
    (dir.summary(), seen.ticks)
}

#[test]
fn lockstep_advances_exactly_the_acked_ticks_and_repeats_byte_for_byte() {
    let (a, ticks_a) = lockstep_run("ls-a", 400);
    let (b, ticks_b) = lockstep_run("ls-b", 400);
    assert_eq!(ticks_a, (0..400).collect::<Vec<_>>());
    assert_eq!(ticks_b, ticks_a);
    let json: serde_json::Value = serde_json::from_str(&a).unwrap();
    assert_eq!(json["ticks"].as_u64(), Some(400), "{a}");
    assert_eq!(
        json["sim_time_s"].as_f64(),
        Some(400.0 * 10.0 * 1e-4),
        "{a}"
    );
    // the participant's commands moved the arm (the closed loop ran)
    assert!(json["max_arm_qdot_ratio"].as_f64().unwrap() > 0.1, "{a}");
    assert_eq!(a, b, "two lockstep runs differ");
}

#[test]
fn a_participant_that_stops_acking_is_a_fault_naming_it() {
    let domain = Domain::new("stuck");
    let mut sim = PlantSim::lockstep(&domain.0, 1, &["--lockstep-timeout-ms", "300"]);
    let d = domain.0.clone();
    let part = std::thread::spawn(move || {
        participate(
            &d,
            "stuck-ctl",
            Participant {
                bye: false,
                control: false,
                ..Participant::acking(Some(50), Duration::from_secs(3))
            },
        )
    });
    let (status, err) = sim.wait(Duration::from_secs(10));
    let exited = Instant::now();
    let seen = part.join().unwrap();
    assert_eq!(seen.ticks.len(), 50);
    assert!(
        !status.success(),
        "plant-sim exited 0 on a silent participant: {err}"
    );
    assert!(
        err.contains("stuck-ctl") && err.contains("tick 50"),
        "{err}"
    );
    // the fault came within the 300 ms ack timeout of the silence, well before the
    // participant's own 3 s of silence ended
    assert!(
        seen.silent_until.is_some_and(|t| exited < t),
        "plant-sim waited past the ack timeout"
    );
}

#[test]
fn a_bad_scene_path_fails_at_once_naming_it() {
    let domain = Domain::new("badscene");
    let missing = std::env::temp_dir().join("no-such-dir-plant-sim/none.toml");
    let started = Instant::now();
    let mut sim = PlantSim::spawn(&domain.0, &missing, &[]);
    let (status, err) = sim.wait(Duration::from_secs(5));
    assert!(!status.success());
    assert!(err.contains("none.toml"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(3));
}

#[test]
fn with_wait_for_commands_the_world_holds_until_every_actuator_is_commanded() {
    use handarm_msgs::{ArmJointVelRef, MotorCmd};
    let domain = Domain::new("poweron");
    let dir = Scratch::new(&domain);
    let rt = Runtime::new(&domain.0, "test-ctl").unwrap();
    let names = rt.names().clone();
    let mut joints = rt
        .subscriber::<ArmJointState>(&names.arm_joint_state(), InputKind::Sensor)
        .unwrap();
    let mut arm = rt
        .publisher::<ArmJointVelRef>(&names.arm_joint_vel_ref())
        .unwrap();
    let mut motors: Vec<_> = (0..4)
        .map(|i| {
            rt.publisher::<MotorCmd>(&names.hw_finger_motor_cmd(i))
                .unwrap()
        })
        .collect();
    let run_dir = dir.0.display().to_string();
    let mut sim = PlantSim::spawn(
        &domain.0,
        &thesis_scene(),
        &["--run-dir", &run_dir, "--wait-for-commands"],
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while joints.latest().unwrap().is_none() {
        assert!(Instant::now() < deadline, "no arm/joint_state within 10 s");
        std::thread::sleep(Duration::from_millis(1));
    }
    // sensors flow, but with three of five actuators commanded the world stays at t = 0
    let publish = |arm: &mut handarm_runtime::Publisher<ArmJointVelRef>,
                   motors: &mut [handarm_runtime::Publisher<MotorCmd>],
                   fingers: usize| {
        let now = handarm_runtime::monotonic_ns();
        arm.publish(now, ArmJointVelRef::default()).unwrap();
        for (i, m) in motors.iter_mut().enumerate().take(fingers) {
            let c = MotorCmd {
                finger: i as u32,
                ..Default::default()
            };
            m.publish(now, c).unwrap();
        }
    };
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(500) {
        publish(&mut arm, &mut motors, 2);
        std::thread::sleep(Duration::from_millis(2));
    }
    let held = *joints.latest().unwrap().unwrap();
    // then every actuator: the world runs
    let t1 = Instant::now();
    while t1.elapsed() < Duration::from_millis(700) {
        publish(&mut arm, &mut motors, 4);
        std::thread::sleep(Duration::from_millis(2));
    }
    sim.term();
    let (status, err) = sim.wait(Duration::from_secs(5));
    assert!(status.success(), "plant-sim exit {status}: {err}");
    assert!(err.contains("every actuator commanded"), "{err}");
    let json: serde_json::Value = serde_json::from_str(&dir.summary()).unwrap();
    let sim_s = json["sim_time_s"].as_f64().unwrap();
    // only the last 0.7 s ran (plus scheduling slack), not the held 0.5 s
    assert!(sim_s > 0.3 && sim_s < 0.95, "simulated {sim_s} s");
    assert!(
        held.header.seq > 100,
        "sensors were published while holding"
    );
}

#[test]
fn a_bad_command_watchdog_fails_at_once_naming_the_flag() {
    let domain = Domain::new("badwatch");
    let mut sim = PlantSim::spawn(&domain.0, &thesis_scene(), &["--command-max-age-ms=-5"]);
    let (status, err) = sim.wait(Duration::from_secs(5));
    assert!(!status.success());
    assert!(
        err.contains("--command-max-age-ms") && err.contains("-5"),
        "{err}"
    );
}

#[test]
fn a_tick_rate_mismatch_fails_at_once_naming_both() {
    let domain = Domain::new("tickrate");
    let started = Instant::now();
    let mut sim = PlantSim::spawn(
        &domain.0,
        &thesis_scene(),
        &["--clock", "lockstep", "--tick-rate", "2000"],
    );
    let (status, err) = sim.wait(Duration::from_secs(5));
    assert!(!status.success());
    assert!(
        err.contains("tick_hz = 1000") && err.contains("--tick-rate is 2000"),
        "{err}"
    );
    assert!(started.elapsed() < Duration::from_secs(3));
}

#[test]
fn a_nan_arm_command_is_not_applied_and_is_counted() {
    let domain = Domain::new("nan");
    let dir = Scratch::new(&domain);
    let run_dir = dir.0.display().to_string();
    let mut sim = PlantSim::lockstep(
        &domain.0,
        1,
        &["--run-dir", &run_dir, "--log-format", "json"],
    );
    let seen = participate(
        &domain.0,
        "nan-ctl",
        Participant {
            nan_arm: true,
            ..Participant::acking(Some(200), Duration::from_secs(10))
        },
    );
    assert_eq!(seen.ticks.len(), 200);
    let (status, err) = sim.wait(Duration::from_secs(10));
    assert!(status.success(), "{err}");
    // every sample had a NaN: counted, and the servo held zero velocity: the arm moves only
    // by the servo's start transient (about 0.018 of a limit with no command at all, see
    // the log of a run without participants), where the same commands without the NaN
    // reach > 0.1 (the lockstep test)
    assert!(err.contains("\"non_finite\":200"), "{err}");
    let json: serde_json::Value = serde_json::from_str(&dir.summary()).unwrap();
    let ratio = json["max_arm_qdot_ratio"].as_f64().unwrap();
    assert!(ratio < 0.03, "arm moved: {ratio}");
}

#[test]
fn task_done_freezes_the_simulation_until_sigterm() {
    let domain = Domain::new("done");
    let dir = Scratch::new(&domain);
    let run_dir = dir.0.display().to_string();
    let mut sim = PlantSim::lockstep(
        &domain.0,
        1,
        &["--run-dir", &run_dir, "--log-format", "json"],
    );
    let seen = participate(
        &domain.0,
        "mlc-ctl",
        Participant {
            done_at: Some(120),
            bye: false,
            // after Done no tick may come: the participant's clock timeout ends it
            ..Participant::acking(None, Duration::from_millis(800))
        },
    );
    assert_eq!(
        seen.ticks,
        (0..=120).collect::<Vec<_>>(),
        "ticks after Done"
    );
    assert!(
        sim.child.as_mut().unwrap().try_wait().unwrap().is_none(),
        "plant-sim exited by itself"
    );
    sim.term();
    let (status, err) = sim.wait(Duration::from_secs(5));
    assert!(status.success(), "{err}");
    let json: serde_json::Value = serde_json::from_str(&dir.summary()).unwrap();
    // tick 120 (the Done one) was integrated, then the clock held
    assert_eq!(json["ticks"].as_u64(), Some(121));
}

#[test]
fn task_failed_freezes_the_clock_while_another_participant_waits() {
    let domain = Domain::new("failed");
    let dir = Scratch::new(&domain);
    let run_dir = dir.0.display().to_string();
    let mut sim = PlantSim::lockstep(
        &domain.0,
        2,
        &["--run-dir", &run_dir, "--log-format", "json"],
    );
    let d = domain.0.clone();
    // a controller that would go on acking for ever, and an MLC that fails at tick 100
    // and leaves (as mlc-master does on a phase timeout)
    let other = std::thread::spawn(move || {
        participate(
            &d,
            "other-ctl",
            Participant {
                control: false,
                ..Participant::acking(None, Duration::from_millis(1000))
            },
        )
    });
    let mlc = participate(
        &domain.0,
        "mlc-ctl",
        Participant {
            done_at: Some(100),
            end_phase: TaskPhase::Failed,
            ..Participant::acking(Some(101), Duration::from_secs(10))
        },
    );
    let other = other.join().unwrap();
    assert_eq!(mlc.ticks.len(), 101);
    assert_eq!(
        other.ticks,
        (0..=100).collect::<Vec<_>>(),
        "ticks after Failed"
    );
    sim.term();
    let (status, err) = sim.wait(Duration::from_secs(5));
    assert!(status.success(), "{err}");
    let json: serde_json::Value = serde_json::from_str(&dir.summary()).unwrap();
    assert_eq!(json["ticks"].as_u64(), Some(101));
}
