//! The `vllc-finger` process in lockstep against this test as the clock master and the plant
//! (plant-sim's world model, `handarm_plant::Plant`, finger 1 driven by the process): every
//! tick's command is stamped t_k and computed from the sensors stamped t_k, the finger tracks
//! the reference with its tendons taut, two runs give identical commands bit for bit, and
//! when the sensors stop the process goes SAFE on the simulated clock.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use handarm_model::HandArm;
use handarm_msgs::codes::{ProcessState, SafeReason};
use handarm_msgs::{FingerJointVelRef, FingerSensors, MotorCmd, ProcessStatus};
use handarm_plant::{Plant, PlantInputs, Scene};
use handarm_runtime::{InputKind, LockstepMaster, Runtime, StopFlag, clean_domain};

/// Kills and reaps the child when dropped.
struct ChildGuard(Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Cleans the domain's iceoryx2 files when dropped (declared first: drops last).
struct Domain(String);

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = clean_domain(&self.0);
    }
}

const TIMEOUT: Duration = Duration::from_secs(5);

struct Run {
    /// the command bits of every tick
    commands: Vec<[u64; 5]>,
    /// least T1-T4 tension of finger 1 over the run, N
    min_tension: f64,
    /// largest |q - q_ref| of finger 1 over the tracking part, rad
    max_err: f64,
    /// the last status of the process
    status: ProcessStatus,
}

/// `ticks` ticks with sensors and reference, then `quiet` ticks without sensors.
fn run(tag: &str, ticks: u64, quiet: u64) -> Run {
    let domain = Domain(format!("t{}-vllcls-{tag}", std::process::id()));
    let rt = Runtime::new(&domain.0, "plant-sim").expect("runtime");
    let names = rt.names().clone();
    let mut sensors = rt
        .publisher::<FingerSensors>(&names.hw_finger_sensors(1))
        .unwrap();
    let mut refs = rt
        .publisher::<FingerJointVelRef>(&names.finger_joint_vel_ref(1))
        .unwrap();
    let mut cmds = rt
        .subscriber::<MotorCmd>(&names.hw_finger_motor_cmd(1), InputKind::Sensor)
        .unwrap();
    let mut status = rt
        .subscriber::<ProcessStatus>(&names.status("vllc-finger-1"), InputKind::Sensor)
        .unwrap();
    let mut master = LockstepMaster::new(&rt, 1_000_000, TIMEOUT).expect("master");

    let child = Command::new(env!("CARGO_BIN_EXE_vllc-finger"))
        .args([
            "--domain",
            &domain.0,
            "--clock",
            "lockstep",
            "--tick-rate",
            "1000",
        ])
        .args(["--finger", "1", "--lockstep-timeout-ms", "5000"])
        .arg("--robot-urdf")
        .arg(handarm_model::shipped_urdf())
        .arg("--robot-tendons")
        .arg(handarm_model::shipped_toml())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn vllc-finger");
    let _child = ChildGuard(child);
    master
        .wait_for(&["vllc-finger-1"], TIMEOUT, &StopFlag::new())
        .expect("vllc-finger-1 registers");

    let model = HandArm::load_shipped().unwrap();
    let scene =
        Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml"))
            .expect("scene");
    let mut plant = Plant::new(&model, &scene).expect("plant");
    let mut inputs = PlantInputs::default();
    // the other fingers hold their motors where they start (a crude PD, enough for 0.4 s)
    let hold: Vec<_> = (0..4).map(|i| plant.drive(i).alpha).collect();
    let mut q_ref = nalgebra::Vector4::from(plant.finger_state(1).0);
    let mut out = Run {
        commands: Vec::new(),
        min_tension: f64::INFINITY,
        max_err: 0.0,
        status: ProcessStatus::default(),
    };
    for _ in 0..ticks + quiet {
        let tick = master.tick();
        let s = plant.finger_sensors(1);
        if tick.k < ticks {
            let sample = FingerSensors {
                finger: 1,
                joint_angles: s.joint_angles,
                motor_angles: s.motor_angles,
                motor_velocities: s.motor_velocities,
                ..Default::default()
            };
            sensors.publish_at(&tick, sample).unwrap();
        }
        // llc-finger's reference (a peer input: used from the next tick on)
        let t = tick.t_ns as f64 * 1e-9;
        let r = if t < 0.1 {
            0.0
        } else {
            0.4 * (10.0 * (t - 0.1)).sin()
        };
        let q_dot_ref = [0.5 * r, r, -r, r];
        refs.publish_at(
            &tick,
            FingerJointVelRef {
                finger: 1,
                q_dot_ref,
                ..Default::default()
            },
        )
        .unwrap();
        master.step().expect("tick acked");
        let c = *cmds.read(&tick).unwrap().expect("a motor command");
        assert_eq!(
            c.header.stamp_ns, tick.t_ns,
            "command of tick {} not stamped t_k",
            tick.k
        );
        out.commands.push(c.voltage.map(f64::to_bits));
        inputs.motor_cmd[1] = c.voltage;
        for i in [0, 2, 3] {
            let d = plant.drive(i);
            let u = (hold[i] - d.alpha) * 20.0 - d.alpha_d * 0.1;
            inputs.motor_cmd[i] = u.into();
        }
        plant.tick(&inputs).expect("plant");
        if tick.k < ticks {
            let f = plant.tendon_tensions(1);
            out.min_tension = f[..4].iter().fold(out.min_tension, |m, &x| m.min(x));
            // the reference applied during this tick was published at the previous one
            let q = nalgebra::Vector4::from(plant.finger_state(1).0);
            out.max_err = out.max_err.max((q - q_ref).amax());
            q_ref += nalgebra::Vector4::from(q_dot_ref) * 1e-3;
        }
        if let Some(s) = status.latest().unwrap() {
            out.status = *s;
        }
    }
    out
}

#[test]
fn lockstep_commands_are_stamped_t_k_deterministic_and_go_safe_on_simulated_time() {
    let a = run("a", 400, 0);
    eprintln!(
        "lockstep: min T1-T4 tension {} N, max joint error {} rad",
        a.min_tension, a.max_err
    );
    assert!(a.min_tension > 0.0, "T1-T4 went slack: {} N", a.min_tension);
    // (the reference swings the joints by up to 0.08 rad: standing still would fail this)
    assert!(a.max_err < 0.02, "joint tracking error {} rad", a.max_err);
    assert_eq!(
        a.status.state,
        ProcessState::Running.code(),
        "{:?}",
        a.status
    );
    let b = run("b", 400, 150);
    assert_eq!(
        a.commands[..],
        b.commands[..400],
        "two lockstep runs differ"
    );
    // 20 ms freshness bound, then the next 100 ms status sample: SAFE within 150 ticks
    assert_eq!(b.status.state, ProcessState::Safe.code(), "{:?}", b.status);
    assert_eq!(b.status.safe_reason, SafeReason::StaleInput.code());
    assert_eq!(b.status.safe_input, 0);
    // without sensors: zero voltage
    assert_eq!(b.commands.last().unwrap(), &[0u64; 5]);
}
