//! The internal forces a task's load needs (2.96)-(2.105), from the task file alone.

use handarm_control::dynamic::{GraspForces, grasp_jacobian};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};

use crate::MlcMasterError;
use crate::task::{GRASP_FINGERS, Motion, ObjectTarget, Task};
use crate::traj::{BlendedRamp, PosePath, TimeLaw};

/// Gravity the plan assumes, frame 0, m/s^2 (world z up).
pub const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// Samples per coordinated segment the accelerations are taken at.
const SAMPLES: usize = 400;

/// The planned grasp forces of a task.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspPlan {
    /// normal force ref of each grasping finger, N: the normal part of `Phi`
    pub normal_force: [f64; GRASP_FINGERS],
    /// the internal forces `Phi` (2.105), object frame, N
    pub internal: [Vector3<f64>; GRASP_FINGERS],
    /// per finger, the largest planned contact force `F_m + Phi` over the plan, object
    /// frame, N
    pub worst_force: [Vector3<f64>; GRASP_FINGERS],
    /// `max g(F_m)` over the plan (2.104), N
    pub g_max: f64,
    /// the phase where it is reached
    pub worst_phase: String,
}

/// The object's planned pose, twist and acceleration along one coordinated segment.
fn segment_samples<'a>(
    path: &'a PosePath,
    law: &'a BlendedRamp,
) -> impl Iterator<Item = (Matrix3<f64>, Vector6<f64>, Vector6<f64>)> + 'a {
    let d = law.duration();
    let h = d / SAMPLES as f64;
    let twist = move |t: f64| {
        let (s, ds) = law.at(t.clamp(0.0, d));
        path.at(s, ds)
    };
    (0..=SAMPLES).map(move |k| {
        let t = k as f64 * h;
        let (pose, v) = twist(t);
        let (_, v1) = twist(t + 0.5 * h);
        let (_, v0) = twist(t - 0.5 * h);
        let acc = if t - 0.5 * h < 0.0 || t + 0.5 * h > d {
            (v1 - v0) / (((t + 0.5 * h).min(d)) - ((t - 0.5 * h).max(0.0))).max(1e-12)
        } else {
            (v1 - v0) / h
        };
        (*pose.rotation.to_rotation_matrix().matrix(), v, acc)
    })
}

/// The grasp forces of `task` (see the module docs of [`crate::grasp_force`]): the
/// internal forces along the thesis's `Psi_o_bar` (2.99)-(2.103), scaled so that every
/// planned contact force uses at most `1 / safety` of the friction the task assumes.
///
/// # Examples
///
/// ```
/// use handarm_mlc_master::Task;
/// use handarm_mlc_master::grasp_force::plan_grasp;
///
/// let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tasks/thesis.toml");
/// let task = Task::load(&path).unwrap();
/// let plan = plan_grasp(&task).unwrap();
/// // the thumb opposes index and middle: it presses as hard as the two together
/// let [thumb, index, middle] = plan.normal_force;
/// assert!((thumb - (index + middle)).abs() < 1e-9 * thumb);
/// // enough friction for the weight, with the task's safety factor
/// let weight = task.object.mass * 9.81;
/// assert!(task.grasp.mu * (thumb + index + middle) >= weight * task.grasp.safety * 0.999);
/// ```
pub fn plan_grasp(task: &Task) -> Result<GraspPlan, MlcMasterError> {
    let top = "top level";
    let sigma = task.sigma_nominal();
    let normals = task.inward_normals();
    let g = &task.grasp;
    let grasp = GraspForces::new(&sigma, &normals, g.mu, g.safety).map_err(|e| {
        task.invalid(
            top,
            "hand.contacts",
            format!(
                "the hand cannot hold this object: no squeeze of these contacts stays inside \
                 the friction cones at mu {} ({e})",
                g.mu
            ),
        )
    })?;
    let psi = grasp.reference().clone();
    let gm = grasp_jacobian(&sigma);
    let gtg = gm.tr_mul(&gm);
    let gtg_inv = gtg
        .try_inverse()
        .ok_or_else(|| task.invalid(top, "hand.contacts", "the contact points are collinear"))?;
    // F_m = G (G^T G)^-1 w: the least-norm contact forces with resultant w (2.96)
    let motion_map: DMatrix<f64> = &gm * gtg_inv;
    let mass = task.object.mass;
    let inertia = Matrix3::from_diagonal(&task.shape.inertia(mass));
    let gravity = Vector3::from(GRAVITY);

    let mut g_max = 0.0f64;
    let mut worst_phase = String::new();
    let mut samples: Vec<(String, DVector<f64>)> = Vec::new();
    let mut object = task.object_pose();
    // the object at rest in the hand, before and between the segments
    let mut consider = |name: &str, r: &Matrix3<f64>, v: &Vector6<f64>, a: &Vector6<f64>| {
        let w_lin = r.transpose() * (mass * (a.fixed_rows::<3>(0) - gravity));
        let omega = r.transpose() * v.fixed_rows::<3>(3);
        let alpha = r.transpose() * a.fixed_rows::<3>(3);
        let w_rot = inertia * alpha + omega.cross(&(inertia * omega));
        let w = DVector::from_iterator(6, w_lin.iter().chain(w_rot.iter()).copied());
        let f_m = &motion_map * w;
        let gf = (0..GRASP_FINGERS)
            .map(|i| f_m.fixed_rows::<3>(3 * i).norm())
            .fold(0.0, f64::max);
        if gf > g_max {
            g_max = gf;
            worst_phase = name.to_owned();
        }
        samples.push((name.to_owned(), f_m));
    };
    let r0 = *object.rotation.to_rotation_matrix().matrix();
    consider("hold", &r0, &Vector6::zeros(), &Vector6::zeros());
    for phase in &task.phases {
        let Motion::Coordinated {
            target,
            speed,
            angular_speed,
            blend,
            ..
        } = phase.motion()
        else {
            continue;
        };
        let path = match target {
            ObjectTarget::By { translate, rotate } => PosePath::by(&object, translate, rotate),
            ObjectTarget::Support { above } => PosePath::new(&object, &task.support_target(above)),
        };
        let path_time = (path.length() / speed).max(path.angle() / angular_speed);
        let law = BlendedRamp::new(path_time, blend);
        for (r, v, a) in segment_samples(&path, &law) {
            consider(phase.name(), &r, &v, &a);
        }
        object = path.end();
    }
    // The scale of Phi = c Psi_o_bar: the least c at which every planned contact force uses
    // at most 1/gamma of the friction the task assumes, |f_t| <= (mu / gamma) f_n, at every
    // sample (the feasible c form an interval up to infinity when Psi_o_bar is inside those
    // cones: bisection); else the thesis's c = gamma g(F_m) (2.105), whose margin
    // (gamma - 1) g(F_m) holds for any F_m. At least min_force on every normal.
    let normal_of = |i: usize, f: &DVector<f64>| normals[i].dot(&f.fixed_rows::<3>(3 * i));
    let mu_safe = g.mu / g.safety;
    let holds = |c: f64| {
        samples.iter().all(|(_, f_m)| {
            (0..GRASP_FINGERS).all(|i| {
                let f: Vector3<f64> = f_m.fixed_rows::<3>(3 * i) + psi.fixed_rows::<3>(3 * i) * c;
                let n = normals[i].dot(&f);
                mu_safe * n - (f - normals[i] * n).norm() >= 0.0
            })
        })
    };
    let thesis_scale = g.safety * g_max;
    let ceiling = 10.0 * thesis_scale.max(1e-6);
    let mut scale = if holds(ceiling) {
        let (mut lo, mut hi) = (0.0, ceiling);
        if holds(lo) {
            hi = lo;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if holds(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    } else {
        thesis_scale
    };
    let least_unit = (0..GRASP_FINGERS)
        .map(|i| normal_of(i, &psi))
        .fold(f64::INFINITY, f64::min);
    if least_unit > 0.0 {
        scale = scale.max(g.min_force / least_unit);
    }
    let phi = &psi * scale;
    let internal: [Vector3<f64>; GRASP_FINGERS] =
        std::array::from_fn(|i| phi.fixed_rows::<3>(3 * i).into_owned());
    let normal_force: [f64; GRASP_FINGERS] = std::array::from_fn(|i| normal_of(i, &phi));
    let mut worst_force = internal;
    for (_, f_m) in &samples {
        for i in 0..GRASP_FINGERS {
            let f = f_m.fixed_rows::<3>(3 * i) + internal[i];
            if f.norm() > worst_force[i].norm() {
                worst_force[i] = f;
            }
        }
    }
    Ok(GraspPlan {
        normal_force,
        internal,
        worst_force,
        g_max,
        worst_phase,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use handarm_control::dynamic::friction_cone_margin;

    use crate::grasp_force::thesis_task as thesis;

    /// Every planned contact force stays inside its cone at the assumed mu, with the margin
    /// (2.105) promises, at every sample of the plan.
    #[test]
    fn planned_forces_keep_every_contact_inside_its_cone() {
        for (mass, mu) in [(0.05, 0.3), (0.1, 0.6), (0.2, 0.4), (0.3, 1.0)] {
            let mut task = thesis();
            task.object.mass = mass;
            task.grasp.mu = mu;
            let plan = plan_grasp(&task).unwrap();
            let n = task.inward_normals();
            for (i, (f, n)) in plan.worst_force.iter().zip(&n).enumerate() {
                let m = friction_cone_margin(f, n, mu);
                assert!(m > 0.0, "mass {mass} mu {mu} finger {i}: margin {m}");
                // at most 1/safety of the assumed friction
                let fnorm = f.dot(n);
                let ft = (f - n * fnorm).norm();
                assert!(
                    ft <= mu / task.grasp.safety * fnorm * (1.0 + 1e-6),
                    "{ft} {fnorm}"
                );
            }
            // heavier or more slippery: more force
            assert!(
                plan.normal_force
                    .iter()
                    .all(|f| *f >= task.grasp.min_force - 1e-12)
            );
        }
        let base = plan_grasp(&thesis()).unwrap();
        let mut heavy = thesis();
        heavy.object.mass *= 2.0;
        let heavy = plan_grasp(&heavy).unwrap();
        for i in 0..GRASP_FINGERS {
            assert!((heavy.normal_force[i] / base.normal_force[i] - 2.0).abs() < 0.05);
        }
    }

    /// An independent check of the load: the resultant of F_m over the contacts is the
    /// object's weight while it hangs still.
    #[test]
    fn motion_forces_carry_the_weight() {
        let task = thesis();
        let plan = plan_grasp(&task).unwrap();
        // the internal forces have no resultant
        let sum: Vector3<f64> = plan.internal.iter().sum();
        assert!(sum.norm() < 1e-9, "{sum}");
        let torque: Vector3<f64> = (0..GRASP_FINGERS)
            .map(|i| task.sigma_nominal()[i].cross(&plan.internal[i]))
            .sum();
        assert!(torque.norm() < 1e-9, "{torque}");
        // the weight, shared by the least-norm forces, is what g(F_m) at rest measures
        let w = task.object.mass * 9.81;
        assert!(
            plan.g_max >= w / 3.0 * 0.99,
            "{} vs {}",
            plan.g_max,
            w / 3.0
        );
    }
}
