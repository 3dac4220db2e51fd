//! The scene's explicit spring-dampers against the integration step.
//!
//! The plant integrates by semi-implicit Euler (`dynamics`, `object`) with the contact
//! springs and dampers explicit. On one mode, `x'' = -omega^2 x - (c/m) x'`, one step maps
//! `(x, dt v)` by a matrix of trace `2 - a^2 - b` and determinant `1 - b` (`a = omega dt`,
//! `b = c dt / m`): it is stable while `b < 2` and `a^2 + 2 b < 4`. The scene keeps
//! [`MAX_OMEGA_DT`] and [`MAX_DAMPING_DT`] against the stiffest and most damped mode of each
//! contact: the object on its contact points ([`Scene::ground_step_load`]: a box's corners,
//! a cylinder's rim points, ...), the fingertips on the object
//! ([`Scene::fingertip_step_load`]; with the robot, the fingertips' own mobility too) and,
//! with the robot, the joint stops at the initial posture ([`Scene::validate_with_robot`];
//! their dampers are implicit in the step and stable at any value). The regularized
//! Coulomb friction of the contact points is not checked: its slope `mu N / v_s` acts as a
//! damper, and the plant holds that slope within what the step keeps stable
//! (`object::Ground::apply_contacts`), whatever the scene.
//!
//! Apart from the ranges (`bounds`) because a range is a property of one field, while a
//! step load combines a stiffness, a damping, the object's mass and inertia, the step and,
//! with the robot, the posture.

use handarm_dims::{ARM_JOINTS, FINGER_JOINTS, FINGERS, TREE_DOF, tree_index};
use handarm_model::HandArm;
use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector3};

use super::bounds::{Checker, num};
use super::{Scene, StopConfig};
use crate::PlantError;

/// Largest `omega dt` an explicit contact spring may reach. Semi-implicit Euler on
/// `m x'' = -k x` is stable while `omega dt < 2` (`omega^2 = k / m`); a quarter of that
/// resolves the contact's period in more than 12 steps, so its energy error stays small.
pub const MAX_OMEGA_DT: f64 = 0.5;

/// Largest `c dt / m` an explicit contact damper may reach. A damper alone is stable while
/// `c dt / m < 2` (each step scales the relative velocity by `1 - c dt / m`), a spring and a
/// damper together while `(omega dt)^2 + 2 c dt / m < 4`; with [`MAX_OMEGA_DT`] this bound
/// keeps the sum at 3.25, so the worst mode still decays by a sixth every step.
pub const MAX_DAMPING_DT: f64 = 1.5;

/// The most demanding mode of one explicit spring-damper contact against the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLoad {
    /// `omega dt` of its stiffest mode
    pub omega_dt: f64,
    /// `c dt / m` of its most damped mode
    pub damping_dt: f64,
    /// the stiffness that would put that mode at [`MAX_OMEGA_DT`], in the field's unit
    pub max_stiffness: f64,
    /// the damping that would put that mode at [`MAX_DAMPING_DT`], in the field's unit
    pub max_damping: f64,
}

impl StepLoad {
    /// The load of a spring `k` and damper `c` on an inverse (effective) mass `inv_mass`
    /// at step `dt`.
    fn new(k: f64, c: f64, inv_mass: f64, dt: f64) -> Self {
        Self {
            omega_dt: (k * inv_mass).sqrt() * dt,
            damping_dt: c * inv_mass * dt,
            max_stiffness: (MAX_OMEGA_DT / dt).powi(2) / inv_mass,
            max_damping: MAX_DAMPING_DT / (dt * inv_mass),
        }
    }
}

/// `v > 0` rounded down to 4 significant digits (a largest allowed value as an error gives
/// it: never above the true one).
fn floor4(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return v;
    }
    let scale = 10f64.powi(v.log10().floor() as i32 - 3);
    (v / scale).floor() * scale
}

impl Checker<'_> {
    /// An explicit spring-damper against the step (see [`MAX_OMEGA_DT`],
    /// [`MAX_DAMPING_DT`]), acting on `what` (named in the error).
    pub(super) fn step(
        &self,
        spring: &Spring,
        load: &StepLoad,
        what: &str,
        rate_hz: u32,
    ) -> Result<(), PlantError> {
        if load.omega_dt > MAX_OMEGA_DT {
            return Err(self.fail(
                spring.k_field,
                format!(
                    "{} {} (omega dt = {:.3} on {what} at {rate_hz} Hz; the largest stiffness \
                     allowed there is {} {})",
                    num(spring.k),
                    spring.k_unit,
                    load.omega_dt,
                    num(floor4(load.max_stiffness)),
                    spring.k_unit,
                ),
                "omega dt must be at most 0.5: semi-implicit Euler is stable below 2, and a \
                 quarter of that resolves the period",
            ));
        }
        if load.damping_dt > MAX_DAMPING_DT {
            return Err(self.fail(
                spring.c_field,
                format!(
                    "{} {} (c dt / m = {:.3} on {what} at {rate_hz} Hz; the largest damping \
                     allowed there is {} {})",
                    num(spring.c),
                    spring.c_unit,
                    load.damping_dt,
                    num(floor4(load.max_damping)),
                    spring.c_unit,
                ),
                "c dt / m must be at most 1.5: the explicit damper is stable below 2, with the \
                 spring while (omega dt)^2 + 2 c dt / m < 4",
            ));
        }
        Ok(())
    }
}

/// A spring-damper of the scene: its fields, values and units.
pub(super) struct Spring {
    k_field: &'static str,
    c_field: &'static str,
    k: f64,
    c: f64,
    k_unit: &'static str,
    c_unit: &'static str,
}

impl Spring {
    /// A contact spring-damper, N/m and N s/m.
    pub(super) fn contact(k_field: &'static str, c_field: &'static str, k: f64, c: f64) -> Self {
        Self {
            k_field,
            c_field,
            k,
            c,
            k_unit: "N/m",
            c_unit: "N s/m",
        }
    }

    /// A joint stop, N m/rad and N m s/rad.
    fn stop(k_field: &'static str, c_field: &'static str, stop: &StopConfig) -> Self {
        Self {
            k_field,
            c_field,
            k: stop.stiffness,
            c: stop.damping,
            k_unit: "N m/rad",
            c_unit: "N m s/rad",
        }
    }
}

impl Scene {
    /// The object's contacts with the table and the support against the step: the object
    /// resting on the most contact points a plane touches at once, in parallel, on the
    /// largest mobility of one of them
    /// ([`Shape::resting_contacts`](crate::object::Shape::resting_contacts): a box flat on
    /// a face, its 4 corners, with the bounce `omega^2 = 4 k / m` and the rocking about
    /// each body axis i, `omega^2 = 4 k h_j^2 / I_i`, `h_j` the half edge across it; a
    /// cylinder on a cap or its side; a sphere on its point); the same with the damper `c`
    /// for `c dt / m`.
    pub fn ground_step_load(&self) -> StepLoad {
        let m = self.object_mass();
        let inertia = Vector3::from(self.object_inertia());
        let (points, inv) = self.object_shape().resting_contacts(m, &inertia);
        StepLoad::new(
            self.contact.ground_stiffness,
            self.contact.ground_damping,
            points * inv,
            self.dt(),
        )
    }

    /// The fingertip contacts against the step, with `tip_inverse_mass` the largest inverse
    /// effective mass of a fingertip contact point, 1/kg (0: rigid fingertips, the object
    /// alone). Each contact is a 3-D spring between a fingertip and a point of the object
    /// surface; its highest mode is bounded by `omega^2 <= k (1 / m_tip + n / m_point)`, the
    /// fingertips' mobilities being separate and the object's adding over the `n` =
    /// [`FINGERS`] contacts, with the object's mobility at a surface point at most
    /// `1 / m_point = 1 / m + rho^2 / I_min` (`rho` the shape's bounding radius: a box's
    /// half diagonal).
    pub fn fingertip_step_load(&self, tip_inverse_mass: f64) -> StepLoad {
        let m = self.object_mass();
        let inertia = self.object_inertia();
        let i_min = inertia.iter().copied().fold(f64::INFINITY, f64::min);
        let point = 1.0 / m + self.object_shape().bounding_radius_squared() / i_min;
        StepLoad::new(
            self.contact.fingertip_stiffness,
            self.contact.fingertip_damping,
            tip_inverse_mass + FINGERS as f64 * point,
            self.dt(),
        )
    }

    /// The checks that need the robot description, at the initial posture: the joint stops
    /// against the step (`omega^2 = k (M^-1)_jj`, the joint's effective inertia with every
    /// other joint free; the stop damper is implicit in the step, stable at any value), and
    /// the fingertip contacts with the fingertips' own mobility (the largest eigenvalue of
    /// `J_L M_f^-1 J_L^T`, the finger's 4x4 block of `M` with the arm held). Posture changes
    /// move these modes (the wrist singularity lowers joint 6's effective inertia), so this
    /// is a necessary check, not a proof. `origin` names the scene in errors.
    pub fn validate_with_robot(&self, origin: &str, model: &HandArm) -> Result<(), PlantError> {
        let c = Checker::new(origin);
        let loads = self.robot_step_loads(model)?;
        let stops = [
            (
                Spring::stop("arm.stops.stiffness", "arm.stops.damping", &self.arm.stops),
                &loads.arm_stops,
                "the arm joints' effective inertia at arm.q0",
            ),
            (
                Spring::stop(
                    "hand.stops.stiffness",
                    "hand.stops.damping",
                    &self.hand.stops,
                ),
                &loads.finger_stops,
                "the finger joints' effective inertia at hand.q0",
            ),
        ];
        for (spring, load, what) in stops {
            c.step(&spring, load, what, self.sim.rate_hz)?;
        }
        c.step(
            &self.fingertip_spring(),
            &loads.fingertips,
            &format!(
                "the {} kg object and the fingertips at hand.q0",
                num(self.object_mass())
            ),
            self.sim.rate_hz,
        )
    }

    /// The step loads of the joint stops and the fingertip contacts on the robot `model`
    /// at the scene's initial posture (see [`Scene::validate_with_robot`]).
    pub fn robot_step_loads(&self, model: &HandArm) -> Result<RobotStepLoads, PlantError> {
        let tree = &model.dynamics;
        let n = tree.dof();
        if n != TREE_DOF {
            return Err(PlantError::Model {
                what: format!("the dynamics tree has {n} joints, expected {TREE_DOF}"),
            });
        }
        let mut q = DVector::zeros(n);
        q.rows_mut(0, ARM_JOINTS).copy_from_slice(&self.arm.q0);
        for (i, qf) in self.hand.q0.iter().enumerate() {
            for (j, &v) in qf.iter().enumerate() {
                q[tree_index(i, j)] = v;
            }
        }
        let mut ws = tree.workspace();
        let mut m = DMatrix::zeros(n, n);
        tree.mass_matrix(&q, &mut ws, &mut m);
        let not_pd = || PlantError::Model {
            what: "the mass matrix at the scene's initial posture is not positive definite".into(),
        };
        let m_inv = m.clone().cholesky().ok_or_else(not_pd)?.inverse();
        let dt = self.dt();
        let diag_max =
            |range: std::ops::Range<usize>| range.map(|j| m_inv[(j, j)]).fold(0.0, f64::max);
        let arm = diag_max(0..ARM_JOINTS);
        let fingers = diag_max(ARM_JOINTS..n);
        let mut tip = 0.0f64;
        for (i, chain) in model.fingers.iter().enumerate() {
            let qf = SVector::<f64, FINGER_JOINTS>::from(self.hand.q0[i]);
            let jl = chain.jacobian(&qf).fixed_rows::<3>(0).into_owned();
            let mf = SMatrix::<f64, FINGER_JOINTS, FINGER_JOINTS>::from_fn(|r, k| {
                m[(tree_index(i, r), tree_index(i, k))]
            });
            let mf_inv = mf.cholesky().ok_or_else(not_pd)?.inverse();
            let mobility = jl * mf_inv * jl.transpose();
            tip = tip.max(mobility.symmetric_eigenvalues().max());
        }
        Ok(RobotStepLoads {
            arm_stops: StepLoad::new(self.arm.stops.stiffness, 0.0, arm, dt),
            finger_stops: StepLoad::new(self.hand.stops.stiffness, 0.0, fingers, dt),
            fingertips: self.fingertip_step_load(tip),
            tip_inverse_mass: tip,
        })
    }

    /// The fingertip contact's spring-damper.
    pub(super) fn fingertip_spring(&self) -> Spring {
        Spring::contact(
            "contact.fingertip_stiffness",
            "contact.fingertip_damping",
            self.contact.fingertip_stiffness,
            self.contact.fingertip_damping,
        )
    }
}

/// The step loads of the spring-dampers that act on the robot, at a scene's initial
/// posture ([`Scene::robot_step_loads`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotStepLoads {
    /// the arm's joint stops, on the smallest effective inertia of an arm joint
    pub arm_stops: StepLoad,
    /// the fingers' joint stops, on the smallest effective inertia of a finger joint
    pub finger_stops: StepLoad,
    /// the fingertip contacts, on the object and the most mobile fingertip
    pub fingertips: StepLoad,
    /// the largest inverse effective mass of a fingertip contact point, 1/kg
    pub tip_inverse_mass: f64,
}
