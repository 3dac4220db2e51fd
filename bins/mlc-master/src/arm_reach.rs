//! Whether the arm can put the palm where the task asks, checked before anything moves.
//!
//! The palm poses a task needs of the arm, with the grasp at its nominal place in the hand
//! (`[hand] palm_in_object`): the pre-grasp pose over the measured object, then every
//! sampled pose of each coordinated phase's object path (lift, rotations, the place over the
//! support). The check looks for arm postures within the joint limits that reach them
//! (within [`POS_TOL`] and [`ROT_TOL`]: the arm alone reaches every pose, and the phases'
//! own tolerances stay for what the controllers add):
//! damped least squares on the palm chain from a grid of starting postures spread over the
//! joint ranges for the pre-grasp pose, then continued along the paths from each posture
//! found, sample by sample, as the arm's controller moves continuously. A task passes when
//! one posture follows every path; else it is refused ([`MlcMasterError::CannotReach`]),
//! naming the phase, how far along its path, and how far the nearest posture is.
//!
//! The hand's share of a coordinated motion (`gamma_H`) moves the object in the hand a
//! little, so the arm follows a path close to, not exactly on, the nominal one: the check
//! is of the nominal path.

use nalgebra::{Isometry3, Matrix6, SVector, Vector6};

use handarm_model::{Chain, HandArm};

use crate::MlcMasterError;
use crate::task::{Motion, ObjectTarget, PalmTarget, Task};
use crate::traj::PosePath;

/// A pose counts as reached within this distance, m.
pub const POS_TOL: f64 = 1e-4;
/// and this angle, rad.
pub const ROT_TOL: f64 = 1e-3;
/// Samples of each coordinated phase's path.
const PATH_SAMPLES: usize = 20;
/// Distinct pre-grasp postures whose continuation is tried.
const MAX_BRANCHES: usize = 8;
/// Fractions of each of joints 1-3's range the starting grid takes.
const GRID: [f64; 3] = [1.0 / 6.0, 0.5, 5.0 / 6.0];
/// and of joint 5's (the wrist's bend: either side of its zero).
const WRIST_GRID: [f64; 2] = [0.25, 0.75];

/// What the check found of the nearest posture to a pose it could not reach.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Miss {
    pos_m: f64,
    rot_rad: f64,
    q: SVector<f64, 6>,
}

/// Damped least squares from `q`, joints clamped to their limits: the posture reached and
/// how far the palm is from `target`.
fn solve(
    chain: &Chain<6>,
    target: &Isometry3<f64>,
    mut q: SVector<f64, 6>,
    iterations: usize,
) -> Miss {
    let lim = chain.limits();
    let error = |q: &SVector<f64, 6>| {
        let (p, j) = chain.fk_jacobian(q);
        let dp = target.translation.vector - p.translation.vector;
        let dr = (target.rotation * p.rotation.inverse()).scaled_axis();
        (Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z), j)
    };
    for _ in 0..iterations {
        let (e, j) = error(&q);
        if e.fixed_rows::<3>(0).norm() < 1e-7 && e.fixed_rows::<3>(3).norm() < 1e-7 {
            break;
        }
        let a = j * j.transpose() + Matrix6::identity() * 1e-4;
        let Some(inv) = a.try_inverse() else { break };
        q += j.transpose() * inv * e * 0.5;
        for k in 0..6 {
            q[k] = q[k].clamp(lim[k].lower, lim[k].upper);
        }
    }
    let (e, _) = error(&q);
    Miss {
        pos_m: e.fixed_rows::<3>(0).norm(),
        rot_rad: e.fixed_rows::<3>(3).norm(),
        q,
    }
}

fn reached(m: &Miss) -> bool {
    m.pos_m <= POS_TOL && m.rot_rad <= ROT_TOL
}

/// The joints (from 1) at a limit in `q`.
fn at_limits(chain: &Chain<6>, q: &SVector<f64, 6>) -> Vec<usize> {
    chain
        .limits()
        .iter()
        .enumerate()
        .filter(|(k, l)| (q[*k] - l.lower).abs() < 1e-6 || (q[*k] - l.upper).abs() < 1e-6)
        .map(|(k, _)| k + 1)
        .collect()
}

/// A palm pose the arm must reach.
struct Waypoint {
    /// the phase's name
    phase: String,
    /// fraction of its path
    s: f64,
    /// frame 0
    palm: Isometry3<f64>,
}

/// The palm poses of the task's coordinated phases, in order.
fn palm_path(task: &Task) -> Vec<Waypoint> {
    let grasp = task.hand.palm_in_object.isometry();
    let mut object = task.object_pose();
    let mut out = Vec::new();
    for phase in &task.phases {
        let Motion::Coordinated { target, .. } = phase.motion() else {
            continue;
        };
        let path = match target {
            ObjectTarget::By { translate, rotate } => PosePath::by(&object, translate, rotate),
            ObjectTarget::Support { above } => PosePath::new(&object, &task.support_target(above)),
        };
        for k in 1..=PATH_SAMPLES {
            let s = k as f64 / PATH_SAMPLES as f64;
            out.push(Waypoint {
                phase: phase.name().to_owned(),
                s,
                palm: path.at(s, 0.0).0 * grasp,
            });
        }
        object = path.end();
    }
    out
}

/// The starting postures: a grid over joints 1-3 and the wrist's bend, the other wrist
/// joints at mid range.
fn seeds(chain: &Chain<6>) -> Vec<SVector<f64, 6>> {
    let lim = chain.limits();
    let at = |k: usize, f: f64| lim[k].lower + f * (lim[k].upper - lim[k].lower);
    let mut out = Vec::new();
    for &a in &GRID {
        for &b in &GRID {
            for &c in &GRID {
                for &w in &WRIST_GRID {
                    out.push(SVector::<f64, 6>::from_column_slice(&[
                        at(0, a),
                        at(1, b),
                        at(2, c),
                        at(3, 0.5),
                        at(4, w),
                        at(5, 0.5),
                    ]));
                }
            }
        }
    }
    out
}

/// Checks that the arm of `model` reaches the pre-grasp pose of `task` and follows the palm
/// path of every coordinated phase (see the module docs).
///
/// # Examples
///
/// ```
/// use handarm_mlc_master::Task;
/// use handarm_mlc_master::arm_reach::check_arm_reach;
/// use handarm_model::HandArm;
///
/// let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
/// let model = HandArm::load_shipped().unwrap();
/// let task = Task::load(&dir.join("tasks/thesis.toml")).unwrap();
/// check_arm_reach(&task, &model).unwrap();
///
/// // the same box 40 cm further out is beyond the arm
/// let text = std::fs::read_to_string(dir.join("tasks/thesis.toml")).unwrap()
///     .replace("position = [0.394, 0.127, -0.05]", "position = [0.794, 0.127, -0.05]");
/// let far = Task::from_toml_str(&text, std::path::Path::new("far.toml")).unwrap();
/// let e = check_arm_reach(&far, &model).unwrap_err().to_string();
/// assert!(e.contains("the arm cannot reach"), "{e}");
/// ```
pub fn check_arm_reach(task: &Task, model: &HandArm) -> Result<(), MlcMasterError> {
    let chain = model.palm_chain();
    let pre = task.pregrasp_palm();
    let approach = task.phases.iter().find(|p| {
        matches!(
            p.motion(),
            Motion::Kinematic {
                palm: PalmTarget::PreGrasp,
                ..
            }
        )
    });
    let Some(approach) = approach else {
        // no approach: the task never moves the arm to the object
        return Ok(());
    };
    let mut starts: Vec<SVector<f64, 6>> = Vec::new();
    let mut nearest: Option<Miss> = None;
    for seed in seeds(&chain) {
        let m = solve(&chain, &pre, seed, 2000);
        if reached(&m) {
            if starts.iter().all(|q| (q - m.q).norm() > 1e-2) {
                starts.push(m.q);
            }
            if starts.len() == MAX_BRANCHES {
                break;
            }
        } else if nearest.is_none_or(|n| m.pos_m + m.rot_rad * 0.05 < n.pos_m + n.rot_rad * 0.05) {
            nearest = Some(m);
        }
    }
    if starts.is_empty() {
        let m = nearest.expect("the grid has starting postures");
        return Err(cannot_reach(
            task,
            &chain,
            approach.name(),
            "its end, the pre-grasp pose",
            &m,
        ));
    }
    let path = palm_path(task);
    // the branch that gets furthest along the path, for the message
    let mut furthest: Option<(usize, Miss)> = None;
    for start in starts {
        let mut q = start;
        let mut failed = None;
        for (i, w) in path.iter().enumerate() {
            let m = solve(&chain, &w.palm, q, 400);
            if !reached(&m) {
                failed = Some((i, m));
                break;
            }
            q = m.q;
        }
        match failed {
            None => return Ok(()),
            Some((i, m)) => {
                if furthest.is_none_or(|(j, _)| i > j) {
                    furthest = Some((i, m));
                }
            }
        }
    }
    let (i, m) = furthest.expect("a branch failed");
    let w = &path[i];
    Err(cannot_reach(
        task,
        &chain,
        &w.phase,
        &format!("{:.0} % along its path", w.s * 100.0),
        &m,
    ))
}

fn cannot_reach(task: &Task, chain: &Chain<6>, phase: &str, at: &str, m: &Miss) -> MlcMasterError {
    let limits = at_limits(chain, &m.q);
    let joints = if limits.is_empty() {
        String::new()
    } else {
        format!(
            ", joint{} {} at {} limit",
            if limits.len() > 1 { "s" } else { "" },
            limits
                .iter()
                .map(|j| j.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            if limits.len() > 1 { "their" } else { "its" }
        )
    };
    MlcMasterError::CannotReach {
        file: task.file.clone(),
        phase: phase.to_owned(),
        at: at.to_owned(),
        why: format!(
            "with the object at {:?} m, rpy {:?} rad ([object]) and the palm at \
             [hand] palm_in_object, the nearest arm posture within the joint limits is \
             {:.1} mm and {:.1} deg away{joints}",
            task.object.position,
            task.object.rpy,
            m.pos_m * 1e3,
            m.rot_rad.to_degrees()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task_with(replace: &[(&str, &str)]) -> Task {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tasks/thesis.toml");
        let mut text = std::fs::read_to_string(&path).unwrap();
        for (a, b) in replace {
            assert!(text.contains(a), "{a}");
            text = text.replace(a, b);
        }
        Task::from_toml_str(&text, std::path::Path::new("variant.toml")).unwrap()
    }

    #[test]
    fn the_thesis_task_is_within_the_arms_reach() {
        let model = HandArm::load_shipped().unwrap();
        check_arm_reach(&crate::grasp_force::thesis_task(), &model).unwrap();
    }

    #[test]
    fn a_box_turned_away_from_the_arm_is_refused_naming_the_phase() {
        // turned -0.4 rad the pre-grasp pose is beyond the wrist (a run of it times out in
        // the approach); turned -0.2 rad the approach is reached but not the rotation
        let model = HandArm::load_shipped().unwrap();
        let far = task_with(&[(
            "rpy = [0.0, 0.0, 0.0]\nshape",
            "rpy = [0.0, 0.0, -0.4]\nshape",
        )]);
        let e = check_arm_reach(&far, &model).unwrap_err().to_string();
        assert!(
            e.contains("phase approach") && e.contains("pre-grasp"),
            "{e}"
        );
        let turned = task_with(&[(
            "rpy = [0.0, 0.0, 0.0]\nshape",
            "rpy = [0.0, 0.0, -0.2]\nshape",
        )]);
        let e = check_arm_reach(&turned, &model).unwrap_err().to_string();
        assert!(
            e.contains("the arm cannot reach") && !e.contains("approach"),
            "{e}"
        );
    }

    #[test]
    fn a_box_turned_towards_the_arm_is_reached() {
        let model = HandArm::load_shipped().unwrap();
        for yaw in ["0.2", "0.4", "0.8"] {
            let t = task_with(&[(
                "rpy = [0.0, 0.0, 0.0]\nshape",
                &format!("rpy = [0.0, 0.0, {yaw}]\nshape"),
            )]);
            check_arm_reach(&t, &model).unwrap_or_else(|e| panic!("yaw {yaw}: {e}"));
        }
    }
}
