//! The catalog of the topics of a run: every data topic's path pattern, payload type and
//! number of instances, in one place, so that nobody (recorder, report, tests) lists the
//! topics twice.
//!
//! - [`TOPICS`]: the topic table of `docs/DESIGN.md` (the lockstep protocol's `sim/ack` is
//!   not a data topic and is left out).
//! - [`MsgType`]: one value per payload type, with its versioned type name and a
//!   [`MsgVisitor`] hook to get from the value to the Rust type (`MsgType::visit`).
//! - [`AnyMsg`]: one sample of any payload type (a recorder's copy of a raw sample). With
//!   the `serde` feature it serializes as the payload itself: JSON with the Rust field names,
//!   nested (`header`, `Pose`, `Twist`), `FixedName` as a string, codes as integers,
//!   `_reserved` fields omitted. That is the JSON encoding of every type.

use crate::{
    ArmJointState, ArmJointVelRef, EStop, FINGERS, FingerJointState, FingerJointVelRef,
    FingerSensors, FingertipRef, FingertipState, Header, MotorCmd, ObjectGoal, PalmGoal, PalmState,
    ProcessStatus, SimAck, SimClock, SimTruth, Stamped, TaskState, TendonState, paths,
};
use iceoryx2::prelude::ZeroCopySend;

/// How many services a topic pattern stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Instances {
    /// One service (`arm/joint_state`).
    One,
    /// One per finger, `{i}` = 0..[`FINGERS`] (`finger/{i}/tip_ref`).
    PerFinger,
    /// One per process of the run, `{name}` = the process name (`status/{name}`).
    PerProcess,
}

/// A data topic of the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Path pattern without the domain, as in [`paths`] (`finger/{i}/tip_ref`).
    pub path: &'static str,
    /// Payload type.
    pub msg: MsgType,
    /// How many services the pattern stands for.
    pub instances: Instances,
}

impl Topic {
    /// The concrete paths (without the domain) of this topic in a run of `processes`.
    pub fn paths(&self, processes: &[&str]) -> Vec<String> {
        match self.instances {
            Instances::One => vec![self.path.to_owned()],
            Instances::PerFinger => (0..FINGERS)
                .map(|i| self.path.replace("{i}", &i.to_string()))
                .collect(),
            Instances::PerProcess => processes
                .iter()
                .map(|n| self.path.replace("{name}", n))
                .collect(),
        }
    }
}

/// Every data topic of a run (docs/DESIGN.md topic table), in a fixed order.
pub const TOPICS: &[Topic] = &[
    topic(
        paths::ARM_JOINT_STATE,
        MsgType::ArmJointState,
        Instances::One,
    ),
    topic(
        paths::ARM_JOINT_VEL_REF,
        MsgType::ArmJointVelRef,
        Instances::One,
    ),
    topic(paths::ARM_PALM_GOAL, MsgType::PalmGoal, Instances::One),
    topic(paths::ARM_PALM_STATE, MsgType::PalmState, Instances::One),
    topic(
        paths::FINGER_TIP_REF,
        MsgType::FingertipRef,
        Instances::PerFinger,
    ),
    topic(
        paths::FINGER_TIP_STATE,
        MsgType::FingertipState,
        Instances::PerFinger,
    ),
    topic(
        paths::FINGER_JOINT_VEL_REF,
        MsgType::FingerJointVelRef,
        Instances::PerFinger,
    ),
    topic(
        paths::FINGER_JOINT_STATE,
        MsgType::FingerJointState,
        Instances::PerFinger,
    ),
    topic(
        paths::FINGER_TENDON_STATE,
        MsgType::TendonState,
        Instances::PerFinger,
    ),
    topic(
        paths::HW_FINGER_SENSORS,
        MsgType::FingerSensors,
        Instances::PerFinger,
    ),
    topic(
        paths::HW_FINGER_MOTOR_CMD,
        MsgType::MotorCmd,
        Instances::PerFinger,
    ),
    topic(paths::SIM_TRUTH, MsgType::SimTruth, Instances::One),
    topic(paths::SIM_CLOCK, MsgType::SimClock, Instances::One),
    topic(paths::TASK_STATE, MsgType::TaskState, Instances::One),
    topic(paths::TASK_OBJECT_GOAL, MsgType::ObjectGoal, Instances::One),
    topic(paths::STATUS, MsgType::ProcessStatus, Instances::PerProcess),
    topic(paths::SYSTEM_ESTOP, MsgType::EStop, Instances::One),
];

const fn topic(path: &'static str, msg: MsgType, instances: Instances) -> Topic {
    Topic {
        path,
        msg,
        instances,
    }
}

/// The versioned type name iceoryx2 compares at connect time (`handarm.ArmJointState.v1`).
fn type_name_of<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is only `unsafe` because it identifies types across processes;
    // reading it has no precondition.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// A payload type of the catalog.
pub trait Payload:
    ZeroCopySend + Stamped + Copy + Default + core::fmt::Debug + Into<AnyMsg> + 'static
{
    /// Its catalog value.
    const TYPE: MsgType;
    /// The payload `m` holds, if it is of this type (a replayed sample, see `handarm-replay`).
    fn from_any(m: &AnyMsg) -> Option<Self>;
}

/// Code generic over the payload type, run for the type a [`MsgType`] names
/// ([`MsgType::visit`]).
pub trait MsgVisitor {
    /// What the visit returns.
    type Output;
    /// Called with the Rust type of the payload.
    fn visit<T: Payload>(self) -> Self::Output;
}

macro_rules! catalog_types {
    ($($t:ident),* $(,)?) => {
        /// Every payload type.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum MsgType {
            $(
                #[doc = concat!("[`", stringify!($t), "`]")]
                $t,
            )*
        }

        impl MsgType {
            /// Every payload type.
            pub const ALL: &'static [MsgType] = &[$(MsgType::$t),*];

            /// The versioned type name, e.g. `handarm.ArmJointState.v1`.
            pub fn type_name(self) -> &'static str {
                match self {
                    $(MsgType::$t => type_name_of::<$t>(),)*
                }
            }

            /// Runs `v` with the Rust type of this payload.
            pub fn visit<V: MsgVisitor>(self, v: V) -> V::Output {
                match self {
                    $(MsgType::$t => v.visit::<$t>(),)*
                }
            }

            /// The default (all-zero, identity-pose) sample of this type.
            pub fn default_sample(self) -> AnyMsg {
                match self {
                    $(MsgType::$t => AnyMsg::$t($t::default()),)*
                }
            }

            /// Decodes the CDR bytes of one sample of this type (as
            /// [`ros2::encode`](crate::ros2::encode) writes them: a recording's message).
            #[cfg(feature = "serde")]
            pub fn decode_cdr(self, bytes: &[u8]) -> Result<AnyMsg, crate::ros2::EncodingError> {
                match self {
                    $(MsgType::$t => crate::ros2::decode::<$t>(bytes, self).map(AnyMsg::$t),)*
                }
            }
        }

        /// One sample of any payload type.
        #[derive(Debug, Clone, Copy, PartialEq)]
        #[cfg_attr(feature = "serde", derive(serde::Serialize), serde(untagged))]
        pub enum AnyMsg {
            $(
                #[doc = concat!("a [`", stringify!($t), "`]")]
                $t($t),
            )*
        }

        impl AnyMsg {
            /// The payload type.
            pub fn msg_type(&self) -> MsgType {
                match self {
                    $(AnyMsg::$t(_) => MsgType::$t,)*
                }
            }

            /// The header of the sample.
            pub fn header(&self) -> &Header {
                match self {
                    $(AnyMsg::$t(m) => m.header(),)*
                }
            }
        }

        $(
            impl From<$t> for AnyMsg {
                fn from(m: $t) -> Self {
                    AnyMsg::$t(m)
                }
            }

            impl Payload for $t {
                const TYPE: MsgType = MsgType::$t;
                fn from_any(m: &AnyMsg) -> Option<Self> {
                    match m {
                        AnyMsg::$t(v) => Some(*v),
                        #[allow(unreachable_patterns)]
                        _ => None,
                    }
                }
            }
        )*
    };
}

catalog_types!(
    ArmJointState,
    ArmJointVelRef,
    PalmGoal,
    PalmState,
    FingertipRef,
    FingertipState,
    FingerJointVelRef,
    FingerJointState,
    TendonState,
    FingerSensors,
    MotorCmd,
    SimTruth,
    SimClock,
    SimAck,
    TaskState,
    ObjectGoal,
    ProcessStatus,
    EStop,
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ServiceNames;

    #[cfg(feature = "serde")]
    #[test]
    fn every_type_decodes_from_its_cdr_and_only_its_own_type_takes_it_out_of_any_msg() {
        struct Back(AnyMsg);
        impl MsgVisitor for Back {
            type Output = Option<AnyMsg>;
            fn visit<T: Payload>(self) -> Option<AnyMsg> {
                T::from_any(&self.0).map(Into::into)
            }
        }
        for &t in MsgType::ALL {
            let mut m = t.default_sample();
            if let AnyMsg::SimClock(c) = &mut m {
                c.tick = 7;
            }
            let mut bytes = Vec::new();
            crate::ros2::encode(&m, &mut bytes).unwrap();
            let back = t.decode_cdr(&bytes).unwrap();
            assert_eq!(back, m, "{t:?}");
            assert_eq!(t.visit(Back(back)), Some(m), "{t:?}");
            let other = if t == MsgType::SimClock {
                MsgType::SimTruth
            } else {
                MsgType::SimClock
            };
            assert_eq!(other.visit(Back(back)), None, "{t:?} taken as {other:?}");
            assert!(
                t.decode_cdr(&bytes[..bytes.len() - 1]).is_err(),
                "{t:?} cut short"
            );
        }
    }

    #[test]
    fn every_topic_path_is_a_service_name_of_the_table() {
        let names = ServiceNames::new("d").unwrap();
        let all: Vec<String> = TOPICS.iter().flat_map(|t| t.paths(&["llc-arm"])).collect();
        // 4 single + 7 x 4 per finger + 5 more single + 1 status
        assert_eq!(all.len(), 4 + 7 * 4 + 5 + 1);
        for want in [
            names.arm_joint_state(),
            names.arm_joint_vel_ref(),
            names.arm_palm_goal(),
            names.arm_palm_state(),
            names.finger_tip_ref(3),
            names.finger_tip_state(0),
            names.finger_joint_vel_ref(1),
            names.finger_joint_state(2),
            names.finger_tendon_state(3),
            names.hw_finger_sensors(0),
            names.hw_finger_motor_cmd(1),
            names.sim_truth(),
            names.sim_clock(),
            names.task_state(),
            names.task_object_goal(),
            names.status("llc-arm"),
            names.system_estop(),
        ] {
            assert!(
                all.iter().any(|p| names.custom(p) == want),
                "{want} missing from the catalog"
            );
        }
        let mut uniq = all.clone();
        uniq.sort();
        uniq.dedup();
        assert_eq!(uniq.len(), all.len());
    }

    #[test]
    fn types_name_themselves() {
        assert_eq!(
            MsgType::ArmJointState.type_name(),
            "handarm.ArmJointState.v1"
        );
        assert_eq!(MsgType::EStop.type_name(), "handarm.EStop.v1");
        for t in MsgType::ALL {
            assert_eq!(t.default_sample().msg_type(), *t);
            assert!(
                t.type_name().starts_with("handarm.")
                    && t.type_name()
                        .rsplit_once(".v")
                        .is_some_and(|(_, v)| v.parse::<u32>().is_ok_and(|v| v >= 1))
            );
        }
        struct Size;
        impl MsgVisitor for Size {
            type Output = usize;
            fn visit<T: Payload>(self) -> usize {
                assert_eq!(T::TYPE.type_name(), type_name_of::<T>());
                core::mem::size_of::<T>()
            }
        }
        assert_eq!(MsgType::ArmJointState.visit(Size), 112);
    }

    #[cfg(feature = "serde")]
    #[test]
    fn json_encoding_follows_the_recording_contract() {
        let mut s = crate::FingertipRef {
            finger: 2,
            _reserved: 7,
            ..Default::default()
        };
        s.header.seq = 5;
        s.header.stamp_ns = 9;
        let v = serde_json::to_value(AnyMsg::from(s)).unwrap();
        assert_eq!(v["header"]["seq"], 5);
        assert_eq!(v["header"]["stamp_ns"], 9);
        assert_eq!(v["finger"], 2);
        assert!(v.get("_reserved").is_none());
        assert_eq!(v["position"].as_array().unwrap().len(), 3);
        let st = crate::ProcessStatus {
            process: crate::FixedName::new("llc-arm"),
            ..Default::default()
        };
        let v = serde_json::to_value(AnyMsg::from(st)).unwrap();
        assert_eq!(v["process"], "llc-arm");
        let t = serde_json::to_value(AnyMsg::from(crate::SimTruth::default())).unwrap();
        assert_eq!(t["contact_force"][3].as_array().unwrap().len(), 3);
        assert_eq!(t["object_pose"]["orientation"][3], 1.0);
        let back: crate::ProcessStatus =
            serde_json::from_value(serde_json::to_value(st).unwrap()).unwrap();
        assert_eq!(back, st);
    }
}
