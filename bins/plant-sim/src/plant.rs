//! The whole plant: arm + hand tree, finger drives, arm servo, the object, table and
//! support, and the fingertip contacts between them, advanced in fixed steps.
//!
//! One step (all forces from the state at the start of the step, then symplectic Euler):
//! 1. the arm servo, at its own rate: gravity torques `g(q)` (RNEA with qd = qdd = 0) as
//!    feed-forward, PI on the velocity error, the URDF joint speed limits enforced (see
//!    `servo`), torque held until the next servo cycle;
//! 2. tendon tensions (4.65) and their joint torques `-A^T f` for each finger;
//! 3. fingertip kinematics in world: `P_f` (2.109), `v_Pf = J_L qd` (2.114),
//!    `w_pf = J_A qd` (2.116), with `J` over the arm and that finger's joints;
//! 4. fingertip contacts (2.108)-(2.113), their joint torques `m_c = J_L^T F` (2.117) on the
//!    arm *and* finger joints, and `-F` on the object (2.118)-(2.119);
//! 5. the object's contacts with the table and the support block (see `object`);
//! 6. motors (implicit in their speed terms, see `finger`), with the tendon load `B^T f`;
//! 7. the tree (2.14) and the object (2.9) integrated (see `dynamics` and `object`).
//!
//! What depends on the state alone (the gravity torques of 1., the body poses, `M` with the
//! implicit terms factorized, the bias of (2.14)) is [`Plant::prepare_step`]: a lockstep
//! master runs it for the first step of a tick while the controllers compute that tick's
//! commands.
//!
//! Frames: world <0> is the scene's frame (z up); the tree's base is the arm base, placed
//! in world by `arm.base_position`/`base_rpy`, so gravity is rotated into it.

use handarm_dims::{ARM, ARM_JOINTS, FINGER_JOINTS, finger_joints, tree_index};
use nalgebra::{
    DVector, Isometry3, Matrix3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector4,
};

use handarm_model::{Chain, HandArm, Tree, TreeWorkspace, skew};

use crate::PlantError;
use crate::contact::{TipContact, TipContactParams, TipState};
use crate::dynamics::{Dynamics, JointParams, JointSpace};
use crate::finger::{DriveLanes, FingerDrive, MotorParams, TendonParams};
use crate::hand_tree::HandTree;
use crate::noise::{SplitMix64, measure};
use crate::object::{Ground, RigidObject};
use crate::scene::{Scene, SensorConfig};
use crate::servo::ArmServo;

/// Number of joints of the hand-arm tree: arm 6, then finger i at `6 + 4 i`.
pub use handarm_dims::TREE_DOF as DOF;

/// Kinematic description of the hand-arm tree the plant needs for the fingertips.
#[derive(Debug, Clone)]
pub struct Kinematics {
    /// arm chain, arm base -> flange
    pub arm: Chain<6>,
    /// tool offset, flange -> palm
    pub tool: Isometry3<f64>,
    /// finger chains, palm -> fingertip contact point; 0 is the thumb
    pub fingers: [Chain<4>; 4],
}

/// The model crate's rigid-body [`Tree`] as the plant's [`Dynamics`]: CRBA for `M`, RNEA
/// with `qdd = 0` for the bias, in preallocated workspaces.
#[derive(Debug, Clone)]
pub struct TreeDynamics {
    tree: Tree,
    ws: TreeWorkspace,
    zeros: DVector<f64>,
}

impl TreeDynamics {
    /// Wraps a tree with its workspace.
    pub fn new(tree: Tree) -> Self {
        let ws = tree.workspace();
        let zeros = DVector::zeros(tree.dof());
        Self { tree, ws, zeros }
    }
}

impl Dynamics for TreeDynamics {
    fn dof(&self) -> usize {
        self.tree.dof()
    }
    fn parents(&self) -> Vec<Option<usize>> {
        self.tree.bodies().iter().map(|b| b.parent).collect()
    }
    fn mass_matrix(&mut self, q: &DVector<f64>, m: &mut nalgebra::DMatrix<f64>) {
        self.tree.mass_matrix(q, &mut self.ws, m);
    }
    fn bias(
        &mut self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        gravity: &Vector3<f64>,
        h: &mut DVector<f64>,
    ) {
        self.tree.rnea(q, qd, &self.zeros, gravity, &mut self.ws, h);
    }
    fn potential_energy(&mut self, q: &DVector<f64>, gravity: &Vector3<f64>) -> f64 {
        self.tree.potential_energy(q, gravity, &mut self.ws)
    }
}

/// Everything from the robot description the plant is built from.
pub struct RobotParts {
    /// kinematics for the fingertips
    pub kinematics: Kinematics,
    /// rigid-body tree of the 22 joints (arm base frame): an arm chain of 6 carrying four
    /// finger chains of 4
    pub dynamics: Tree,
    /// tendon data per finger
    pub tendons: [TendonParams; 4],
    /// the finger motor model
    pub motor: MotorParams,
}

/// What the controllers (or a test) send to the plant each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantInputs {
    /// arm joint velocity references for the servo, rad/s
    pub arm_qd_ref: [f64; 6],
    /// per finger, motor duties in [-1, 1] (voltage fraction on the HS-81MG, see `finger`)
    pub motor_cmd: [[f64; 5]; 4],
    /// per finger, "open": release the fingertip contact and do not engage
    pub open: [bool; 4],
}

/// Raw sensors of one finger (what `hw/finger/<i>/sensors` carries).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FingerSensors {
    /// joint angles (Hall sensors), rad, quantized and noisy as the scene says
    pub joint_angles: [f64; 4],
    /// motor angles, rad, output shaft
    pub motor_angles: [f64; 5],
    /// motor velocities, rad/s
    pub motor_velocities: [f64; 5],
}

/// Ground truth of one fingertip contact.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactTruth {
    /// engaged
    pub active: bool,
    /// force of the fingertip on the object, world, N (the opposite of (2.108))
    pub force: [f64; 3],
    /// friction-cone margin atan(mu) - angle to the inward normal, rad
    pub margin: f64,
    /// slip events so far
    pub slips: u64,
}

/// Ground truth of the world (what `sim/truth` carries).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// simulated time, s
    pub time: f64,
    /// object center of mass, world, m
    pub object_position: [f64; 3],
    /// object orientation, unit quaternion [x, y, z, w], body to world
    pub object_orientation: [f64; 4],
    /// object linear velocity, world, m/s
    pub object_velocity: [f64; 3],
    /// object angular velocity, world, rad/s
    pub object_angular_velocity: [f64; 3],
    /// per finger contact
    pub contacts: [ContactTruth; 4],
}

/// The simulated world.
pub struct Plant {
    /// ground contacts of the object in the last step (table and support)
    ground_touching: usize,
    dt: f64,
    steps: u64,
    steps_per_tick: u64,
    servo_every: u64,
    gravity: Vector3<f64>,
    gravity_base: Vector3<f64>,
    base: Isometry3<f64>,
    kin: Kinematics,
    dynamics: HandTree,
    joints: JointSpace,
    servo: ArmServo,
    gravity_torque: DVector<f64>,
    zeros: DVector<f64>,
    tau: DVector<f64>,
    drives: [FingerDrive; 4],
    /// the four drives in lanes (their state stays in `drives`)
    drive_lanes: DriveLanes,
    object: RigidObject,
    ground: Ground,
    tips: [TipContact; 4],
    tip_params: TipContactParams,
    rng: SplitMix64,
    sensor_cfg: SensorConfig,
    sensors: [FingerSensors; 4],
    /// fingertip contact-point positions, world, of the last step
    tip_positions: [Vector3<f64>; 4],
    /// the state-only half of the next step is done (see [`Plant::prepare_step`])
    prepared: bool,
}

impl std::fmt::Debug for Plant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plant")
            .field("time", &self.time())
            .field("q", &self.joints.q)
            .finish_non_exhaustive()
    }
}

fn iso(position: &[f64; 3], rpy: &[f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

impl RobotParts {
    /// The parts of a loaded robot description.
    pub fn from_model(model: &HandArm) -> Self {
        let m = &model.motor;
        let motor = MotorParams {
            stall_torque: m.stall_torque,
            no_load_speed: m.no_load_speed,
            inertia: m.output_inertia(),
            viscous: m.viscous_friction,
            coulomb: m.coulomb_friction,
            coulomb_velocity: 0.05,
        };
        let tendons = std::array::from_fn(|i| {
            let t = &model.tendons[i];
            TendonParams {
                a: t.a,
                b: t.b,
                stiffness: SVector::from(t.stiffness),
                pretension: SVector::from(t.pretension),
            }
        });
        RobotParts {
            kinematics: Kinematics {
                arm: model.arm.clone(),
                tool: model.tool,
                fingers: model.fingers.clone(),
            },
            dynamics: model.dynamics.clone(),
            tendons,
            motor,
        }
    }
}

impl Plant {
    /// Builds the plant of a robot description and a (validated) scene.
    pub fn new(model: &HandArm, scene: &Scene) -> Result<Plant, PlantError> {
        Plant::from_parts(RobotParts::from_model(model), scene)
    }

    /// Builds the plant from the robot parts and a (validated) scene.
    pub fn from_parts(parts: RobotParts, scene: &Scene) -> Result<Plant, PlantError> {
        let RobotParts {
            kinematics: kin,
            dynamics,
            tendons,
            motor,
        } = parts;
        // checks the shape: an arm chain of 6, four finger chains of 4 on its last body
        let dynamics = HandTree::new(&dynamics)?;
        let dt = scene.dt();
        let mut q0 = vec![0.0; DOF];
        q0[..6].copy_from_slice(&scene.arm.q0);
        for (i, qf) in scene.hand.q0.iter().enumerate() {
            q0[finger_joints(i)].copy_from_slice(qf);
        }
        for (j, lim) in kin.arm.limits().iter().enumerate() {
            if !lim.contains(q0[j]) {
                return Err(PlantError::SceneValue {
                    origin: "scene".into(),
                    field: format!("arm.q0[{j}]"),
                    value: format!("{}", q0[j]),
                    reason: "outside the joint limits of the robot description",
                });
            }
        }
        for (i, finger) in kin.fingers.iter().enumerate() {
            for (j, lim) in finger.limits().iter().enumerate() {
                if !lim.contains(q0[tree_index(i, j)]) {
                    return Err(PlantError::SceneValue {
                        origin: "scene".into(),
                        field: format!("hand.q0[{i}][{j}]"),
                        value: format!("{}", q0[tree_index(i, j)]),
                        reason: "outside the joint limits of the robot description",
                    });
                }
            }
        }
        let mut params = Vec::with_capacity(DOF);
        for (j, lim) in kin.arm.limits().iter().enumerate() {
            let f = &scene.arm.friction;
            params.push(JointParams {
                viscous: f.viscous_at(j),
                coulomb: f.coulomb_at(j),
                coulomb_velocity: f.coulomb_velocity,
                limits: (lim.lower, lim.upper),
                stop_stiffness: scene.arm.stops.stiffness,
                stop_damping: scene.arm.stops.damping,
            });
        }
        for finger in &kin.fingers {
            for (j, lim) in finger.limits().iter().enumerate() {
                let f = &scene.hand.friction;
                params.push(JointParams {
                    viscous: f.viscous_at(j),
                    coulomb: f.coulomb_at(j),
                    coulomb_velocity: f.coulomb_velocity,
                    limits: (lim.lower, lim.upper),
                    stop_stiffness: scene.hand.stops.stiffness,
                    stop_damping: scene.hand.stops.damping,
                });
            }
        }
        let joints = JointSpace::new(&dynamics, &q0, params);
        let drives = std::array::from_fn(|i| {
            let q = Vector4::from_column_slice(&q0[finger_joints(i)]);
            FingerDrive::new(tendons[i].clone(), motor.clone(), &q, dt)
        });
        let base = iso(&scene.arm.base_position, &scene.arm.base_rpy);
        let gravity = Vector3::from(scene.sim.gravity);
        let steps_per_tick = u64::from(scene.steps_per_tick());
        let servo_every = u64::from(scene.sim.rate_hz / scene.arm.servo.rate_hz);
        let velocity_limits = std::array::from_fn(|j| kin.arm.limits()[j].velocity);
        let mut plant = Plant {
            dt,
            steps: 0,
            steps_per_tick,
            servo_every,
            gravity,
            gravity_base: base.rotation.inverse_transform_vector(&gravity),
            base,
            kin,
            dynamics,
            joints,
            servo: ArmServo::new(scene.arm.servo.clone(), velocity_limits),
            gravity_torque: DVector::zeros(DOF),
            zeros: DVector::zeros(DOF),
            tau: DVector::zeros(DOF),
            drive_lanes: DriveLanes::new(&drives),
            drives,
            ground_touching: 0,
            object: RigidObject::from_scene(scene),
            ground: Ground::from_scene(scene),
            tips: Default::default(),
            tip_params: TipContactParams {
                k: scene.contact.fingertip_stiffness,
                b: scene.contact.fingertip_damping,
                capture: scene.contact.capture_distance,
                force_floor: 1e-3,
            },
            rng: SplitMix64::new(scene.sim.seed),
            sensor_cfg: scene.sensors.clone(),
            sensors: Default::default(),
            tip_positions: [Vector3::zeros(); 4],
            prepared: false,
        };
        let mismatch = plant.kinematics_mismatch();
        if mismatch > 1e-9 {
            return Err(PlantError::Model {
                what: format!(
                    "kinematic chains and dynamics tree disagree by {mismatch:e} at the initial state"
                ),
            });
        }
        plant.sample_sensors();
        Ok(plant)
    }

    /// Integration step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Simulated time, s (an exact multiple of the step).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// World pose of the palm and the arm Jacobian (6 x 6, world, at the flange) with the
    /// flange position.
    fn arm_kinematics(&self) -> (Isometry3<f64>, SMatrix<f64, 6, 6>, Vector3<f64>) {
        let qa = SVector::<f64, 6>::from_column_slice(&self.joints.q.as_slice()[..6]);
        let (flange, ja) = self.kin.arm.fk_jacobian(&qa);
        let r = self.base.rotation.to_rotation_matrix();
        let mut jw = SMatrix::<f64, 6, 6>::zeros();
        jw.fixed_view_mut::<3, 6>(0, 0)
            .copy_from(&(r.matrix() * ja.fixed_view::<3, 6>(0, 0)));
        jw.fixed_view_mut::<3, 6>(3, 0)
            .copy_from(&(r.matrix() * ja.fixed_view::<3, 6>(3, 0)));
        let flange_w = self.base * flange;
        (flange_w * self.kin.tool, jw, flange_w.translation.vector)
    }

    /// World Jacobian (rows: linear, angular) of fingertip `i` over the arm joints (columns
    /// 0..6) and its own joints (6..10), and the tip position, world.
    fn tip_jacobian(
        &self,
        i: usize,
        palm: &Isometry3<f64>,
        ja: &SMatrix<f64, 6, 6>,
        flange: &Vector3<f64>,
    ) -> (Vector3<f64>, SMatrix<f64, 6, 10>) {
        let qf = SVector::<f64, 4>::from_column_slice(&self.joints.q.as_slice()[finger_joints(i)]);
        let (tip, jf) = self.kin.fingers[i].fk_jacobian(&qf);
        let p = (palm * tip).translation.vector;
        let rp: Matrix3<f64> = *palm.rotation.to_rotation_matrix().matrix();
        let mut j = SMatrix::<f64, 6, 10>::zeros();
        // arm: v_tip = v_flange + w x (p - p_flange)
        let lin = ja.fixed_view::<3, 6>(0, 0) - skew(&(p - flange)) * ja.fixed_view::<3, 6>(3, 0);
        j.fixed_view_mut::<3, 6>(0, 0).copy_from(&lin);
        j.fixed_view_mut::<3, 6>(3, 0)
            .copy_from(&ja.fixed_view::<3, 6>(3, 0));
        j.fixed_view_mut::<3, 4>(0, 6)
            .copy_from(&(rp * jf.fixed_view::<3, 4>(0, 0)));
        j.fixed_view_mut::<3, 4>(3, 6)
            .copy_from(&(rp * jf.fixed_view::<3, 4>(3, 0)));
        (p, j)
    }

    /// Largest difference, at the current state, between the fingertip positions and
    /// Jacobians computed from the tree's body poses and from the model's kinematic chains
    /// (arm, tool, finger): the two descriptions must be the same robot. Also the fingertip
    /// velocities the step uses (from the RNEA's body velocities) against `J qd`.
    pub fn kinematics_mismatch(&mut self) -> f64 {
        self.prepared = false;
        if self.prepare_step().is_err() {
            return f64::INFINITY;
        }
        let (palm, ja, flange) = self.arm_kinematics();
        let rb: Matrix3<f64> = *self.base.rotation.to_rotation_matrix().matrix();
        let mut worst: f64 = 0.0;
        for i in 0..4 {
            let (pw, jw) = self.tip_jacobian(i, &palm, &ja, &flange);
            let (pb, jb) = self.tip_from_tree(i);
            let p = self.base * nalgebra::Point3::from(pb);
            worst = worst.max((p.coords - pw).norm());
            let mut jt = jb;
            for c in 0..10 {
                let lin = rb * jb.fixed_view::<3, 1>(0, c);
                let ang = rb * jb.fixed_view::<3, 1>(3, c);
                jt.fixed_view_mut::<3, 1>(0, c).copy_from(&lin);
                jt.fixed_view_mut::<3, 1>(3, c).copy_from(&ang);
            }
            worst = worst.max((jt - jw).amax());
            // the fingertip velocities the step uses: the RNEA's, J qd here
            let mut qd = SVector::<f64, 10>::zeros();
            qd.fixed_rows_mut::<6>(0)
                .copy_from_slice(&self.joints.qd.as_slice()[..6]);
            qd.fixed_rows_mut::<4>(6)
                .copy_from_slice(&self.joints.qd.as_slice()[finger_joints(i)]);
            let tw = jb * qd;
            let (_, v, w) = self.tip_motion(i);
            worst = worst.max((v - tw.fixed_rows::<3>(0)).amax());
            worst = worst.max((w - tw.fixed_rows::<3>(3)).amax());
        }
        worst
    }

    /// Fingertip `i` from the tree's body poses (valid after `dynamics.update(q)`): position
    /// in the base frame and the base-frame Jacobian (rows linear, angular) over the arm
    /// joints (columns 0..6) and the finger's joints (6..10): column `j` is
    /// `(s_j x (p - o_j), s_j)`, (2.114), (2.116).
    fn tip_from_tree(&self, i: usize) -> (Vector3<f64>, SMatrix<f64, 6, 10>) {
        let (r, o) = self.dynamics.frame(tree_index(i, FINGER_JOINTS - 1));
        let tip = self.kin.fingers[i].tip();
        let p = o + r * tip.translation.vector;
        let mut j = SMatrix::<f64, 6, 10>::zeros();
        for c in 0..10 {
            let joint = if c < ARM_JOINTS {
                c
            } else {
                tree_index(i, c - ARM_JOINTS)
            };
            let (s, oj) = self.dynamics.axis(joint);
            j.fixed_view_mut::<3, 1>(0, c)
                .copy_from(&s.cross(&(p - oj)));
            j.fixed_view_mut::<3, 1>(3, c).copy_from(&s);
        }
        (p, j)
    }

    /// The half of the next step that depends on the state alone (the servo's gravity
    /// feed-forward when it is due, the body poses, `M` plus the implicit terms factorized,
    /// the bias): [`Plant::step`] does it itself when it was not done. A lockstep master
    /// calls it while the controllers compute the inputs of the step; the result is the
    /// same, bit for bit.
    pub fn prepare_step(&mut self) -> Result<(), PlantError> {
        if self.prepared {
            return Ok(());
        }
        if self.steps.is_multiple_of(self.servo_every) && self.servo.config.gravity_feedforward {
            self.dynamics.bias(
                &self.joints.q,
                &self.zeros,
                &self.gravity_base,
                &mut self.gravity_torque,
            );
        }
        self.joints
            .prepare(&mut self.dynamics, &self.gravity_base, self.dt)?;
        self.prepared = true;
        Ok(())
    }

    /// Fingertip `i` in the base frame (valid after [`Plant::prepare_step`] at this state):
    /// its position `P_f` (2.109), linear velocity `v_Pf` (2.114) and angular velocity
    /// `w_pf` (2.116), from the distal body's pose and the spatial velocity the RNEA of
    /// the bias computed (`v = v_O + w x p`: `J qd` without forming `J`).
    fn tip_motion(&self, i: usize) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let distal = tree_index(i, FINGER_JOINTS - 1);
        let (r, o) = self.dynamics.frame(distal);
        let p = o + r * self.kin.fingers[i].tip().translation.vector;
        let (w, v0) = self.dynamics.velocity(distal);
        (p, v0 + w.cross(&p), w)
    }

    /// Advances one integration step under `inputs`.
    pub fn step(&mut self, inputs: &PlantInputs) -> Result<(), PlantError> {
        let dt = self.dt;
        self.prepare_step()?;
        // 1. arm servo at its rate
        if self.steps.is_multiple_of(self.servo_every) {
            let mut g = [0.0; 6];
            g.copy_from_slice(&self.gravity_torque.as_slice()[..6]);
            let mut qd = [0.0; 6];
            qd.copy_from_slice(&self.joints.qd.as_slice()[..6]);
            self.servo
                .update(&inputs.arm_qd_ref, &qd, &g, dt * self.servo_every as f64);
        }
        self.tau.fill(0.0);
        self.tau.as_mut_slice()[..6].copy_from_slice(&self.servo.torque);
        // 2. tendons
        self.drive_lanes.joint_torques(
            &mut self.drives,
            &self.joints.q.as_slice()[6..],
            &mut self.tau.as_mut_slice()[6..],
        );
        // 3.-4. fingertips, from the tree's poses and body velocities at this state (those
        // of `prepare_step`)
        let rb: Matrix3<f64> = *self.base.rotation.to_rotation_matrix().matrix();
        for i in 0..4 {
            let (pb, vb, wb) = self.tip_motion(i);
            let p = self.base * nalgebra::Point3::from(pb);
            self.tip_positions[i] = p.coords;
            let tip = TipState {
                p: p.coords,
                v: rb * vb,
                w: rb * wb,
            };
            let f = self.tips[i].update(&self.tip_params, inputs.open[i], &mut self.object, &tip);
            if self.tips[i].engaged {
                // (2.117) m_c = J_L^T F: column j of J_L is s_j x (p - o_j), so
                // m_j = s_j . ((p - o_j) x F) = s_j . (p x F) + (o_j x s_j) . F
                let fb = rb.transpose() * f;
                let n = pb.cross(&fb);
                let joints = ARM.chain(finger_joints(i));
                for c in joints {
                    let (s, o) = self.dynamics.axis(c);
                    self.tau[c] += s.dot(&n) + o.cross(&s).dot(&fb);
                }
            }
        }
        // 5. the object on table and support
        self.ground_touching = self.ground.apply_contacts(&mut self.object);
        // 6. motors, against the tendon forces of the current state
        self.drive_lanes.step_motors(
            &mut self.drives,
            &inputs.motor_cmd,
            &self.joints.q.as_slice()[6..],
            dt,
        );
        // 7. tree and object
        self.joints
            .integrate(&self.dynamics, self.tau.as_slice(), dt);
        self.prepared = false;
        self.object.integrate(&self.gravity, dt);
        self.steps += 1;
        Ok(())
    }

    /// Steps until the simulated time reaches `t` (s, rounded to a whole step), then samples
    /// the sensors. A `t` in the past does nothing but the sampling.
    pub fn advance_to(&mut self, t: f64, inputs: &PlantInputs) -> Result<(), PlantError> {
        let target = (t / self.dt).round().max(0.0) as u64;
        while self.steps < target {
            self.step(inputs)?;
        }
        self.sample_sensors();
        Ok(())
    }

    /// One sensor tick (`sim.rate_hz / sim.tick_hz` steps), then samples the sensors.
    pub fn tick(&mut self, inputs: &PlantInputs) -> Result<(), PlantError> {
        for _ in 0..self.steps_per_tick {
            self.step(inputs)?;
        }
        self.sample_sensors();
        Ok(())
    }

    /// Takes a new noisy, quantized sample of every finger sensor (the readers return it).
    pub fn sample_sensors(&mut self) {
        let c = &self.sensor_cfg;
        for i in 0..4 {
            let s = &mut self.sensors[i];
            for j in 0..4 {
                s.joint_angles[j] = measure(
                    &mut self.rng,
                    self.joints.q.as_slice()[tree_index(i, j)],
                    c.joint_angle_noise,
                    c.joint_angle_quantum,
                );
            }
            for j in 0..5 {
                s.motor_angles[j] = measure(
                    &mut self.rng,
                    self.drives[i].alpha[j],
                    0.0,
                    c.motor_angle_quantum,
                );
                s.motor_velocities[j] = measure(
                    &mut self.rng,
                    self.drives[i].alpha_d[j],
                    c.motor_velocity_noise,
                    0.0,
                );
            }
        }
    }

    /// Arm joint angles and velocities (encoders), rad, rad/s.
    pub fn arm_state(&self) -> ([f64; 6], [f64; 6]) {
        let mut q = [0.0; 6];
        let mut qd = [0.0; 6];
        q.copy_from_slice(&self.joints.q.as_slice()[..6]);
        qd.copy_from_slice(&self.joints.qd.as_slice()[..6]);
        (q, qd)
    }

    /// The last sensor sample of finger `i`.
    pub fn finger_sensors(&self, i: usize) -> FingerSensors {
        self.sensors[i]
    }

    /// True finger joint angles and velocities of finger `i`, rad, rad/s.
    pub fn finger_state(&self, i: usize) -> ([f64; 4], [f64; 4]) {
        let mut q = [0.0; 4];
        let mut qd = [0.0; 4];
        q.copy_from_slice(&self.joints.q.as_slice()[finger_joints(i)]);
        qd.copy_from_slice(&self.joints.qd.as_slice()[finger_joints(i)]);
        (q, qd)
    }

    /// Tendon tensions of finger `i` at the last step, N.
    pub fn tendon_tensions(&self, i: usize) -> [f64; 6] {
        self.drives[i].tension.into()
    }

    /// The drive (motors and tendons) of finger `i`.
    pub fn drive(&self, i: usize) -> &FingerDrive {
        &self.drives[i]
    }

    /// Arm servo torques being applied, N m, and how many servo cycles saturated.
    pub fn servo_torques(&self) -> ([f64; 6], u64) {
        (self.servo.torque, self.servo.saturations)
    }

    /// The object.
    pub fn object(&self) -> &RigidObject {
        &self.object
    }

    /// The object, to place it (tests, scenarios).
    pub fn object_mut(&mut self) -> &mut RigidObject {
        &mut self.object
    }

    /// The table and the support block the object rests on.
    pub fn ground(&self) -> &Ground {
        &self.ground
    }

    /// Whether the object touched the table or the support in the last step.
    pub fn object_on_ground(&self) -> bool {
        self.ground_touching > 0
    }

    /// Fingertip contact-point positions of the last step, world, m.
    pub fn tip_positions(&self) -> [[f64; 3]; 4] {
        self.tip_positions.map(Into::into)
    }

    /// Fingertip contact-point position of finger `i` at the current state, world, m.
    pub fn tip_position(&self, i: usize) -> [f64; 3] {
        let (palm, ja, flange) = self.arm_kinematics();
        self.tip_jacobian(i, &palm, &ja, &flange).0.into()
    }

    /// The joint-space state (all 22 joints).
    pub fn joints(&self) -> &JointSpace {
        &self.joints
    }

    /// Mutable joint-space state, to set up test states.
    pub fn joints_mut(&mut self) -> &mut JointSpace {
        // the state may change: what `prepare_step` computed from it is stale
        self.prepared = false;
        &mut self.joints
    }

    /// Ground truth of the world.
    pub fn truth(&self) -> Truth {
        let o = &self.object;
        let q = o.rot.quaternion();
        Truth {
            time: self.time(),
            object_position: o.x.into(),
            object_orientation: [q.i, q.j, q.k, q.w],
            object_velocity: o.v.into(),
            object_angular_velocity: o.omega().into(),
            contacts: self.contacts(),
        }
    }

    /// Ground truth of the fingertip contacts (the `contacts` of [`Plant::truth`], without
    /// the object's state: cheap enough for every step).
    pub fn contacts(&self) -> [ContactTruth; 4] {
        std::array::from_fn(|i| {
            let c = &self.tips[i];
            ContactTruth {
                active: c.engaged,
                force: (-c.force).into(),
                margin: c.margin,
                slips: c.slips,
            }
        })
    }

    /// Mechanical energy, J: tree kinetic and potential energy, motor kinetic energy, tendon
    /// and stop elastic energy, object kinetic and potential energy and the elastic energy
    /// of its contacts with the table and the support (fingertip contact springs are not
    /// included). Allocates (diagnostics and tests only).
    pub fn energy(&mut self) -> f64 {
        let mut e = self.joints.kinetic_energy(&mut self.dynamics)
            + self
                .dynamics
                .potential_energy(&self.joints.q, &self.gravity_base);
        for (i, d) in self.drives.iter().enumerate() {
            let q = Vector4::from_column_slice(&self.joints.q.as_slice()[finger_joints(i)]);
            e += d.kinetic_energy() + d.elastic_energy(&q);
        }
        for (j, p) in self.joints.joints.iter().enumerate() {
            e += p.stop_energy(self.joints.q[j]);
        }
        e += self.object.kinetic_energy() - self.object.mass * self.gravity.dot(&self.object.x);
        e + self.ground.elastic_energy(&self.object)
    }
}
