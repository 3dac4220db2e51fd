//! The tree's mass properties against routes that never go through [`Tree`]: a hand-written
//! URDF with a link welded through fixed joints (offset and rotation), known in closed form,
//! and the shipped URDF walked joint by joint (each link's centre of mass and inertia placed
//! from the URDF joint origins directly), with gravity as the gradient of the potential energy
//! and the mass matrix from the kinetic energy `1/2 qd^T M qd = sum 1/2 (m v_c^2 + w^T I w)`.

use std::collections::HashMap;
use std::path::PathBuf;

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use proptest::prelude::*;

use super::runner;
use crate::{HandArm, Tree, shipped_urdf};

const G: f64 = 9.81;

/// A URDF written to a unique temporary folder, removed on drop.
struct TempUrdf {
    dir: PathBuf,
    path: PathBuf,
}

impl TempUrdf {
    fn new(name: &str, text: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("handarm-model-mass-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{name}.urdf"));
        std::fs::write(&path, text).unwrap();
        Self { dir, path }
    }
}

impl Drop for TempUrdf {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

// The two-link model: joint 1 turns link 1 about y; link 2 (m2, principal moments A, B, C at
// (0, b, 0) of its own frame) is welded to link 1 by a fixed joint at (a, 0, 0) turned by
// Rx(pi/2). In link 1's frame its centre of mass is Rx(pi/2) (0, b, 0) + (a, 0, 0) = (a, 0, b)
// and its moment about y is C, so with link 1 (m1, moment I1 about y at (l1, 0, 0)):
//   M       = I1 + m1 l1^2 + C + m2 (a^2 + b^2)
//   g(q)    = -G (m1 l1 cos q + m2 (a cos q + b sin q))     (gravity along -z)
const M1: f64 = 0.5;
const L1: f64 = 0.2;
const I1: f64 = 2e-3;
const M2: f64 = 0.4;
const A: f64 = 0.3;
const B: f64 = 0.1;
const C_MOMENT: f64 = 2.5e-3;

fn two_link_urdf(weld: &str) -> String {
    format!(
        r#"<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="{L1} 0 0" rpy="0 0 0"/>
      <mass value="{M1}"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="{I1}" iyz="0" izz="2.5e-3"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="1" effort="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 {B} 0" rpy="0 0 0"/>
      <mass value="{M2}"/>
      <inertia ixx="1.5e-3" ixy="0" ixz="0" iyy="2e-3" iyz="0" izz="{C_MOMENT}"/>
    </inertial>
  </link>
  {weld}
</robot>
"#
    )
}

const ONE_WELD: &str = r#"<joint name="weld" type="fixed">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.3 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>"#;

/// The same weld in two fixed joints through a massless frame link (as flange and palm).
const TWO_WELDS: &str = r#"<link name="mid"/>
  <joint name="weld_a" type="fixed">
    <parent link="link1"/>
    <child link="mid"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="weld_b" type="fixed">
    <parent link="mid"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>"#;

#[test]
fn a_link_welded_through_fixed_joints_keeps_its_offset_and_rotation() {
    for (name, weld) in [("one_weld", ONE_WELD), ("two_welds", TWO_WELDS)] {
        let urdf = TempUrdf::new(name, &two_link_urdf(weld));
        let tree = Tree::load(&urdf.path).unwrap();
        assert_eq!(tree.dof(), 1, "{name}");
        let body = &tree.bodies()[0];
        assert!((body.inertia.mass - (M1 + M2)).abs() < 1e-15, "{name}");
        let mut ws = tree.workspace();
        let mut tau = DVector::zeros(1);
        let mut m = DMatrix::zeros(1, 1);
        let m_expected = I1 + M1 * L1 * L1 + C_MOMENT + M2 * (A * A + B * B);
        for k in 0..13 {
            let q = -3.0 + 0.5 * k as f64;
            let qv = DVector::from_element(1, q);
            tree.gravity_torques(&qv, &Vector3::new(0.0, 0.0, -G), &mut ws, &mut tau);
            let g_expected = -G * (M1 * L1 * q.cos() + M2 * (A * q.cos() + B * q.sin()));
            assert!(
                (tau[0] - g_expected).abs() < 1e-13,
                "{name}, q = {q}: gravity torque {} vs {g_expected}",
                tau[0]
            );
            tree.mass_matrix(&qv, &mut ws, &mut m);
            assert!(
                (m[(0, 0)] - m_expected).abs() < 1e-15,
                "{name}, q = {q}: mass {} vs {m_expected}",
                m[(0, 0)]
            );
        }
    }
}

// ---- the independent route: the URDF walked joint by joint ----

/// Rotation of URDF roll-pitch-yaw: Rz(yaw) Ry(pitch) Rx(roll), written out.
fn rpy(r: [f64; 3]) -> Matrix3<f64> {
    let (sr, cr) = r[0].sin_cos();
    let (sp, cp) = r[1].sin_cos();
    let (sy, cy) = r[2].sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    rz * ry * rx
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
fn about(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let k = Matrix3::new(
        0.0, -axis.z, axis.y, axis.z, 0.0, -axis.x, -axis.y, axis.x, 0.0,
    );
    Matrix3::identity() + k * angle.sin() + k * k * (1.0 - angle.cos())
}

/// A link with mass, placed in the root frame, and the revolute joints that move it.
struct PlacedLink {
    mass: f64,
    /// centre of mass, root frame
    com: Vector3<f64>,
    /// inertia about the centre of mass, root-frame axes
    inertia: Matrix3<f64>,
    /// (joint index in q, its axis and a point on it, root frame), root to link
    joints: Vec<(usize, Vector3<f64>, Vector3<f64>)>,
}

/// Every massive link of `robot` at the posture given by `q_of` (joint name -> angle),
/// by walking from the root link down the URDF joints.
fn place(robot: &urdf_rs::Robot, q_of: &HashMap<String, (usize, f64)>) -> Vec<PlacedLink> {
    let child_of: HashMap<&str, &urdf_rs::Joint> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    let root = robot
        .links
        .iter()
        .find(|l| !child_of.contains_key(l.name.as_str()))
        .expect("a root link");
    // (rotation, origin, joints above) of every link frame, filled from the root down
    let mut frames: HashMap<&str, (Matrix3<f64>, Vector3<f64>, Vec<_>)> = HashMap::new();
    frames.insert(
        root.name.as_str(),
        (Matrix3::identity(), Vector3::zeros(), Vec::new()),
    );
    while frames.len() < robot.links.len() {
        for j in &robot.joints {
            if frames.contains_key(j.child.link.as_str()) {
                continue;
            }
            let Some((pr, po, above)) = frames.get(j.parent.link.as_str()).cloned() else {
                continue;
            };
            let r = pr * rpy(j.origin.rpy.0);
            let o = po + pr * Vector3::from(j.origin.xyz.0);
            let mut joints = above;
            let r = if j.joint_type == urdf_rs::JointType::Revolute {
                let axis = Vector3::from(j.axis.xyz.0).normalize();
                let (index, q) = q_of[&j.name];
                joints.push((index, r * axis, o));
                r * about(&axis, q)
            } else {
                r
            };
            frames.insert(j.child.link.as_str(), (r, o, joints));
        }
    }
    robot
        .links
        .iter()
        .filter(|l| l.inertial.mass.value > 0.0)
        .map(|l| {
            let (r, o, joints) = &frames[l.name.as_str()];
            let i = &l.inertial.inertia;
            let local = Matrix3::new(
                i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
            );
            let ri = r * rpy(l.inertial.origin.rpy.0);
            PlacedLink {
                mass: l.inertial.mass.value,
                com: o + r * Vector3::from(l.inertial.origin.xyz.0),
                inertia: ri * local * ri.transpose(),
                joints: joints.clone(),
            }
        })
        .collect()
}

/// Gravity torques as the analytic gradient of V = -sum m gravity . c:
/// dV/dq_j = -sum over the links j moves of m gravity . (s_j x (c - o_j)).
fn gravity_from_potential(links: &[PlacedLink], n: usize, gravity: &Vector3<f64>) -> DVector<f64> {
    let mut g = DVector::zeros(n);
    for l in links {
        for (j, s, o) in &l.joints {
            g[*j] -= l.mass * gravity.dot(&s.cross(&(l.com - o)));
        }
    }
    g
}

fn potential(links: &[PlacedLink], gravity: &Vector3<f64>) -> f64 {
    -links
        .iter()
        .map(|l| l.mass * gravity.dot(&l.com))
        .sum::<f64>()
}

/// sum 1/2 (m v_c^2 + w^T I w), with v_c = sum s_j x (c - o_j) qd_j and w = sum s_j qd_j.
fn kinetic_energy(links: &[PlacedLink], qd: &DVector<f64>) -> f64 {
    links
        .iter()
        .map(|l| {
            let (mut v, mut w) = (Vector3::zeros(), Vector3::zeros());
            for (j, s, o) in &l.joints {
                v += s.cross(&(l.com - o)) * qd[*j];
                w += s * qd[*j];
            }
            0.5 * (l.mass * v.norm_squared() + w.dot(&(l.inertia * w)))
        })
        .sum()
}

/// M from the kinetic energy alone: M_ii = 2 T(e_i), M_ij = T(e_i + e_j) - T(e_i) - T(e_j).
fn mass_from_kinetic_energy(links: &[PlacedLink], n: usize) -> DMatrix<f64> {
    let e = |idx: &[usize]| {
        let mut qd = DVector::zeros(n);
        idx.iter().for_each(|&i| qd[i] = 1.0);
        kinetic_energy(links, &qd)
    };
    let diag: Vec<f64> = (0..n).map(|i| e(&[i])).collect();
    DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            2.0 * diag[i]
        } else {
            e(&[i, j]) - diag[i] - diag[j]
        }
    })
}

#[test]
fn gravity_and_mass_matrix_match_the_urdf_walked_joint_by_joint() {
    let robot = urdf_rs::read_file(shipped_urdf()).unwrap();
    let model = HandArm::load_shipped().unwrap();
    let generic = Tree::load(&shipped_urdf()).unwrap();
    let gravity = Vector3::new(0.0, 0.0, -G);
    // joint name -> (lower, upper, index of its draw)
    let limits: HashMap<String, (f64, f64, usize)> = model
        .dynamics
        .bodies()
        .iter()
        .enumerate()
        .map(|(k, b)| (b.joint.clone(), (b.limit.lower, b.limit.upper, k)))
        .collect();
    let unit = prop::collection::vec(0.0f64..1.0, 22);
    let qd_strategy = prop::collection::vec(-2.0f64..2.0, 22);
    runner(24)
        .run(&(unit, qd_strategy), |(u, qd)| {
            for tree in [&model.dynamics, &generic] {
                let n = tree.dof();
                // a posture within the joint limits, by joint name
                let mut q = DVector::zeros(n);
                let mut q_of = HashMap::new();
                for (i, b) in tree.bodies().iter().enumerate() {
                    let (lo, hi, k) = limits[&b.joint];
                    q[i] = lo + (hi - lo) * u[k];
                    q_of.insert(b.joint.clone(), (i, q[i]));
                }
                let links = place(&robot, &q_of);
                let mut ws = tree.workspace();

                let mut tau = DVector::zeros(n);
                tree.gravity_torques(&q, &gravity, &mut ws, &mut tau);
                let expected = gravity_from_potential(&links, n, &gravity);
                let err = (&tau - &expected).amax();
                prop_assert!(
                    err < 1e-9,
                    "gravity differs by {err} N m: {tau} vs {expected}"
                );
                // the analytic gradient itself against central differences of V
                let h = 1e-6;
                for j in 0..n {
                    let mut shifted = q_of.clone();
                    shifted.get_mut(&tree.bodies()[j].joint).unwrap().1 += h;
                    let vp = potential(&place(&robot, &shifted), &gravity);
                    shifted.get_mut(&tree.bodies()[j].joint).unwrap().1 -= 2.0 * h;
                    let vm = potential(&place(&robot, &shifted), &gravity);
                    let d = (vp - vm) / (2.0 * h);
                    prop_assert!(
                        (d - expected[j]).abs() < 1e-7,
                        "joint {j}: {d} vs {}",
                        expected[j]
                    );
                }

                let mut m = DMatrix::zeros(n, n);
                tree.mass_matrix(&q, &mut ws, &mut m);
                let expected = mass_from_kinetic_energy(&links, n);
                let err = (&m - &expected).amax();
                prop_assert!(err < 1e-9, "mass matrix differs by {err} kg m^2");
                let qd = DVector::from_column_slice(&qd);
                let t_tree = 0.5 * qd.dot(&(&m * &qd));
                let t_walk = kinetic_energy(&links, &qd);
                prop_assert!((t_tree - t_walk).abs() < 1e-9, "{t_tree} vs {t_walk} J");
            }
            Ok(())
        })
        .unwrap();
}
