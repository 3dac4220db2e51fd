//! The simulated finger: [`FingerHardware`] over plant-sim's `hw/finger/<i>/sensors` and
//! `hw/finger/<i>/motor_cmd` topics, and [`Graced`], the start-up grace around a runtime
//! [`Input`].

use handarm_control::vllc::{JointVector, MotorVector};
use handarm_msgs::{FingerSensors, MotorCmd, Stamped};
use handarm_runtime::{
    Finite, Health, Input, InputKind, Publisher, Runtime, RuntimeError, Tick, is_fresh,
};
use iceoryx2::prelude::ZeroCopySend;

use crate::VllcError;
use crate::hardware::{FingerHardware, HwFault, MotorCommand, SENSOR_INPUT, SensorReading};

/// A runtime [`Input`] (freshness bound, NaN/Inf check, latched SAFE) that tolerates the
/// input's absence for a start-up grace, measured on the run's clock from the first read:
/// until the first sample arrives or the grace ends it returns `None` without tripping;
/// from then on it is the plain [`Input`] (whose own watchdog trips `MissingInput` one
/// freshness bound later if nothing ever came).
pub struct Graced<T: std::fmt::Debug + ZeroCopySend + 'static> {
    input: Input<T>,
    grace_ns: u64,
    started_ns: Option<u64>,
    live: bool,
}

impl<T: std::fmt::Debug + ZeroCopySend + 'static> std::fmt::Debug for Graced<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Graced")
            .field("input", &self.input)
            .field("grace_ns", &self.grace_ns)
            .field("live", &self.live)
            .finish()
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Stamped + Finite + Copy + 'static> Graced<T> {
    /// Guards `input` with a start-up grace of `grace_ns`.
    pub fn new(input: Input<T>, grace_ns: u64) -> Self {
        Self {
            input,
            grace_ns,
            started_ns: None,
            live: false,
        }
    }

    /// The fresh, finite sample for `tick`, or `None` (SAFE latched in `health` unless
    /// still within the grace).
    pub fn read(&mut self, tick: &Tick, health: &mut Health) -> Result<Option<T>, RuntimeError> {
        let started = *self.started_ns.get_or_insert(tick.t_ns);
        if !self.live {
            let arrived = self.input.subscriber().read(tick)?.is_some();
            if !arrived && tick.t_ns.saturating_sub(started) <= self.grace_ns {
                return Ok(None);
            }
            self.live = true;
        }
        Ok(self.input.read(tick, health)?.copied())
    }

    /// The newest sample the last read picked if it is within the freshness bound at
    /// `tick`, whether or not it passed validation.
    pub fn fresh_current(&mut self, tick: &Tick) -> Option<T> {
        let max_age = self.input.max_age_ns();
        self.input
            .subscriber()
            .current()
            .copied()
            .filter(|s| is_fresh(s.header().stamp_ns, tick.t_ns, max_age))
    }

    /// Whether a sample has arrived (or the grace ended).
    pub fn is_live(&self) -> bool {
        self.live
    }
}

/// Finger `i` of plant-sim: sensors from `hw/finger/<i>/sensors` (a sensor input: the
/// sample stamped t_k in lockstep), commands to `hw/finger/<i>/motor_cmd`.
///
/// The command's `voltage` field carries the duty, a fraction of the supply voltage in
/// [-1, 1], which is what plant-sim's motor model applies (`handarm_plant::finger`). Enabling
/// is a no-op (the simulated drivers are always powered); disabling sends one zero command
/// (plant-sim also zeroes the voltage of a stale command).
pub struct SimFinger {
    finger: usize,
    sensors: Graced<FingerSensors>,
    cmd: Publisher<MotorCmd>,
}

impl std::fmt::Debug for SimFinger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimFinger")
            .field("finger", &self.finger)
            .field("sensors", &self.sensors)
            .field("cmd", &self.cmd)
            .finish()
    }
}

impl SimFinger {
    /// Opens finger `finger`'s hardware topics on `rt`; sensor samples older than
    /// `max_age_ns` are stale, and their absence is tolerated for `grace_ns` after the first
    /// read.
    pub fn new(
        rt: &Runtime,
        finger: usize,
        max_age_ns: u64,
        grace_ns: u64,
    ) -> Result<Self, VllcError> {
        let names = rt.names();
        let sub =
            rt.subscriber::<FingerSensors>(&names.hw_finger_sensors(finger), InputKind::Sensor)?;
        let cmd = rt.publisher::<MotorCmd>(&names.hw_finger_motor_cmd(finger))?;
        Ok(Self {
            finger,
            sensors: Graced::new(Input::new(sub, SENSOR_INPUT, max_age_ns), grace_ns),
            cmd,
        })
    }

    fn send(&mut self, stamp_ns: u64, cmd: &MotorCommand) -> Result<(), VllcError> {
        let sample = MotorCmd {
            finger: self.finger as u32,
            voltage: cmd.duty.into(),
            velocity_ref: cmd.velocity_ref.into(),
            ..Default::default()
        };
        self.cmd.publish(stamp_ns, sample)?;
        Ok(())
    }
}

impl FingerHardware for SimFinger {
    fn backend(&self) -> &'static str {
        "sim"
    }

    fn has_joint_sensors(&self) -> bool {
        true
    }

    fn enable(&mut self, _stamp_ns: u64) -> Result<(), VllcError> {
        Ok(())
    }

    fn disable(&mut self, stamp_ns: u64) -> Result<(), VllcError> {
        self.send(stamp_ns, &MotorCommand::zero())
    }

    fn read(
        &mut self,
        tick: &Tick,
        health: &mut Health,
    ) -> Result<Option<SensorReading>, VllcError> {
        // A sample the runtime rejected as non-finite is still handed on while fresh: its
        // finite motor part lets the SAFE hold run (Checked decides what is usable).
        let sample = match self.sensors.read(tick, health)? {
            Some(s) => Some(s),
            None if self.sensors.is_live() => self.sensors.fresh_current(tick),
            None => None,
        };
        Ok(sample.map(|s| SensorReading {
            stamp_ns: s.header.stamp_ns,
            joint_angles: Some(JointVector::from(s.joint_angles)),
            motor_angles: MotorVector::from(s.motor_angles),
            motor_velocities: MotorVector::from(s.motor_velocities),
        }))
    }

    fn write(
        &mut self,
        tick: &Tick,
        cmd: &MotorCommand,
        _health: &mut Health,
    ) -> Result<(), VllcError> {
        self.send(tick.t_ns, cmd)
    }

    fn fault(&self) -> Option<HwFault> {
        None
    }
}
