//! Scene files: the initial state of the world and every physical constant that is not part
//! of the robot description (`robots/`).
//!
//! A scene is TOML with `deny_unknown_fields` everywhere. [`Scene::from_toml_str`] parses
//! and then [`Scene::validate`]s, so a bad value is refused with the file, the dotted name of
//! its field (`object.mass`, `object.size[1]`, ...), the value and the allowed range. Units
//! are SI, angles in radians, frames as named in each field; "world" is the inertial frame
//! <0> of the thesis, z up.
//!
//! Modules, one concern each: this one holds the schema ([`Scene`] and its sections, with
//! their defaults) and the loading; `bounds` the plausible range of every physical field
//! ([`SCENE_BOUNDS`]) and the range checks of [`Scene::validate`]; `stability` the explicit
//! spring-dampers (contacts, joint stops) against the integration step ([`MAX_OMEGA_DT`],
//! [`MAX_DAMPING_DT`], [`Scene::validate_with_robot`]). The ranges are properties of one
//! field each; the step checks combine several fields, the step and, with the robot, the
//! initial posture, so each lives apart from the schema it reads.

use std::path::Path;

use nalgebra::Vector3;
use serde::Deserialize;

use crate::PlantError;
use crate::object::Shape;

mod bounds;
mod stability;

use bounds::Checker;
pub use bounds::{Bound, SCENE_BOUNDS};
pub use stability::{MAX_DAMPING_DT, MAX_OMEGA_DT, RobotStepLoads, StepLoad};

/// One scene: world, initial robot state, object, contact and sensor parameters.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// integration and clock settings
    pub sim: SimConfig,
    /// arm placement, initial state, servo and joint friction
    pub arm: ArmConfig,
    /// hand initial state and joint friction
    pub hand: HandConfig,
    /// the manipulated object
    pub object: ObjectConfig,
    /// the table top
    pub table: TableConfig,
    /// the block the object is to be placed on
    pub support: SupportConfig,
    /// contact model constants
    #[serde(default)]
    pub contact: ContactConfig,
    /// sensor quantization and noise
    #[serde(default)]
    pub sensors: SensorConfig,
}

/// Integration and clock settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// integration rate, Hz (10 kHz by default)
    #[serde(default = "default_rate")]
    pub rate_hz: u32,
    /// sensor tick rate, Hz (the lockstep clock); `rate_hz` must be a multiple of it
    #[serde(default = "default_tick")]
    pub tick_hz: u32,
    /// gravity, m/s^2, world frame
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// seed of the sensor-noise generator
    #[serde(default)]
    pub seed: u64,
}

/// Arm placement, initial state, servo and joint friction.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// position of the arm base frame in world, m
    pub base_position: [f64; 3],
    /// orientation of the arm base frame in world, roll-pitch-yaw (x, then y, then z; fixed axes), rad
    #[serde(default)]
    pub base_rpy: [f64; 3],
    /// initial joint angles, rad
    pub q0: [f64; 6],
    /// the PUMA's joint velocity servo
    pub servo: ServoConfig,
    /// joint friction
    #[serde(default)]
    pub friction: FrictionConfig,
    /// joint limit stops
    #[serde(default = "default_arm_stops")]
    pub stops: StopConfig,
}

/// The PUMA's own joint velocity servo: PI with gravity feed-forward, torque limited.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    /// proportional gain on the velocity error, N m s/rad
    pub kp: [f64; 6],
    /// integral gain on the velocity error, N m/rad
    pub ki: [f64; 6],
    /// torque limits (symmetric), N m
    pub torque_limit: [f64; 6],
    /// servo rate, Hz (the integration rate must be a multiple of it)
    #[serde(default = "default_servo_rate")]
    pub rate_hz: u32,
    /// use gravity feed-forward
    #[serde(default = "default_true")]
    pub gravity_feedforward: bool,
}

/// Joint friction: viscous plus regularized Coulomb, tau = -b qd - c s(qd / v), with the
/// smooth sign s(x) = x / sqrt(1 + x^2).
/// The lists have one entry per joint (6 for the arm, 4 for a finger); omitted means zero.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionConfig {
    /// viscous coefficients, N m s/rad
    #[serde(default)]
    pub viscous: Vec<f64>,
    /// Coulomb levels, N m
    #[serde(default)]
    pub coulomb: Vec<f64>,
    /// regularization velocity of the Coulomb term, rad/s
    #[serde(default = "default_coulomb_velocity")]
    pub coulomb_velocity: f64,
}

impl Default for FrictionConfig {
    fn default() -> Self {
        Self {
            viscous: Vec::new(),
            coulomb: Vec::new(),
            coulomb_velocity: default_coulomb_velocity(),
        }
    }
}

impl FrictionConfig {
    /// Viscous coefficient of joint `i` (0 if the list is empty).
    pub fn viscous_at(&self, i: usize) -> f64 {
        self.viscous.get(i).copied().unwrap_or(0.0)
    }
    /// Coulomb level of joint `i` (0 if the list is empty).
    pub fn coulomb_at(&self, i: usize) -> f64 {
        self.coulomb.get(i).copied().unwrap_or(0.0)
    }
}

/// Joint limit stops: a one-sided spring-damper beyond each limit of the robot description.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopConfig {
    /// stiffness, N m/rad
    pub stiffness: f64,
    /// damping, N m s/rad (acts only while beyond the limit)
    pub damping: f64,
}

/// Hand initial state and joint friction.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandConfig {
    /// initial finger joint angles, rad, finger i = 0 thumb; motors start at B alpha = A q
    pub q0: [[f64; 4]; 4],
    /// finger joint friction (the same for the 4 fingers)
    #[serde(default)]
    pub friction: FrictionConfig,
    /// joint limit stops of the finger joints
    #[serde(default = "default_finger_stops")]
    pub stops: StopConfig,
}

/// Which shape the object has (`object.shape`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    /// a box of edge lengths `object.size`
    #[default]
    Box,
    /// a solid cylinder of `object.radius` and `object.height`, its axis along body z
    Cylinder,
    /// a ball of `object.radius`
    Sphere,
}

impl ShapeKind {
    /// The name as a scene file writes it.
    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Box => "box",
            ShapeKind::Cylinder => "cylinder",
            ShapeKind::Sphere => "sphere",
        }
    }
}

/// The manipulated rigid object: a box (`size`), a cylinder (`radius`, `height`) or a
/// sphere (`radius`); a field of another shape is refused.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectConfig {
    /// the shape, `"box"` (default), `"cylinder"` or `"sphere"`
    #[serde(default)]
    pub shape: ShapeKind,
    /// a box's edge lengths along the body axes, m
    pub size: Option<[f64; 3]>,
    /// a cylinder's or a sphere's radius, m
    pub radius: Option<f64>,
    /// a cylinder's height along its axis (body z), m
    pub height: Option<f64>,
    /// mass, kg (give exactly one of `mass` and `density`)
    pub mass: Option<f64>,
    /// density, kg/m^3 (give exactly one of `mass` and `density`)
    pub density: Option<f64>,
    /// principal inertia about the center of mass, body axes, kg m^2; default: the shape
    /// filled uniformly
    pub inertia: Option<[f64; 3]>,
    /// friction coefficient against table, support and fingertips
    pub mu: f64,
    /// initial position of the center of mass, world, m
    pub position: [f64; 3],
    /// initial orientation, roll-pitch-yaw, rad
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// The table top: the plane z = height in world.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableConfig {
    /// height of the table top, world z, m
    pub height: f64,
}

/// The support block: a solid box lying on the table (its faces and top edges are contact
/// surfaces).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportConfig {
    /// position of the block center, world, m
    pub position: [f64; 3],
    /// rotation about world z, rad
    #[serde(default)]
    pub yaw: f64,
    /// edge lengths, m
    pub size: [f64; 3],
}

/// Contact model constants.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// normal stiffness of one object contact point (a box corner, ...) against table or
    /// support, N/m
    #[serde(default = "default_ground_k")]
    pub ground_stiffness: f64,
    /// normal damping of one contact point, N s/m
    #[serde(default = "default_ground_b")]
    pub ground_damping: f64,
    /// regularization velocity of the contact points' Coulomb friction, m/s
    #[serde(default = "default_slip_velocity")]
    pub slip_velocity: f64,
    /// fingertip spring constant k of (2.108), N/m
    #[serde(default = "default_tip_k")]
    pub fingertip_stiffness: f64,
    /// fingertip damper constant b of (2.108), N s/m
    #[serde(default = "default_tip_b")]
    pub fingertip_damping: f64,
    /// a fingertip engages when closer than this to the object surface, m
    #[serde(default = "default_capture")]
    pub capture_distance: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            ground_stiffness: default_ground_k(),
            ground_damping: default_ground_b(),
            slip_velocity: default_slip_velocity(),
            fingertip_stiffness: default_tip_k(),
            fingertip_damping: default_tip_b(),
            capture_distance: default_capture(),
        }
    }
}

/// Sensor quantization and noise (Gaussian, seeded by `sim.seed`). Zero disables.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// finger joint angle (Hall sensor) quantum, rad
    #[serde(default)]
    pub joint_angle_quantum: f64,
    /// finger joint angle noise standard deviation, rad
    #[serde(default)]
    pub joint_angle_noise: f64,
    /// motor angle quantum, rad
    #[serde(default)]
    pub motor_angle_quantum: f64,
    /// motor velocity noise standard deviation, rad/s
    #[serde(default)]
    pub motor_velocity_noise: f64,
}

fn default_rate() -> u32 {
    10_000
}
fn default_tick() -> u32 {
    1_000
}
fn default_servo_rate() -> u32 {
    1_000
}
fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
fn default_true() -> bool {
    true
}
fn default_coulomb_velocity() -> f64 {
    0.01
}
fn default_arm_stops() -> StopConfig {
    StopConfig {
        stiffness: 2000.0,
        damping: 20.0,
    }
}
fn default_finger_stops() -> StopConfig {
    StopConfig {
        stiffness: 5.0,
        damping: 0.01,
    }
}
fn default_ground_k() -> f64 {
    1.0e5
}
fn default_ground_b() -> f64 {
    200.0
}
fn default_slip_velocity() -> f64 {
    1.0e-3
}
fn default_tip_k() -> f64 {
    2000.0
}
fn default_tip_b() -> f64 {
    2.0
}
fn default_capture() -> f64 {
    1.0e-3
}

impl Scene {
    /// Parses and validates a scene; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scene, PlantError> {
        let scene: Scene = toml::from_str(text).map_err(|e| PlantError::SceneParse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        scene.validate(origin)?;
        Ok(scene)
    }

    /// Reads, parses and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, PlantError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlantError::SceneRead {
            path: path.to_owned(),
            source,
        })?;
        Scene::from_toml_str(&text, &path.display().to_string())
    }

    /// Every field within its [`SCENE_BOUNDS`] entry, then the contacts of the object with
    /// the table, the support and the fingertips against the step (see
    /// [`Scene::ground_step_load`], [`Scene::fingertip_step_load`]); the error names the
    /// first bad field, its value and the allowed range. The checks that need the robot
    /// description are [`Scene::validate_with_robot`].
    pub fn validate(&self, origin: &str) -> Result<(), PlantError> {
        self.validate_with(&Checker::new(origin))
    }

    /// Object mass, kg (from `mass` or `density` times volume).
    pub fn object_mass(&self) -> f64 {
        let o = &self.object;
        o.mass.unwrap_or_else(|| {
            let d = o.density.unwrap_or(0.0);
            match (o.shape, o.size) {
                (ShapeKind::Box, Some(size)) => d * size[0] * size[1] * size[2],
                _ => d * self.object_shape().volume(),
            }
        })
    }

    /// Object principal inertia about the center of mass, body axes, kg m^2 (`inertia`, or
    /// the shape filled uniformly).
    pub fn object_inertia(&self) -> [f64; 3] {
        let o = &self.object;
        o.inertia
            .unwrap_or_else(|| self.object_shape().inertia(self.object_mass()).into())
    }

    /// The object's shape (of a validated scene: a missing dimension reads as zero).
    pub fn object_shape(&self) -> Shape {
        let o = &self.object;
        match o.shape {
            ShapeKind::Box => Shape::Box {
                half: Vector3::from(o.size.unwrap_or([0.0; 3])) * 0.5,
            },
            ShapeKind::Cylinder => Shape::Cylinder {
                radius: o.radius.unwrap_or(0.0),
                half_height: 0.5 * o.height.unwrap_or(0.0),
            },
            ShapeKind::Sphere => Shape::Sphere {
                radius: o.radius.unwrap_or(0.0),
            },
        }
    }

    /// Integration step, s.
    pub fn dt(&self) -> f64 {
        1.0 / f64::from(self.sim.rate_hz)
    }

    /// Integration steps per sensor tick.
    pub fn steps_per_tick(&self) -> u32 {
        self.sim.rate_hz / self.sim.tick_hz
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenes_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
    }

    pub(super) fn thesis_text() -> String {
        std::fs::read_to_string(scenes_dir().join("thesis.toml")).expect("scenes/thesis.toml")
    }

    #[test]
    fn every_scene_file_parses() {
        let mut n = 0;
        for entry in std::fs::read_dir(scenes_dir()).expect("scenes/ exists") {
            let path = entry.expect("dir entry").path();
            if path.extension().is_some_and(|e| e == "toml") {
                Scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                n += 1;
            }
        }
        assert!(n >= 1, "no scene files found");
    }

    /// The `mass = <value>` of the thesis scene's object, whatever the value.
    pub(super) fn mass_line() -> String {
        let text = thesis_text();
        let line = text
            .lines()
            .find(|l| l.starts_with("mass = "))
            .expect("thesis.toml has an object mass");
        line.split('#').next().unwrap().trim_end().to_owned()
    }

    #[test]
    fn unknown_fields_are_refused() {
        let text = thesis_text().replacen("mu = 0.6", "mu = 0.6\nmuu = 0.2", 1);
        match Scene::from_toml_str(&text, "t") {
            Err(PlantError::SceneParse { message, .. }) => {
                assert!(message.contains("muu"), "{message}")
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn density_gives_mass_and_box_inertia() {
        let text = thesis_text().replacen(&mass_line(), "density = 1000.0", 1);
        let s = Scene::from_toml_str(&text, "t").expect("valid");
        let m = s.object_mass();
        let [a, b, c] = s.object.size.expect("a box");
        assert!((m - 1000.0 * a * b * c).abs() < 1e-12);
        if s.object.inertia.is_none() {
            let i = s.object_inertia();
            assert!((i[2] - m * (a * a + b * b) / 12.0).abs() < 1e-15);
        }
    }
}
