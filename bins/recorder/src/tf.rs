//! The robot view's frame tree: one `foxglove.FrameTransform` per URDF joint (parent link ->
//! child link, frame ids = URDF link names), plus `world -> <root link>` (the scene's arm
//! base pose) and `world -> object` (the box, from `sim/truth`).
//!
//! A joint's transform is its URDF origin times the joint motion (rotation about the axis by
//! q for a revolute joint): the forward kinematics of handarm-model taken one joint at a
//! time, so that Foxglove can place every link of the attached URDF. Joint values come from
//! `arm/joint_state` (arm) and `hw/finger/<i>/sensors` (the fingers' joint angles as the
//! plant measures them), indexed as handarm-model's 22-DOF [`Tree`](handarm_model::Tree):
//! arm joints 0..6, then finger i at 6+4i..6+4i+4. The tests check the composed chain
//! against [`HandArm::palm_chain`] and the finger chains.

use std::path::Path;

use handarm_model::HandArm;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::RecorderError;

/// Joint values of the whole tree (arm 6, then 4 fingers x 4).
pub use handarm_dims::TREE_DOF as DOF;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Motion {
    Fixed,
    Revolute,
    Prismatic,
}

#[derive(Debug, Clone)]
struct TfJoint {
    parent: String,
    child: String,
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    motion: Motion,
    /// index into the joint vector (None: fixed)
    q_index: Option<usize>,
}

/// The frame tree of a URDF, ready to be evaluated at a joint vector.
#[derive(Debug, Clone)]
pub struct FrameTree {
    joints: Vec<TfJoint>,
    root: String,
    base: Isometry3<f64>,
}

/// The world frame id.
pub const WORLD: &str = "world";
/// The object's frame id.
pub const OBJECT: &str = "object";

impl FrameTree {
    /// The tree of `urdf`, whose moving joints must be the joints of `model` (same files),
    /// with the root link at `base` in the world.
    pub fn load(urdf: &Path, model: &HandArm, base: Isometry3<f64>) -> Result<Self, RecorderError> {
        let bad = |what: String| RecorderError::Urdf {
            file: urdf.to_owned(),
            what,
        };
        let robot = urdf_rs::read_file(urdf).map_err(|e| bad(e.to_string()))?;
        let names: Vec<&str> = model
            .dynamics
            .bodies()
            .iter()
            .map(|b| b.joint.as_str())
            .collect();
        if names.len() != DOF {
            return Err(bad(format!(
                "{} moving joints, expected {DOF}",
                names.len()
            )));
        }
        let mut joints = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let motion = match j.joint_type {
                urdf_rs::JointType::Fixed => Motion::Fixed,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Motion::Revolute,
                urdf_rs::JointType::Prismatic => Motion::Prismatic,
                ref other => {
                    return Err(bad(format!(
                        "joint {}: type {other:?} not supported",
                        j.name
                    )));
                }
            };
            let q_index = match motion {
                Motion::Fixed => None,
                _ => Some(names.iter().position(|n| *n == j.name).ok_or_else(|| {
                    bad(format!(
                        "joint {} is not a joint of the robot model",
                        j.name
                    ))
                })?),
            };
            let [x, y, z] = *j.origin.xyz;
            let [r, p, yw] = *j.origin.rpy;
            let axis = Vector3::from(*j.axis.xyz);
            let axis = Unit::try_new(axis, 1e-12)
                .ok_or_else(|| bad(format!("joint {}: zero axis", j.name)))?;
            joints.push(TfJoint {
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                // URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)
                origin: Isometry3::from_parts(
                    Translation3::new(x, y, z),
                    UnitQuaternion::from_euler_angles(r, p, yw),
                ),
                axis,
                motion,
                q_index,
            });
        }
        let root = robot
            .links
            .iter()
            .map(|l| l.name.clone())
            .find(|l| !joints.iter().any(|j| &j.child == l))
            .ok_or_else(|| bad("no root link".into()))?;
        Ok(Self { joints, root, base })
    }

    /// The root link of the URDF (child of `world`).
    pub fn root(&self) -> &str {
        &self.root
    }

    /// Number of transforms [`FrameTree::for_each`] hands out (joints + world -> root).
    pub fn len(&self) -> usize {
        self.joints.len() + 1
    }

    /// Always false: a tree has at least world -> root.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Calls `f(parent, child, parent_T_child)` for `world -> root` and every joint, at joint
    /// vector `q` (rad, m).
    pub fn for_each(&self, q: &[f64; DOF], mut f: impl FnMut(&str, &str, &Isometry3<f64>)) {
        f(WORLD, &self.root, &self.base);
        for j in &self.joints {
            let v = j.q_index.map_or(0.0, |i| q[i]);
            let motion = match j.motion {
                Motion::Fixed => Isometry3::identity(),
                Motion::Revolute => Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&j.axis, v),
                ),
                Motion::Prismatic => Isometry3::from_parts(
                    Translation3::from(j.axis.into_inner() * v),
                    UnitQuaternion::identity(),
                ),
            };
            f(&j.parent, &j.child, &(j.origin * motion));
        }
    }

    /// The pose of `link` in the world at `q` (composing the tree; for tests and tools).
    pub fn world_pose(&self, q: &[f64; DOF], link: &str) -> Option<Isometry3<f64>> {
        let mut local = std::collections::HashMap::new();
        self.for_each(q, |p, c, t| {
            local.insert(c.to_owned(), (p.to_owned(), *t));
        });
        let mut pose = Isometry3::identity();
        let mut cur = link.to_owned();
        while cur != WORLD {
            let (p, t) = local.get(&cur)?;
            pose = t * pose;
            cur = p.clone();
        }
        Some(pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handarm_dims::finger_joints;
    use handarm_model::{FINGER_NAMES, shipped_urdf};
    use nalgebra::{Vector4, Vector6};

    #[test]
    fn composed_frames_match_the_model_fk() {
        let model = HandArm::load_shipped().unwrap();
        let base = Isometry3::translation(0.1, -0.2, 0.05);
        let tree = FrameTree::load(&shipped_urdf(), &model, base).unwrap();
        assert_eq!(tree.root(), "base_link");
        let mut q = [0.0; DOF];
        for (i, v) in q.iter_mut().enumerate() {
            *v = 0.3 * ((i as f64) * 1.7).sin();
        }
        let qa = Vector6::from_column_slice(&q[..6]);
        let palm = base * model.palm_chain().fk(&qa);
        let got = tree.world_pose(&q, "palm").unwrap();
        assert!((got.translation.vector - palm.translation.vector).norm() < 1e-9);
        assert!(got.rotation.angle_to(&palm.rotation) < 1e-9);
        for (i, name) in FINGER_NAMES.iter().enumerate() {
            let qf = Vector4::from_column_slice(&q[finger_joints(i)]);
            let tip = palm * model.fingers[i].fk(&qf);
            let got = tree.world_pose(&q, &format!("{name}_tip")).unwrap();
            assert!(
                (got.translation.vector - tip.translation.vector).norm() < 1e-9,
                "{name}: {} vs {}",
                got.translation.vector,
                tip.translation.vector
            );
        }
        let mut n = 0;
        tree.for_each(&q, |_, _, _| n += 1);
        assert_eq!(n, tree.len());
    }
}
