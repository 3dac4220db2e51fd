//! System tests of the servo-bus finger: finger 1 on a Dynamixel servo bus
//! (`launch/sim-hw-finger.toml`: vllc-finger-1 on the dynamixel backend, dxl-emu bridged to
//! plant-sim's finger 1), real time.
//!
//! - the whole thesis task completes within the bounds of the real-time test of
//!   `thesis_task.rs` (object within 5 mm / 0.05 rad of its place, tendons tense), with the
//!   same bounds for finger 1 (the 4 Mbaud bus runs at the VLLC's 1 kHz, no loosening
//!   needed), and the bus ran at >= 900 Hz without a latched fault;
//! - CRC errors injected at 1 % of the replies (far below the latch threshold of 15 in a row)
//!   are survived (vllc-finger-1 never SAFE) and counted (the backend's count matches the
//!   emulator's corrupted replies);
//! - a servo that stops answering latches SAFE on `status/vllc-finger-1` (reason Internal,
//!   the hardware input) within [`DEAD_LATCH_WITHIN`], and the launcher exits non-zero
//!   naming vllc-finger-1.

use std::time::{Duration, Instant};

use handarm_msgs::codes::{SafeReason, TaskPhase};
use handarm_system_tests::{Observer, Scratch};
use serde_json::Value;

const LAUNCH: &str = "launch/sim-hw-finger.toml";

/// The index of the hardware input in `status/vllc-finger-<i>` (`handarm_vllc_finger`'s
/// `HARDWARE_INPUT`).
const HARDWARE_INPUT: u32 = 2;

/// A dead servo latches after 15 failed exchanges in a row and 0.2 s of silence
/// (`bins/vllc-finger/config/bus/finger1.toml`); plus the emulator's control-file poll
/// (20 ms), one status period (100 ms) and scheduling slack on a shared machine.
const DEAD_LATCH_WITHIN: Duration = Duration::from_millis(200 + 20 + 100 + 280);

fn json(s: &Scratch, file: &str) -> Value {
    let path = s.run_dir().join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn crc_counted(bus: &Value) -> u64 {
    bus["servos"]
        .as_array()
        .expect("servos")
        .iter()
        .map(|s| s["crc_errors"].as_u64().unwrap())
        .sum()
}

#[test]
fn thesis_task_completes_with_finger_1_on_the_servo_bus() {
    let s = Scratch::new("hw-task");
    let run = s.launch(LAUNCH, &["--quiet"]);
    run.assert_success();
    assert_eq!(run.summary["task"]["result"], "ok");
    let pos = run.num("/plant/final_pos_err_m");
    let rot = run.num("/plant/final_rot_err_rad");
    assert!(pos < 5e-3, "final position error {pos} m");
    assert!(rot < 0.05, "final orientation error {rot} rad");
    for t in run.summary["plant"]["min_tension_t1_t4_n"]
        .as_array()
        .unwrap()
    {
        assert!(t.as_f64().unwrap() > 0.0, "a tendon went slack");
    }
    let bus = json(&s, "vllc-finger-1-bus.json");
    eprintln!("bus of finger 1 (master side): {bus}");
    eprintln!(
        "bus of finger 1 (emulator side): {}",
        json(&s, "dxl-emu-1.json")
    );
    assert_eq!(bus["fault"], Value::Null);
    let rate = bus["rate_hz"].as_f64().unwrap();
    assert!(rate >= 900.0, "bus cycle rate {rate} Hz");
    s.assert_no_shm_leftovers();
}

#[test]
fn crc_errors_below_the_threshold_are_survived_and_counted() {
    let s = Scratch::new("hw-crc");
    let launcher = s.spawn(
        LAUNCH,
        &["--quiet", "--arg", "dxl-emu-1=--crc-error-rate=0.01"],
    );
    let mut obs = Observer::new(&s, "test-observer", "vllc-finger-1");
    obs.wait_for_phase(TaskPhase::Manipulate, Duration::from_secs(60));
    let safe = obs.wait_for_safe(Duration::from_secs(1));
    // SAFETY: SIGINT to our own child: an orderly stop.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
    let out = launcher.wait_with_output().unwrap();
    assert!(
        safe.is_none(),
        "vllc-finger-1 went SAFE under 1 % CRC errors: {safe:?}"
    );
    assert_eq!(out.status.code(), Some(130), "Ctrl-C ends the run with 130");
    let bus = json(&s, "vllc-finger-1-bus.json");
    let emu = json(&s, "dxl-emu-1.json");
    let counted = crc_counted(&bus);
    let corrupted = emu["corrupted"].as_u64().unwrap();
    let replies = emu["replies"].as_u64().unwrap();
    eprintln!("{counted} CRC errors counted, {corrupted} injected in {replies} replies");
    assert_eq!(bus["fault"], Value::Null);
    assert!(
        corrupted >= replies / 200,
        "injection at 1 % gave {corrupted} of {replies}"
    );
    // every corrupted reply is counted, unless it came after its exchange's deadline (then
    // it is a timeout) or after the master's last exchange
    assert!(
        counted <= corrupted && counted * 10 >= corrupted * 8,
        "{counted} counted of {corrupted} corrupted"
    );
    drop(obs);
    s.assert_no_shm_leftovers();
}

#[test]
fn a_dead_servo_latches_safe_and_the_launcher_names_vllc_finger_1() {
    let s = Scratch::new("hw-dead");
    let control = s.dir.join("inject.toml");
    let arg = format!("dxl-emu-1=--control={}", control.display());
    let launcher = s.spawn(LAUNCH, &["--quiet", "--arg", &arg]);
    let mut obs = Observer::new(&s, "test-observer", "vllc-finger-1");
    obs.wait_for_phase(TaskPhase::Close, Duration::from_secs(60));
    assert!(obs.wait_for_safe(Duration::from_millis(200)).is_none());
    std::fs::write(&control, "dead = [13]\n").unwrap();
    let died = Instant::now();
    let safe = obs.wait_for_safe(Duration::from_secs(5));
    let out = launcher.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let (when, why, input) = safe.expect("vllc-finger-1 never reported SAFE");
    let after = when - died;
    eprintln!("servo 13 dead: vllc-finger-1 SAFE ({why:?}, input {input}) after {after:?}");
    assert!(
        after <= DEAD_LATCH_WITHIN,
        "SAFE {after:?} after the servo died (bound {DEAD_LATCH_WITHIN:?})"
    );
    assert_eq!((why, input), (SafeReason::Internal, HARDWARE_INPUT));
    // Two outcomes race, both naming vllc-finger-1: it exits on its fault (the launcher
    // names it, exit 3), or mlc-master sees it SAFE first and fails the task (exit 1, the
    // task's failure names it).
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(s.run_dir().join("summary.json")).unwrap())
            .unwrap();
    match out.status.code() {
        Some(3) => assert!(
            err.contains("\"vllc-finger-1\" died"),
            "launcher stderr must name vllc-finger-1:\n{err}"
        ),
        Some(1) => {
            assert_eq!(summary["ended"], "task_failed");
            let detail = summary["task"]["failure"]["detail"].as_str().unwrap_or("");
            assert!(detail.contains("vllc-finger-1"), "{:#}", summary["task"]);
        }
        other => panic!("the launcher must fail with 1 or 3, not {other:?}:\n{err}"),
    }
    let log = std::fs::read_to_string(s.run_dir().join("vllc-finger-1.log")).unwrap();
    assert!(
        log.contains("servo ID 13 (motor 3)") && log.contains("failed exchanges in a row"),
        "the fault is named in the log"
    );
    drop(obs);
    s.assert_no_shm_leftovers();
}
