//! Helpers shared by the plant-sim process tests and the lockstep bench: unique domains,
//! the `plant-sim` child (killed on drop), a lockstep test participant.
#![allow(dead_code, unreachable_pub, missing_docs)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use handarm_msgs::codes::TaskPhase;
use handarm_msgs::{ArmJointState, ArmJointVelRef, MotorCmd, ProcessStatus, TaskState};
use handarm_runtime::{InputKind, LockstepParticipant, Runtime, RuntimeError, StopFlag};

/// A domain no other test uses; its iceoryx2 files are removed on drop (declare it first).
pub struct Domain(pub String);

impl Domain {
    pub fn new(test: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        Self(format!("t{}-{n}-ps-{test}", std::process::id()))
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = handarm_runtime::clean_domain(&self.0);
    }
}

/// A scratch folder under the target dir, removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(domain: &Domain) -> Self {
        let p = std::env::temp_dir().join(format!("plant-sim-{}", domain.0));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }
    pub fn summary(&self) -> String {
        std::fs::read_to_string(self.0.join("plant-sim.json")).expect("plant-sim.json")
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub fn thesis_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml")
}

/// `plant-sim` as a child: SIGTERM then SIGKILL on drop; stderr collected.
pub struct PlantSim {
    pub child: Option<Child>,
    stderr: Option<std::thread::JoinHandle<String>>,
}

impl PlantSim {
    /// Spawns plant-sim in `domain` with the shipped robot, `scene`, and `args`.
    pub fn spawn(domain: &str, scene: &Path, args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_plant-sim"))
            .args(["--domain", domain])
            .arg("--robot-urdf")
            .arg(handarm_model::shipped_urdf())
            .arg("--robot-tendons")
            .arg(handarm_model::shipped_toml())
            .arg("--scene")
            .arg(scene)
            .args(args)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn plant-sim");
        let mut err = child.stderr.take().expect("stderr");
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = err.read_to_string(&mut s);
            s
        });
        Self {
            child: Some(child),
            stderr: Some(stderr),
        }
    }

    /// Spawns plant-sim on the thesis scene as the lockstep clock master at 1 kHz ticks
    /// for `participants` participants, with `args` after those.
    pub fn lockstep(domain: &str, participants: usize, args: &[&str]) -> Self {
        let n = participants.to_string();
        let mut all = vec![
            "--clock",
            "lockstep",
            "--tick-rate",
            "1000",
            "--participants",
        ];
        all.push(&n);
        all.extend_from_slice(args);
        Self::spawn(domain, &thesis_scene(), &all)
    }

    /// Waits for the exit (panics after `timeout`); returns the status and the whole stderr.
    pub fn wait(&mut self, timeout: Duration) -> (ExitStatus, String) {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut().expect("child");
        let status = loop {
            if let Some(st) = child.try_wait().expect("try_wait") {
                break st;
            }
            assert!(
                Instant::now() < deadline,
                "plant-sim did not exit within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        self.child = None;
        let err = self
            .stderr
            .take()
            .map(|h| h.join().unwrap())
            .unwrap_or_default();
        (status, err)
    }

    /// SIGTERM (orderly stop).
    pub fn term(&self) {
        if let Some(c) = &self.child {
            // SAFETY: a signal to our own child by pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
    }
}

impl Drop for PlantSim {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            // SAFETY: a signal to our own child by pid.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            let deadline = Instant::now() + Duration::from_secs(2);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// How the test participant behaves.
#[derive(Debug, Clone, Copy)]
pub struct Participant {
    /// ack this many ticks (then bye, or go silent)
    pub ticks: Option<u64>,
    /// after the last ack: true = say bye, false = stay registered and silent
    pub bye: bool,
    /// publish commands computed from the sensors of t_k (a closed loop)
    pub control: bool,
    /// wall-clock timeout for a tick
    pub timeout: Duration,
    /// with `control`: a NaN in every arm joint velocity command
    pub nan_arm: bool,
    /// publish `task/state` every tick, phase `Done` from this tick on
    pub done_at: Option<u64>,
    /// the phase published from `done_at` on (`Done` or `Failed`)
    pub end_phase: TaskPhase,
    /// spin this long for each ring before sleeping (`LockstepParticipant::set_spin`)
    pub spin: Duration,
}

impl Participant {
    /// Acks `ticks` ticks with closed-loop commands, then says bye.
    pub fn acking(ticks: Option<u64>, timeout: Duration) -> Self {
        Self {
            ticks,
            bye: true,
            control: true,
            timeout,
            nan_arm: false,
            done_at: None,
            end_phase: TaskPhase::Done,
            spin: Duration::ZERO,
        }
    }
}

/// What the participant saw.
#[derive(Debug, Default)]
pub struct Seen {
    /// the ticks it acked, in order
    pub ticks: Vec<u64>,
    /// wall time from the first tick to the last ack
    pub wall: Duration,
    /// joint-state stamps equal to t_k at every tick
    pub stamps_ok: bool,
    /// when a silent participant stopped being silent (`bye: false`)
    pub silent_until: Option<Instant>,
    /// `state` codes of the `status/plant-sim` samples seen while ticking
    pub plant_states: Vec<u32>,
}

/// Runs a lockstep participant `name` in `domain` (period 1) until its tick budget is spent
/// or the clock stops (a clock timeout after at least one tick ends it quietly).
pub fn participate(domain: &str, name: &str, how: Participant) -> Seen {
    let rt = Runtime::new(domain, name).expect("runtime");
    let names = rt.names().clone();
    let mut joints = rt
        .subscriber::<ArmJointState>(&names.arm_joint_state(), InputKind::Sensor)
        .unwrap();
    let mut arm = rt
        .publisher::<ArmJointVelRef>(&names.arm_joint_vel_ref())
        .unwrap();
    let mut motor = rt
        .publisher::<MotorCmd>(&names.hw_finger_motor_cmd(1))
        .unwrap();
    let mut task = rt.publisher::<TaskState>(&names.task_state()).unwrap();
    let mut plant_status = rt
        .subscriber::<ProcessStatus>(&names.status("plant-sim"), InputKind::Sensor)
        .unwrap();
    let mut part = LockstepParticipant::new(&rt, 1, how.timeout).expect("participant");
    part.set_spin(how.spin);
    let stop = StopFlag::new();
    let mut seen = Seen {
        stamps_ok: true,
        ..Default::default()
    };
    let mut first: Option<Instant> = None;
    let mut last_ack = Instant::now();
    loop {
        if how.ticks.is_some_and(|n| seen.ticks.len() as u64 >= n) {
            break;
        }
        let clock = match part.next_tick(&stop) {
            Ok(Some(c)) => c,
            Ok(None) => break,
            Err(RuntimeError::ClockTimeout { .. }) if !seen.ticks.is_empty() => break,
            Err(e) => panic!("{name}: {e}"),
        };
        first.get_or_insert_with(Instant::now);
        let tick = part.tick_of(&clock);
        if let Some(s) = plant_status.latest().unwrap() {
            seen.plant_states.push(s.state);
        }
        let js = joints.read(&tick).unwrap().copied();
        if js.is_none_or(|s| s.header.stamp_ns != tick.t_ns) {
            seen.stamps_ok = false;
        }
        if how.control {
            let q = js.map_or([0.0; 6], |s| s.q);
            let t = tick.t_ns as f64 * 1e-9;
            let mut c = ArmJointVelRef::default();
            // a smooth joint-velocity wave, with feedback on q so the run is a closed loop
            c.q_dot_ref[0] = 0.3 * (6.0 * t).sin() - 0.5 * q[0];
            c.q_dot_ref[4] = -0.2 * (4.0 * t).sin();
            if how.nan_arm {
                c.q_dot_ref[2] = f64::NAN;
            }
            arm.publish_at(&tick, c).unwrap();
            let mut m = MotorCmd {
                finger: 1,
                ..Default::default()
            };
            m.voltage[1] = 0.05 * (10.0 * t).sin();
            motor.publish_at(&tick, m).unwrap();
        }
        if let Some(done) = how.done_at {
            let phase = if clock.tick >= done {
                how.end_phase
            } else {
                TaskPhase::Manipulate
            };
            let state = TaskState {
                phase_kind: phase.code(),
                grasp_closed: [1, 1, 1, 0],
                ..Default::default()
            };
            task.publish_at(&tick, state).unwrap();
        }
        part.ack(&clock).unwrap();
        last_ack = Instant::now();
        seen.ticks.push(clock.tick);
    }
    seen.wall = first.map_or(Duration::ZERO, |f| last_ack - f);
    if how.bye {
        part.bye().unwrap();
    } else {
        // silent but alive: the master must time out on us, not see a bye
        std::thread::sleep(how.timeout);
        seen.silent_until = Some(Instant::now());
        drop(part);
    }
    seen
}
