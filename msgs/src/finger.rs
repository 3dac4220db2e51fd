//! Finger topics: `finger/<i>/...` between controllers and `hw/finger/<i>/...` at the
//! hardware boundary (vllc-finger is the only process touching the latter).

use crate::{FINGER_JOINTS, FINGER_MOTORS, FINGER_TENDONS, Header};
use iceoryx2::prelude::*;
use nalgebra::{SVector, Vector3, Vector4};

/// `finger/<i>/tip_ref`, from mlc-master: contact-point reference of finger i, (4.31).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.FingertipRef.v2")]
pub struct FingertipRef {
    /// Common header.
    pub header: Header,
    /// Finger index 0-3 (0 = thumb); must match the `<i>` of the topic.
    pub finger: u32,
    /// Always zero.
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _reserved: u32,
    /// Contact-point position reference, m, palm frame: on the object's surface while a
    /// normal force is commanded (the force loop moves the point inside it).
    pub position: [f64; 3],
    /// Contact-point velocity reference (feed-forward), m/s, palm frame.
    pub velocity: [f64; 3],
    /// Inward unit normal of the object's surface at the contact, palm frame: the direction
    /// the fingertip pushes; zero while no force is commanded.
    pub normal: [f64; 3],
    /// Normal force the fingertip is to apply on the object, N (>= 0); 0: position control
    /// only (the force loop is off and its offset zero).
    pub normal_force: f64,
}

impl FingertipRef {
    /// A sample from nalgebra vectors.
    pub fn new(
        header: Header,
        finger: u32,
        position: &Vector3<f64>,
        velocity: &Vector3<f64>,
    ) -> Self {
        Self {
            header,
            finger,
            _reserved: 0,
            position: (*position).into(),
            velocity: (*velocity).into(),
            normal: [0.0; 3],
            normal_force: 0.0,
        }
    }
    /// The same reference with a normal force `force` (N) along the inward unit normal
    /// `normal` (palm frame).
    pub fn with_force(mut self, normal: &Vector3<f64>, force: f64) -> Self {
        self.normal = (*normal).into();
        self.normal_force = force;
        self
    }
    /// Inward contact normal, palm frame (zero without a force).
    pub fn normal_vec(&self) -> Vector3<f64> {
        Vector3::from(self.normal)
    }
    /// Position reference, m, palm frame.
    pub fn position_vec(&self) -> Vector3<f64> {
        Vector3::from(self.position)
    }
    /// Velocity reference, m/s, palm frame.
    pub fn velocity_vec(&self) -> Vector3<f64> {
        Vector3::from(self.velocity)
    }
}

/// `finger/<i>/tip_state`, from llc-finger: contact-point position from the finger's forward
/// kinematics, and the fingertip force from the tendon tensions.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.FingertipState.v2")]
pub struct FingertipState {
    /// Common header.
    pub header: Header,
    /// Finger index 0-3 (0 = thumb).
    pub finger: u32,
    /// Always zero.
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _reserved: u32,
    /// Contact-point position, m, palm frame.
    pub position: [f64; 3],
    /// Force the fingertip applies on what it touches, N, palm frame: `J^+T tau` from the
    /// tendons' joint torques, less its value with the finger free (the tare).
    pub force: [f64; 3],
    /// The force loop's offset of the position reference along the contact normal, m
    /// (0 without a normal force ref): the reference the finger tracks is
    /// `position ref + squeeze normal`.
    pub squeeze: f64,
}

impl FingertipState {
    /// A sample from a nalgebra vector.
    pub fn new(header: Header, finger: u32, position: &Vector3<f64>) -> Self {
        Self {
            header,
            finger,
            _reserved: 0,
            position: (*position).into(),
            force: [0.0; 3],
            squeeze: 0.0,
        }
    }
    /// The same state with the fingertip force `force` (N, palm frame) and the force
    /// loop's offset `squeeze` (m).
    pub fn with_force(mut self, force: &Vector3<f64>, squeeze: f64) -> Self {
        self.force = (*force).into();
        self.squeeze = squeeze;
        self
    }
    /// Position, m, palm frame.
    pub fn position_vec(&self) -> Vector3<f64> {
        Vector3::from(self.position)
    }
    /// Fingertip force on the object, N, palm frame.
    pub fn force_vec(&self) -> Vector3<f64> {
        Vector3::from(self.force)
    }
}

/// `finger/<i>/joint_vel_ref`, from llc-finger: joint velocity references, (4.58)-(4.59).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.FingerJointVelRef.v1")]
pub struct FingerJointVelRef {
    /// Common header.
    pub header: Header,
    /// Finger index 0-3 (0 = thumb).
    pub finger: u32,
    /// Always zero.
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _reserved: u32,
    /// Joint velocity references, rad/s, finger-local joints 1-4, already clamped to the limits.
    pub q_dot_ref: [f64; FINGER_JOINTS],
}

impl FingerJointVelRef {
    /// A sample from a nalgebra vector.
    pub fn new(header: Header, finger: u32, q_dot_ref: &Vector4<f64>) -> Self {
        Self {
            header,
            finger,
            _reserved: 0,
            q_dot_ref: (*q_dot_ref).into(),
        }
    }
    /// Joint velocity references, rad/s.
    pub fn q_dot_ref_vec(&self) -> Vector4<f64> {
        Vector4::from(self.q_dot_ref)
    }
}

/// `finger/<i>/joint_state`, from vllc-finger: filtered joint state of finger i.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.FingerJointState.v2")]
pub struct FingerJointState {
    /// Common header.
    pub header: Header,
    /// Finger index 0-3 (0 = thumb).
    pub finger: u32,
    /// Always zero.
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _reserved: u32,
    /// Joint angles q, rad, finger-local joints 1-4.
    pub q: [f64; FINGER_JOINTS],
    /// Joint velocities q_dot, rad/s, finger-local joints 1-4.
    pub q_dot: [f64; FINGER_JOINTS],
    /// Joint torques the tendons apply, `-A^T f` (4.63)-(4.65) from the tension estimates,
    /// N m, finger-local joints 1-4.
    pub tendon_torque: [f64; FINGER_JOINTS],
}

impl FingerJointState {
    /// A sample from nalgebra vectors (tendon torques zero).
    pub fn new(header: Header, finger: u32, q: &Vector4<f64>, q_dot: &Vector4<f64>) -> Self {
        Self {
            header,
            finger,
            _reserved: 0,
            q: (*q).into(),
            q_dot: (*q_dot).into(),
            tendon_torque: [0.0; FINGER_JOINTS],
        }
    }
    /// The same sample with the tendons' joint torques `tau` (N m).
    pub fn with_tendon_torque(mut self, tau: &Vector4<f64>) -> Self {
        self.tendon_torque = (*tau).into();
        self
    }
    /// Joint torques the tendons apply, N m.
    pub fn tendon_torque_vec(&self) -> Vector4<f64> {
        Vector4::from(self.tendon_torque)
    }
    /// Joint angles, rad.
    pub fn q_vec(&self) -> Vector4<f64> {
        Vector4::from(self.q)
    }
    /// Joint velocities, rad/s.
    pub fn q_dot_vec(&self) -> Vector4<f64> {
        Vector4::from(self.q_dot)
    }
}

/// `finger/<i>/tendon_state`, from vllc-finger: tendon model quantities of (4.60)-(4.84).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.TendonState.v1")]
pub struct TendonState {
    /// Common header.
    pub header: Header,
    /// Finger index 0-3 (0 = thumb).
    pub finger: u32,
    /// 1 while the pretension term (4.79)-(4.83) is active, 0 otherwise.
    pub pretension_active: u32,
    /// Tendon elongations dx = A q - B alpha (4.65), m, tendons T1-T6.
    pub elongation: [f64; FINGER_TENDONS],
    /// Tendon tension estimates f = k dx + f_0 (4.65), N, tendons T1-T6.
    pub tension: [f64; FINGER_TENDONS],
}

impl TendonState {
    /// Elongations, m.
    pub fn elongation_vec(&self) -> SVector<f64, FINGER_TENDONS> {
        SVector::from(self.elongation)
    }
    /// Tensions, N.
    pub fn tension_vec(&self) -> SVector<f64, FINGER_TENDONS> {
        SVector::from(self.tension)
    }
}

/// `hw/finger/<i>/sensors`, from plant-sim or the real hand: raw sensor readings of finger i.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.FingerSensors.v1")]
pub struct FingerSensors {
    /// Common header.
    pub header: Header,
    /// Finger index 0-3 (0 = thumb).
    pub finger: u32,
    /// Always zero.
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _reserved: u32,
    /// Joint position sensor readings, rad, finger-local joints 1-4.
    pub joint_angles: [f64; FINGER_JOINTS],
    /// Motor shaft angles alpha (slow shaft, after the gear), rad, motors 1-5.
    pub motor_angles: [f64; FINGER_MOTORS],
    /// Motor shaft velocities alpha_dot, rad/s, motors 1-5.
    pub motor_velocities: [f64; FINGER_MOTORS],
}

impl FingerSensors {
    /// Joint angles, rad.
    pub fn joint_angles_vec(&self) -> Vector4<f64> {
        Vector4::from(self.joint_angles)
    }
    /// Motor angles, rad.
    pub fn motor_angles_vec(&self) -> SVector<f64, FINGER_MOTORS> {
        SVector::from(self.motor_angles)
    }
    /// Motor velocities, rad/s.
    pub fn motor_velocities_vec(&self) -> SVector<f64, FINGER_MOTORS> {
        SVector::from(self.motor_velocities)
    }
}

/// `hw/finger/<i>/motor_cmd`, from vllc-finger: the commands to the five motors of finger i.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.MotorCmd.v1")]
pub struct MotorCmd {
    /// Common header.
    pub header: Header,
    /// Finger index 0-3 (0 = thumb).
    pub finger: u32,
    /// Always zero.
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _reserved: u32,
    /// Motor input voltage as a fraction of the supply, dimensionless duty in [-1, 1], motors
    /// 1-5: the output of the motor velocity PID (the Hitec motors are voltage driven,
    /// Section 3.3.2), applied by the plant to the HS-81MG torque-speed line. The field name
    /// stays `voltage` (wire layout v1).
    pub voltage: [f64; FINGER_MOTORS],
    /// Motor velocity references alpha_dot_ref (4.84) that the PID tracks, rad/s, motors 1-5;
    /// informational (recordings, plots).
    pub velocity_ref: [f64; FINGER_MOTORS],
}

impl MotorCmd {
    /// Voltages, V.
    pub fn voltage_vec(&self) -> SVector<f64, FINGER_MOTORS> {
        SVector::from(self.voltage)
    }
    /// Velocity references, rad/s.
    pub fn velocity_ref_vec(&self) -> SVector<f64, FINGER_MOTORS> {
        SVector::from(self.velocity_ref)
    }
}
