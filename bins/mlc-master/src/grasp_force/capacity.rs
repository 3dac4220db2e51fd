//! Whether the hand can press as hard as the plan needs: per grasping finger, at the
//! posture that puts its fingertip on the contact point, the largest multiple `k` of its
//! worst planned contact force `F` whose joint torques `tau = J_L^T k F` its tendons can
//! apply (`-A^T f = tau`, (4.63)) with every tension at least [`MIN_TENSION_N`] and every
//! motor's load `B^T f` within [`MOTOR_HEADROOM`] of its stall torque.
//!
//! The tensions that balance `tau` form a line family `f = f_p + N lambda` (N spans
//! `ker(A^T)`, the pretension directions); the constraints are half-planes in `lambda`, so
//! feasibility is a small linear program, solved exactly here by testing the vertices of
//! the constraint lines (a bounded non-empty polygon has one), and `k` by bisection (the
//! feasible `k` form an interval from 0, the constraints being linear in `(k, lambda)`).

use handarm_model::HandArm;
use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector3};

use super::GraspPlan;
use crate::MlcMasterError;
use crate::task::{GRASP_FINGERS, Task};

/// A tendon carries at least this tension, N: the tendons stay tense.
pub const MIN_TENSION_N: f64 = 0.5;
/// Fraction of a motor's stall torque the grasp may hold statically: the rest is the VLLC's
/// for tracking and pretension.
pub const MOTOR_HEADROOM: f64 = 0.7;
/// A contact point the inverse kinematics cannot reach within this is out of reach, m.
const REACH_TOL: f64 = 2e-4;

/// One finger's capacity at its contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerCapacity {
    /// the posture that reaches the contact point, rad
    pub q: SVector<f64, 4>,
    /// the worst planned contact force, N
    pub needed_n: f64,
    /// the largest force in that direction the tendons and motors can apply, N
    pub available_n: f64,
}

/// The capacity of every grasping finger.
#[derive(Debug, Clone, PartialEq)]
pub struct Capacity {
    /// per grasping finger
    pub fingers: [FingerCapacity; GRASP_FINGERS],
}

/// The posture of `finger` whose contact point is at `target` (palm frame), by damped
/// least squares from mid-range, or `None` if out of reach.
fn reach(model: &HandArm, finger: usize, target: &Vector3<f64>) -> Option<SVector<f64, 4>> {
    let chain = &model.fingers[finger];
    let lim = chain.limits();
    let mut q = SVector::<f64, 4>::from_fn(|i, _| 0.5 * (lim[i].lower + lim[i].upper));
    for _ in 0..500 {
        let (pose, j) = chain.fk_jacobian(&q);
        let e = target - pose.translation.vector;
        if e.norm() < 1e-7 {
            break;
        }
        let jl: SMatrix<f64, 3, 4> = j.fixed_rows::<3>(0).into_owned();
        let jjt = jl * jl.transpose() + nalgebra::Matrix3::identity() * 1e-6;
        let step = jl.transpose() * jjt.cholesky()?.solve(&e);
        q += step;
        for i in 0..4 {
            q[i] = q[i].clamp(lim[i].lower, lim[i].upper);
        }
    }
    let err = (chain.fk(&q).translation.vector - target).norm();
    (err < REACH_TOL).then_some(q)
}

/// Whether the tensions can apply the joint torques `tau` within the limits: rows of the
/// half-planes `c . lambda <= d` over `f = f_p + N lambda`.
fn feasible(model: &HandArm, finger: usize, tau: &SVector<f64, 4>) -> bool {
    let t = &model.tendons[finger];
    let at: DMatrix<f64> = DMatrix::from_fn(4, 6, |r, c| t.a[(c, r)]);
    let svd = at.clone().svd(true, true);
    let Some(pinv) = svd.pseudo_inverse(1e-12).ok() else {
        return false;
    };
    // -A^T f = tau
    let f_p: DVector<f64> = &pinv * DVector::from_iterator(4, tau.iter().map(|x| -x));
    if (&at * &f_p + DVector::from_iterator(4, tau.iter().copied())).norm() > 1e-9 {
        return false;
    }
    // ker(A^T): the range of the projector I - A^T+ A^T (square, so its SVD is full)
    let projector = DMatrix::<f64>::identity(6, 6) - &pinv * &at;
    let p_svd = projector.svd(true, false);
    let u = p_svd.u.expect("asked for U");
    let null: Vec<DVector<f64>> = (0..6)
        .filter(|&k| p_svd.singular_values[k] > 0.5)
        .map(|k| u.column(k).into_owned())
        .collect();
    if null.len() > 2 {
        // more than two pretension directions: not a hand this check knows
        return false;
    }
    let dim = null.len();
    let tau_max = MOTOR_HEADROOM * model.motor.stall_torque;
    // constraints c . lambda <= d
    let mut rows: Vec<([f64; 2], f64)> = Vec::new();
    for k in 0..6 {
        // -f_k <= -MIN  ->  -(N lambda)_k <= f_p,k - MIN
        let c = [
            -null.first().map_or(0.0, |n| n[k]),
            -null.get(1).map_or(0.0, |n| n[k]),
        ];
        rows.push((c, f_p[k] - MIN_TENSION_N));
    }
    for m in 0..5 {
        let bm = |v: &DVector<f64>| (0..6).map(|k| t.b[(k, m)] * v[k]).sum::<f64>();
        let load_p = bm(&f_p);
        let c = [null.first().map_or(0.0, bm), null.get(1).map_or(0.0, bm)];
        rows.push((c, tau_max - load_p));
        rows.push(([-c[0], -c[1]], tau_max + load_p));
    }
    let ok = |l: [f64; 2]| {
        rows.iter()
            .all(|(c, d)| c[0] * l[0] + c[1] * l[1] <= d + 1e-9 * (1.0 + d.abs()))
    };
    match dim {
        0 => ok([0.0, 0.0]),
        1 => {
            // an interval on lambda_0
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for (c, d) in &rows {
                if c[0].abs() < 1e-15 {
                    if *d < -1e-9 {
                        return false;
                    }
                } else if c[0] > 0.0 {
                    hi = hi.min(d / c[0]);
                } else {
                    lo = lo.max(d / c[0]);
                }
            }
            lo <= hi + 1e-12
        }
        _ => {
            for a in 0..rows.len() {
                for b in a + 1..rows.len() {
                    let (c1, d1) = rows[a];
                    let (c2, d2) = rows[b];
                    let det = c1[0] * c2[1] - c1[1] * c2[0];
                    if det.abs() < 1e-15 {
                        continue;
                    }
                    let l = [
                        (d1 * c2[1] - c1[1] * d2) / det,
                        (c1[0] * d2 - d1 * c2[0]) / det,
                    ];
                    if ok(l) {
                        return true;
                    }
                }
            }
            false
        }
    }
}

/// The capacity of each grasping finger of `model` for the forces of `plan`, at the
/// contact points of `task` with the palm at its pre-grasp pose. Refuses (an error whose
/// text says "the hand cannot hold this object", with the force needed and the force
/// available) a contact out of reach or a force beyond what the finger can apply.
pub fn check_capacity(
    task: &Task,
    plan: &GraspPlan,
    model: &HandArm,
) -> Result<Capacity, MlcMasterError> {
    let b_to_p = task.hand.palm_in_object.isometry().inverse();
    let sigma = task.sigma_nominal();
    let mut fingers = Vec::with_capacity(GRASP_FINGERS);
    for (i, contact) in sigma.iter().enumerate() {
        let name = model.finger_names[i].clone();
        let target = (b_to_p * nalgebra::Point3::from(*contact)).coords;
        let Some(q) = reach(model, i, &target) else {
            return Err(MlcMasterError::CannotHold {
                file: task.file.clone(),
                finger: name,
                why: format!(
                    "its contact point {:?} m (palm frame) is out of its reach",
                    [target.x, target.y, target.z]
                ),
            });
        };
        let f = b_to_p.rotation * plan.worst_force[i];
        let (_, j) = model.fingers[i].fk_jacobian(&q);
        let jl: SMatrix<f64, 3, 4> = j.fixed_rows::<3>(0).into_owned();
        let tau_unit = jl.transpose() * f;
        let (mut lo, mut hi) = (0.0, 64.0);
        if !feasible(model, i, &(tau_unit * lo)) {
            return Err(MlcMasterError::CannotHold {
                file: task.file.clone(),
                finger: name,
                why: "its tendons cannot even hold the pretension at the contact posture".into(),
            });
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if feasible(model, i, &(tau_unit * mid)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let cap = FingerCapacity {
            q,
            needed_n: f.norm(),
            available_n: lo * f.norm(),
        };
        if lo < 1.0 {
            return Err(MlcMasterError::CannotHold {
                file: task.file.clone(),
                finger: name,
                why: format!(
                    "it must press {:.2} N on the object (mass {} kg, mu {}, safety {}; the \
                     normal part {:.2} N), and its tendons and motors can apply at most \
                     {:.2} N in that direction at the contact posture (tendons >= {} N, \
                     motors <= {} of stall)",
                    cap.needed_n,
                    task.object.mass,
                    task.grasp.mu,
                    task.grasp.safety,
                    plan.normal_force[i],
                    cap.available_n,
                    MIN_TENSION_N,
                    MOTOR_HEADROOM
                ),
            });
        }
        fingers.push(cap);
    }
    Ok(Capacity {
        fingers: fingers.try_into().expect("GRASP_FINGERS fingers"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp_force::plan_grasp;

    use crate::grasp_force::thesis_task as thesis;

    /// Tensions for the joint torques `tau` found by brute force, apart from the linear
    /// program: T1-T4 (joints 2-4) as their least-squares solution shifted along the robot
    /// model's own pretension direction, scanned; T5/T6 (joint 1, motor 5) scanned over T6.
    /// The DIST-Hand's routing keeps the two groups apart (motors 1-4 on T1-T4, motor 5 on
    /// T5/T6), so each is searched on its own.
    fn tensions_exist(model: &HandArm, finger: usize, tau: &SVector<f64, 4>) -> bool {
        let t = &model.tendons[finger];
        let limit = MOTOR_HEADROOM * model.motor.stall_torque;
        let a_sub = t.a.fixed_view::<4, 3>(0, 1).into_owned();
        let rhs = -tau.fixed_rows::<3>(1).into_owned();
        // -A_sub^T f = tau_2..4: least-squares f_p = A_sub (A_sub^T A_sub)^-1 (-tau)
        let f_p = a_sub * (a_sub.transpose() * a_sub).try_inverse().unwrap() * rhs;
        let d = t.pretension_direction;
        let group = (0..=40_000).any(|k| {
            let lambda = -50.0 + k as f64 * 0.0025;
            let f = f_p + d * lambda;
            f.iter().all(|x| *x >= MIN_TENSION_N)
                && (0..4).all(|m| {
                    let load: f64 = (0..4).map(|r| t.b[(r, m)] * f[r]).sum();
                    load.abs() <= limit
                })
        });
        let pair = (0..=40_000).any(|k| {
            let t6 = MIN_TENSION_N + k as f64 * 0.001;
            // -(a5 T5 + a6 T6) = tau_1
            let t5 = (-tau[0] - t.a[(5, 0)] * t6) / t.a[(4, 0)];
            let load = t.b[(4, 4)] * t5 + t.b[(5, 4)] * t6;
            t5 >= MIN_TENSION_N && load.abs() <= limit
        });
        group && pair
    }

    /// The capacity against an independent search: just below it tensions that apply the
    /// torques exist, a little above it none do.
    #[test]
    fn the_thesis_grasp_is_within_capacity_and_a_heavy_one_is_refused() {
        let model = HandArm::load_shipped().unwrap();
        let task = thesis();
        let plan = plan_grasp(&task).unwrap();
        let cap = check_capacity(&task, &plan, &model).unwrap();
        let b_to_p = task.hand.palm_in_object.isometry().inverse();
        for (i, c) in cap.fingers.iter().enumerate() {
            let f = b_to_p.rotation * plan.worst_force[i];
            let (_, j) = model.fingers[i].fk_jacobian(&c.q);
            let jl: SMatrix<f64, 3, 4> = j.fixed_rows::<3>(0).into_owned();
            let k = c.available_n / c.needed_n;
            assert!(tensions_exist(
                &model,
                i,
                &(jl.transpose() * f * (k * 0.995))
            ));
            assert!(!tensions_exist(
                &model,
                i,
                &(jl.transpose() * f * (k * 1.01))
            ));
        }
        for (i, c) in cap.fingers.iter().enumerate() {
            eprintln!(
                "finger {i}: normal {:.3} N, needed {:.3} N, available {:.3} N, q {:?}",
                plan.normal_force[i],
                c.needed_n,
                c.available_n,
                c.q.as_slice()
            );
            assert!(c.available_n >= c.needed_n);
        }
        let mut heavy = thesis();
        heavy.object.mass = 2.0;
        heavy.grasp.mu = 0.3;
        let plan = plan_grasp(&heavy).unwrap();
        let e = check_capacity(&heavy, &plan, &model).unwrap_err();
        let text = e.to_string();
        eprintln!("{text}");
        assert!(text.contains("cannot hold this object"), "{text}");
        assert!(text.contains("at most"), "{text}");
    }

    #[test]
    fn a_contact_out_of_reach_is_refused() {
        let model = HandArm::load_shipped().unwrap();
        let mut task = thesis();
        task.hand.palm_in_object.position[2] = 0.3;
        let plan = plan_grasp(&task).unwrap();
        let text = check_capacity(&task, &plan, &model)
            .unwrap_err()
            .to_string();
        assert!(text.contains("out of its reach"), "{text}");
    }
}
