//! `task/state`, from mlc-master: where the thesis task (Section 5.2) stands.
//!
//! Read by plant-sim (`grasp_closed`: the "commanded open" that releases a fingertip
//! contact; the phase kind and the normal force refs, for the truth's loaded grasp), by the
//! launcher (progress line) and by recorders. No controller depends on it.

use crate::{FINGERS, Header, Pose};
use iceoryx2::prelude::*;

/// `task/state`, from mlc-master, every MLC cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.TaskState.v3")]
pub struct TaskState {
    /// Common header.
    pub header: Header,
    /// Index of the running phase in the task file, from 0.
    pub phase_index: u32,
    /// `codes::TaskPhase` of the running phase.
    pub phase_kind: u32,
    /// Per finger: 1 while the hand is commanded closed on the object at that fingertip
    /// (a contact may engage), 0 while commanded open (the contact releases).
    pub grasp_closed: [u32; FINGERS],
    /// Time since the running phase began, s.
    pub phase_time: f64,
    /// Object reference pose (frame a of the thesis) in frame 0.
    pub object_ref: Pose,
    /// Estimated object pose (frame b) in frame 0, from the fingertips (4.12)-(4.23).
    pub object_est: Pose,
    /// Global error e = (d, rho) (2.20), (2.22): m, rad, frame 0.
    pub error: [f64; 6],
    /// Current MLC gains (gamma_H, gamma_A), 1/s (4.32).
    pub gains: [f64; 2],
    /// Per finger, the normal force the MLC commands on the object, N: the grasp force
    /// planned from the load (2.96)-(2.107), ramped in while the hand closes; 0 for a
    /// finger without a force ref.
    pub normal_force_ref: [f64; FINGERS],
    /// Per finger, the normal force the fingertip reports (from its tendons), N.
    pub normal_force: [f64; FINGERS],
    /// `request_id` of the last object goal received on `task/object_goal` (0: none yet).
    pub goal_request_id: u64,
    /// `codes::GoalStatus` of that request: 1 none, 2 checking, 3 accepted, 4 refused.
    pub goal_status: u32,
    /// `codes::GoalRefusal`: why it was refused (1 when it was not).
    pub goal_refusal: u32,
}

/// `task/object_goal`, from a user (a script, an operator's tool): during a `manipulate`
/// phase, move the grasped object to `pose` instead of the phase's own target. mlc-master
/// checks it (finite, a unit quaternion, the move from the object's reference and the goal
/// within the bounds a task file's manipulate phase is held to, the arm reaches the path
/// there and the rest of the task from there, the hand holds the object there) and answers on `task/state` (`goal_request_id`, `goal_status`, `goal_refusal`).
/// Each new `request_id` is one request; a sample repeating the last one is ignored.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
#[type_name("handarm.ObjectGoal.v1")]
pub struct ObjectGoal {
    /// Common header.
    pub header: Header,
    /// The request's number, > 0, new for every request (a counter, a time).
    pub request_id: u64,
    /// The object goal pose (frame a of the thesis, the object's frame) in frame 0.
    pub pose: Pose,
}
