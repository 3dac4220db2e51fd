//! [`ConnectedPlant`]: the plant connected to its topics, with the command watchdogs and the
//! run's extremes. One tick is publish the sensors, read the commands, advance; both run
//! loops (`lockstep`, `realtime`) are made of these calls and differ only in when they
//! make them.

use handarm_msgs::codes::TaskPhase;
use handarm_msgs::{
    ArmJointState, ArmJointVelRef, FingerSensors as FingerSensorsMsg, MotorCmd, Pose, SimTruth,
    TaskState, Twist,
};
use handarm_runtime::{Finite, InputKind, Publisher, Runtime, Subscriber, Tick};
use nalgebra::Isometry3;

use super::cli::Setup;
use super::summary::{RunExtremes, RunSummary, support_target};
use super::verdict::{LoadedGrasp, TaskView, VerdictBounds};
use super::watchdog::{CommandWatch, Verdict};
use crate::{Plant, PlantError, PlantInputs};

/// The plant with its ports, watchdogs and run extremes: one tick's publish / read / advance.
pub struct ConnectedPlant {
    plant: Plant,
    steps_per_tick: u32,
    ticks: u64,
    inputs: PlantInputs,
    extremes: RunExtremes,
    grasp: LoadedGrasp,
    task_view: Option<TaskView>,
    bounds: VerdictBounds,
    target: Isometry3<f64>,
    arm_watch: CommandWatch,
    finger_watch: Vec<CommandWatch>,
    task_over: Option<u32>,
    joint_state: Publisher<ArmJointState>,
    sensors: Vec<Publisher<FingerSensorsMsg>>,
    truth: Publisher<SimTruth>,
    arm_cmd: Subscriber<ArmJointVelRef>,
    motor_cmd: Vec<Subscriber<MotorCmd>>,
    task: Subscriber<TaskState>,
}

impl std::fmt::Debug for ConnectedPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ConnectedPlant")
            .field("ticks", &self.ticks)
            .field("plant", &self.plant)
            .finish_non_exhaustive()
    }
}

fn finite(a: &[f64]) -> bool {
    a.iter().all(|x| x.is_finite())
}

impl ConnectedPlant {
    /// Builds the plant of `setup` and opens its ports on `rt`.
    pub fn new(setup: &Setup, rt: &Runtime) -> Result<ConnectedPlant, PlantError> {
        let plant = Plant::new(&setup.model, &setup.scene)?;
        let names = rt.names().clone();
        let limits = setup.model.arm.limits();
        let extremes = RunExtremes::new(std::array::from_fn(|j| limits[j].velocity));
        let mut sensors = Vec::with_capacity(4);
        let mut motor_cmd = Vec::with_capacity(4);
        for i in 0..4 {
            sensors.push(rt.publisher::<FingerSensorsMsg>(&names.hw_finger_sensors(i))?);
            motor_cmd
                .push(rt.subscriber::<MotorCmd>(&names.hw_finger_motor_cmd(i), InputKind::Sensor)?);
        }
        let mut world = ConnectedPlant {
            steps_per_tick: setup.scene.steps_per_tick(),
            ticks: 0,
            inputs: PlantInputs::default(),
            extremes,
            grasp: LoadedGrasp::new(setup.verdict.max_slide_m),
            task_view: None,
            bounds: setup.verdict,
            target: support_target(&setup.scene),
            arm_watch: CommandWatch::new(names.arm_joint_vel_ref(), setup.command_max_age_ns),
            finger_watch: (0..4)
                .map(|i| CommandWatch::new(names.hw_finger_motor_cmd(i), setup.command_max_age_ns))
                .collect(),
            task_over: None,
            joint_state: rt.publisher::<ArmJointState>(&names.arm_joint_state())?,
            sensors,
            truth: rt.publisher::<SimTruth>(&names.sim_truth())?,
            arm_cmd: rt
                .subscriber::<ArmJointVelRef>(&names.arm_joint_vel_ref(), InputKind::Sensor)?,
            motor_cmd,
            task: rt.subscriber::<TaskState>(&names.task_state(), InputKind::Sensor)?,
            plant,
        };
        world.extremes.observe(&world.plant);
        Ok(world)
    }

    /// Publishes `arm/joint_state`, `hw/finger/<i>/sensors`, `sim/truth` stamped `stamp_ns`.
    pub fn publish(&mut self, stamp_ns: u64) -> Result<(), PlantError> {
        let (q, q_dot) = self.plant.arm_state();
        self.joint_state.publish(
            stamp_ns,
            ArmJointState {
                q,
                q_dot,
                ..Default::default()
            },
        )?;
        for (i, port) in self.sensors.iter_mut().enumerate() {
            let s = self.plant.finger_sensors(i);
            port.publish(
                stamp_ns,
                FingerSensorsMsg {
                    finger: i as u32,
                    joint_angles: s.joint_angles,
                    motor_angles: s.motor_angles,
                    motor_velocities: s.motor_velocities,
                    ..Default::default()
                },
            )?;
        }
        let t = self.plant.truth();
        let mut truth = SimTruth {
            object_pose: Pose {
                position: t.object_position,
                orientation: t.object_orientation,
            },
            object_twist: Twist {
                linear: t.object_velocity,
                angular: t.object_angular_velocity,
            },
            ..Default::default()
        };
        for (i, c) in t.contacts.iter().enumerate() {
            if c.active {
                truth.contact_force[i] = c.force;
                truth.friction_margin[i] = c.margin;
                truth.contact_active[i] = 1;
            }
            truth.slip_count[i] = c.slips.min(u64::from(u32::MAX)) as u32;
        }
        self.truth.publish(stamp_ns, truth)?;
        Ok(())
    }

    /// Whether every actuator command (arm, four fingers) has arrived at least once.
    pub fn all_commands_seen(&self) -> bool {
        self.arm_watch.seen() && self.finger_watch.iter().all(CommandWatch::seen)
    }

    /// Reads the commands usable at `tick` (stamped at or before t_k in lockstep, the newest
    /// in real time) into the plant inputs; stale, missing or non-finite ones become zero.
    pub fn read_commands(&mut self, tick: &Tick) -> Result<(), PlantError> {
        let now = tick.t_ns;
        let arm = self.arm_cmd.read(tick)?.copied();
        let v = self.arm_watch.check(
            arm.map(|c| (c.header.seq, c.header.stamp_ns, c.is_finite())),
            now,
        );
        self.inputs.arm_qd_ref = match (v, arm) {
            (Verdict::Fresh, Some(c)) => c.q_dot_ref,
            _ => [0.0; 6],
        };
        for i in 0..4 {
            let cmd = self.motor_cmd[i].read(tick)?.copied();
            let v = self.finger_watch[i].check(
                cmd.map(|c| (c.header.seq, c.header.stamp_ns, finite(&c.voltage))),
                now,
            );
            // The `voltage` field carries the duty (fraction of the supply voltage) the
            // vllc-finger PID computes, which is what the plant's motor model takes.
            self.inputs.motor_cmd[i] = match (v, cmd) {
                (Verdict::Fresh, Some(c)) => c.voltage,
                _ => [0.0; 5],
            };
        }
        if let Some(t) = self.task.read(tick)?.copied() {
            for i in 0..4 {
                self.inputs.open[i] = t.grasp_closed[i] == 0;
            }
            self.task_view = Some(TaskView {
                phase_kind: t.phase_kind,
                grasp_closed: t.grasp_closed.map(|c| c != 0),
                normal_force_ref: t.normal_force_ref,
            });
            let over = [TaskPhase::Done.code(), TaskPhase::Failed.code()];
            if self.task_over.is_none() && over.contains(&t.phase_kind) {
                tracing::info!(
                    tick = tick.k,
                    phase_kind = t.phase_kind,
                    "task over: the simulation holds at this tick"
                );
                self.task_over = Some(t.phase_kind);
            }
        }
        Ok(())
    }

    /// The state-only half of the next step ([`Plant::prepare_step`]), which needs no
    /// commands: in lockstep it overlaps the controllers' cycle.
    pub fn prepare(&mut self) -> Result<(), PlantError> {
        self.plant.prepare_step()
    }

    /// Integrates one tick (`steps_per_tick` steps) under the current inputs, recording the
    /// run's extremes and the loaded grasp after every step, then samples the sensors.
    pub fn advance(&mut self) -> Result<(), PlantError> {
        for _ in 0..self.steps_per_tick {
            self.plant.step(&self.inputs)?;
            self.extremes.observe(&self.plant);
            self.grasp.observe(&self.plant, self.task_view.as_ref());
        }
        self.plant.sample_sensors();
        self.ticks += 1;
        Ok(())
    }

    /// Ticks integrated so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The inputs the next tick is integrated under.
    pub fn inputs(&self) -> &PlantInputs {
        &self.inputs
    }

    /// Whether `task/state` reported the task over (`Done` or `Failed`).
    pub fn task_over(&self) -> bool {
        self.task_over.is_some()
    }

    /// The run summary at the current state.
    pub fn summary(&self) -> RunSummary {
        self.extremes.summary(
            &self.plant,
            self.ticks,
            &self.target,
            &self.grasp,
            &self.bounds,
        )
    }

    /// The watchdogs: arm first, then fingers 0-3.
    pub fn watches(&self) -> impl Iterator<Item = &CommandWatch> {
        std::iter::once(&self.arm_watch).chain(self.finger_watch.iter())
    }
}
