//! System test of the servo-bus finger without joint sensors: `launch/sim-hw-finger.toml`
//! with vllc-finger-1's config (`bins/vllc-finger/config/realtime-loaded-dxl.toml`) switched
//! to `joint_sensors = "none"`, so finger 1's joint angles come from its motors alone: the
//! loaded estimate (4.68) from the motor angles and the servos' Present Current.
//!
//! - the whole thesis task completes, with the bounds of `hw_finger.rs`;
//! - the estimate vllc-finger-1 publishes on `finger/1/joint_state` stays within
//!   [`BOUND_RAD`] at its worst and [`RMS_BOUND_RAD`] rms of the plant's true joint angles
//!   (its exact Hall angles on `hw/finger/1/sensors`) on every joint over the loaded grasp:
//!   from the first coordinated
//!   phase (manipulate) to the release, the span the truth's own grasp bounds cover. Each
//!   estimate, stamped with vllc-finger-1's cycle, is compared with the newest truth sample
//!   not after it (the servos' reading it was made from is at most that new).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use handarm_msgs::codes::TaskPhase;
use handarm_msgs::{FingerJointState, FingerSensors, TaskState};
use handarm_runtime::InputKind;
use handarm_system_tests::{Observer, Scratch, root};
use serde_json::Value;

/// The bound on the joint estimate's largest error over the grasp, rad, every joint: near
/// enough to the truth for the VLLC's law and the LLC to hold the object on the estimate.
/// It holds while every process of the chain (plant-sim, the emulated servos, vllc-finger)
/// keeps its cycle, as here, where the test runs alone on the machine: the largest errors
/// come at the start of the manipulate phase, when joints 3 and 4 turn fastest under a
/// changing load, from the motor angle between Present Position ticks (on joint 4 one
/// tick, 1.53 mrad of motor angle, moves the estimate by about as much) and the estimate
/// trailing the joints by the age of the servos' reading; on a machine loaded enough for
/// the chain to miss cycles that age grows, and so does the error.
const BOUND_RAD: f64 = 2e-3;

/// The bound on the root mean square error over the grasp, rad, every joint: the estimate
/// is right on average, not only within a bound at its worst (no steady bias from the
/// friction or the stretch).
const RMS_BOUND_RAD: f64 = 0.5e-3;

/// The finger on the servo bus.
const FINGER: usize = 1;

/// Truth samples kept for matching, samples (1 kHz): far more than the bus's lag.
const TRUTH_KEPT: usize = 500;

/// The shipped servo-bus launch file with vllc-finger-1's config set to
/// `joint_sensors = "none"`, in `s`'s folder; returns the launch file's path.
fn variant(s: &Scratch) -> String {
    let cfg_path = root().join("bins/vllc-finger/config/realtime-loaded-dxl.toml");
    let cfg = std::fs::read_to_string(&cfg_path).unwrap();
    let (hall, bus) = ("joint_sensors = \"hall\"", "bus = \"bus/finger1.toml\"");
    assert!(cfg.contains(hall), "{} has no {hall:?}", cfg_path.display());
    assert!(cfg.contains(bus), "{} has no {bus:?}", cfg_path.display());
    let bus_abs = root().join("bins/vllc-finger/config/bus/finger1.toml");
    let cfg = cfg.replacen(hall, "joint_sensors = \"none\"", 1).replacen(
        bus,
        &format!("bus = {:?}", bus_abs.display().to_string()),
        1,
    );
    let new_cfg = s.dir.join("vllc-dxl-none.toml");
    std::fs::write(&new_cfg, cfg).unwrap();
    let launch = std::fs::read_to_string(root().join("launch/sim-hw-finger.toml")).unwrap();
    let shipped = "\"../bins/vllc-finger/config/realtime-loaded-dxl.toml\"";
    assert!(launch.contains(shipped), "the launch file has no {shipped}");
    let launch = launch
        .replacen(shipped, &format!("{:?}", new_cfg.display().to_string()), 1)
        .replace("\"../", &format!("\"{}/", root().display()));
    let path = s.dir.join("launch.toml");
    std::fs::write(&path, launch).unwrap();
    path.display().to_string()
}

/// Error statistics of one joint.
#[derive(Debug, Default, Clone, Copy)]
struct Errors {
    n: u64,
    max: f64,
    sum_sq: f64,
    sum: f64,
}

impl Errors {
    fn add(&mut self, e: f64) {
        self.n += 1;
        self.max = self.max.max(e.abs());
        self.sum_sq += e * e;
        self.sum += e;
    }

    fn rms(&self) -> f64 {
        (self.sum_sq / self.n.max(1) as f64).sqrt()
    }

    fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
}

#[test]
fn without_joint_sensors_the_loaded_estimate_completes_the_task_within_2_mrad_of_the_truth() {
    let s = Scratch::new("hw-none");
    let launch = variant(&s);
    let mut launcher = s.spawn(&launch, &["--quiet", "--no-record"]);
    let obs = Observer::new(&s, "test-estimate", "vllc-finger-1");
    let names = obs.rt.names().clone();
    let mut truth_tap = obs
        .rt
        .tap::<FingerSensors>(&names.hw_finger_sensors(FINGER))
        .unwrap();
    let mut est_tap = obs
        .rt
        .tap::<FingerJointState>(&names.finger_joint_state(FINGER))
        .unwrap();
    let mut task = obs
        .rt
        .subscriber::<TaskState>(&names.task_state(), InputKind::Sensor)
        .unwrap();
    let mut truth: VecDeque<(u64, [f64; 4])> = VecDeque::with_capacity(TRUTH_KEPT + 64);
    let mut errors = [Errors::default(); 4];
    let mut unmatched = 0u64;
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = launcher.try_wait().unwrap() {
            break st;
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "the run hangs");
        let phase = task.latest().unwrap().map_or(0, |t| t.phase_kind);
        let grasp = (TaskPhase::Manipulate.code()..TaskPhase::Release.code()).contains(&phase);
        truth_tap
            .drain(|t| {
                truth.push_back((t.header.stamp_ns, t.joint_angles));
                if truth.len() > TRUTH_KEPT {
                    truth.pop_front();
                }
            })
            .unwrap();
        est_tap
            .drain(|e| {
                if !grasp {
                    return;
                }
                let t = e.header.stamp_ns;
                match truth.iter().rev().find(|(s, _)| *s <= t) {
                    Some((_, q)) => {
                        for j in 0..4 {
                            errors[j].add(e.q[j] - q[j]);
                        }
                    }
                    None => unmatched += 1,
                }
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(2));
    };
    let (truth_lost, est_lost) = (truth_tap.lost(), est_tap.lost());
    drop((truth_tap, est_tap, task));
    drop(obs);
    let summary: Value = std::fs::read_to_string(s.run_dir().join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    for (j, e) in errors.iter().enumerate() {
        eprintln!(
            "joint {}: {} estimates in the grasp, error max {:.3} mrad, rms {:.3} mrad, mean {:+.3} mrad",
            j + 1,
            e.n,
            e.max * 1e3,
            e.rms() * 1e3,
            e.mean() * 1e3
        );
    }
    eprintln!(
        "unmatched {unmatched}, samples lost by the taps: truth {truth_lost}, estimate {est_lost}"
    );
    let out = launcher.wait_with_output().unwrap();
    assert!(
        status.success(),
        "launcher failed ({status}):\n{}\n{:#}",
        String::from_utf8_lossy(&out.stderr),
        summary["task"]
    );
    assert_eq!(summary["task"]["result"], "ok", "{:#}", summary["task"]);
    let pos = summary["plant"]["final_pos_err_m"].as_f64().unwrap();
    let rot = summary["plant"]["final_rot_err_rad"].as_f64().unwrap();
    assert!(pos < 5e-3, "final position error {pos} m");
    assert!(rot < 0.05, "final orientation error {rot} rad");
    for t in summary["plant"]["min_tension_t1_t4_n"].as_array().unwrap() {
        assert!(t.as_f64().unwrap() > 0.0, "a tendon went slack");
    }
    // the grasp lasts tens of seconds at 1 kHz: most of its estimates were compared
    for (j, e) in errors.iter().enumerate() {
        assert!(
            e.n > 10_000,
            "joint {}: only {} estimates compared",
            j + 1,
            e.n
        );
        assert!(
            e.max < BOUND_RAD,
            "joint {}: estimate off by up to {:.3} mrad in the grasp (bound {:.1})",
            j + 1,
            e.max * 1e3,
            BOUND_RAD * 1e3
        );
        assert!(
            e.rms() < RMS_BOUND_RAD,
            "joint {}: estimate off by {:.3} mrad rms in the grasp (bound {:.1})",
            j + 1,
            e.rms() * 1e3,
            RMS_BOUND_RAD * 1e3
        );
    }
    s.assert_no_shm_leftovers();
}
