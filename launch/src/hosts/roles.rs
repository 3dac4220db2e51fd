//! Which topics each process binary publishes and reads (docs/DESIGN.md process table): what
//! the launcher needs to know to find the topics that cross between two hosts.
//!
//! A path with `{i}` is the process's own finger's when the process is given `--finger i`
//! (llc-finger, vllc-finger, dxl-emu), every finger's otherwise (mlc-master, plant-sim).
//! `status/<name>` and `system/estop` are not in the table: every process publishes its own
//! status and reads estop, and [`super`] carries them for every process.

use handarm_msgs::FINGERS;
use handarm_msgs::paths;

use crate::config::{ProcessSpec, flag_value};

/// What one binary publishes and reads.
#[derive(Debug, Clone, Copy)]
pub struct Role {
    /// the binary's file name
    pub bin: &'static str,
    /// topics it publishes (catalog path patterns)
    pub publishes: &'static [&'static str],
    /// topics it reads
    pub reads: &'static [&'static str],
}

/// Binaries that only observe the topics of the host they run on (the recorder, the live
/// view): nothing crosses for them.
pub const OBSERVERS: &[&str] = &["recorder", "live"];

/// Every controller and world binary of the process set.
pub const ROLES: &[Role] = &[
    Role {
        bin: "plant-sim",
        publishes: &[
            paths::ARM_JOINT_STATE,
            paths::HW_FINGER_SENSORS,
            paths::SIM_TRUTH,
            paths::SIM_CLOCK,
        ],
        reads: &[
            paths::ARM_JOINT_VEL_REF,
            paths::HW_FINGER_MOTOR_CMD,
            paths::TASK_STATE,
        ],
    },
    Role {
        bin: "vllc-finger",
        publishes: &[
            paths::FINGER_JOINT_STATE,
            paths::FINGER_TENDON_STATE,
            paths::HW_FINGER_MOTOR_CMD,
        ],
        reads: &[paths::FINGER_JOINT_VEL_REF, paths::HW_FINGER_SENSORS],
    },
    Role {
        bin: "llc-finger",
        publishes: &[paths::FINGER_JOINT_VEL_REF, paths::FINGER_TIP_STATE],
        reads: &[paths::FINGER_JOINT_STATE, paths::FINGER_TIP_REF],
    },
    Role {
        bin: "llc-arm",
        publishes: &[paths::ARM_JOINT_VEL_REF, paths::ARM_PALM_STATE],
        reads: &[paths::ARM_JOINT_STATE, paths::ARM_PALM_GOAL],
    },
    Role {
        bin: "mlc-master",
        publishes: &[
            paths::ARM_PALM_GOAL,
            paths::FINGER_TIP_REF,
            paths::TASK_STATE,
        ],
        reads: &[
            paths::ARM_PALM_STATE,
            paths::FINGER_TIP_STATE,
            paths::TASK_OBJECT_GOAL,
        ],
    },
    Role {
        bin: "dxl-emu",
        publishes: &[paths::HW_FINGER_MOTOR_CMD],
        reads: &[paths::HW_FINGER_SENSORS],
    },
];

/// The file name of a process's binary.
pub fn bin_name(p: &ProcessSpec) -> &str {
    p.bin.rsplit('/').next().unwrap_or(&p.bin)
}

/// The concrete paths of `pattern` for process `p`: its own finger's, or every finger's.
fn instances(pattern: &str, finger: Option<usize>) -> Vec<String> {
    if !pattern.contains("{i}") {
        return vec![pattern.to_owned()];
    }
    match finger {
        Some(i) => vec![pattern.replace("{i}", &i.to_string())],
        None => (0..FINGERS)
            .map(|i| pattern.replace("{i}", &i.to_string()))
            .collect(),
    }
}

/// What one process publishes and what it reads, as concrete paths.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Traffic {
    /// topics it publishes
    pub publishes: Vec<String>,
    /// topics it reads
    pub reads: Vec<String>,
}

/// What process `p` publishes and reads, as concrete paths; `Ok(None)` for an observer.
/// A binary the table does not know, or a `--finger` that is not a finger, is an error
/// naming it.
pub fn topics_of(p: &ProcessSpec) -> Result<Option<Traffic>, String> {
    let bin = bin_name(p);
    if OBSERVERS.contains(&bin) {
        return Ok(None);
    }
    let Some(role) = ROLES.iter().find(|r| r.bin == bin) else {
        return Err(format!(
            "process {:?}: binary {bin:?} has no known topics, so the launcher cannot tell \
             what crosses between hosts (known: {})",
            p.name,
            ROLES
                .iter()
                .map(|r| r.bin)
                .chain(OBSERVERS.iter().copied())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    };
    let finger = match flag_value(&p.args, "--finger") {
        None => None,
        Some((_, v)) => match v.parse::<usize>() {
            Ok(i) if i < FINGERS => Some(i),
            _ => {
                return Err(format!(
                    "process {:?}: --finger {v:?} is not a finger (0..{})",
                    p.name,
                    FINGERS - 1
                ));
            }
        },
    };
    let mut publishes: Vec<String> = role
        .publishes
        .iter()
        .flat_map(|t| instances(t, finger))
        .collect();
    // a vllc-finger on a servo bus (`--port`) commands the servos, not the simulated motors
    if bin == "vllc-finger" && flag_value(&p.args, "--port").is_some() {
        publishes.retain(|t| !t.starts_with("hw/"));
    }
    let reads = role
        .reads
        .iter()
        .flat_map(|t| instances(t, finger))
        .collect();
    Ok(Some(Traffic { publishes, reads }))
}
