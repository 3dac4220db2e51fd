//! Loading and validating the robot description: a URDF (arm, hand, inertias, limits) and a
//! TOML beside it (chain end links, tendon matrices of (4.61)-(4.62), stiffness, pretension,
//! motor model). Swapping the robot means swapping these files.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::bounds::{ANGLE, JOINT_OFFSET, LINK_COM, LINK_MASS, LINK_RADIUS_M, num};
use crate::chain::{Chain, JointLimit};
use crate::error::ModelError;
use crate::tendons::{FINGER_JOINTS, FingerTendons, MOTORS, MotorModel, TENDONS};
use crate::tree::{Body, RigidInertia, Tree};

/// Finger names in order (i = 0 thumb, 1 index, 2 middle, 3 ring): the thesis's fingers 1-4.
pub const FINGER_NAMES: [&str; 4] = ["thumb", "index", "middle", "ring"];

/// The PUMA 260 + DIST-Hand.
#[derive(Debug, Clone, PartialEq)]
pub struct HandArm {
    /// arm base (frame 0) -> flange
    pub arm: Chain<6>,
    /// flange -> palm frame p: the tool offset of (4.55)
    pub tool: Isometry3<f64>,
    /// palm frame -> fingertip contact-point frame of finger i (0 thumb, 1 index, 2 middle,
    /// 3 ring)
    pub fingers: [Chain<4>; 4],
    /// fingertip sphere radius, m (the contact-point frame is at the sphere centre)
    pub fingertip_radius: f64,
    /// tendon routing of each finger
    pub tendons: [FingerTendons; 4],
    /// the finger motors (all 20 alike)
    pub motor: MotorModel,
    /// the whole 22-DOF tree: arm joints 0..6, then finger i at 6+4i..6+4i+4
    pub dynamics: Tree,
    /// finger names from the TOML, in finger order
    pub finger_names: [String; 4],
}

/// The shipped URDF.
pub fn shipped_urdf() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/handarm.urdf")
}

/// The shipped tendon/motor TOML.
pub fn shipped_toml() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/handarm.toml")
}

impl HandArm {
    /// Loads and validates a URDF and its tendon/motor TOML.
    pub fn load(urdf: &Path, tendons_toml: &Path) -> Result<HandArm, ModelError> {
        let urdf_text = std::fs::read_to_string(urdf).map_err(|source| ModelError::Io {
            file: urdf.to_owned(),
            source,
        })?;
        let toml_text = std::fs::read_to_string(tendons_toml).map_err(|source| ModelError::Io {
            file: tendons_toml.to_owned(),
            source,
        })?;
        let robot =
            urdf_rs::read_from_string(&urdf_text).map_err(|source| ModelError::UrdfParse {
                file: urdf.to_owned(),
                source,
            })?;
        let desc: TomlFile =
            toml::from_str(&toml_text).map_err(|source| ModelError::TomlParse {
                file: tendons_toml.to_owned(),
                source,
            })?;
        build(
            &robot,
            &urdf.display().to_string(),
            &desc,
            &tendons_toml.display().to_string(),
        )
    }

    /// Loads the files shipped in `robots/`.
    pub fn load_shipped() -> Result<HandArm, ModelError> {
        Self::load(&shipped_urdf(), &shipped_toml())
    }

    /// The arm chain extended by the tool offset: base -> palm frame p (4.55).
    pub fn palm_chain(&self) -> Chain<6> {
        self.arm.with_tip(&self.tool)
    }

    /// Index of the finger called `name` (TOML names), if any.
    pub fn finger_index(&self, name: &str) -> Option<usize> {
        self.finger_names.iter().position(|n| n == name)
    }
}

/// The TOML schema.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlFile {
    chains: ChainsToml,
    motor: MotorModel,
    finger: Vec<FingerToml>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChainsToml {
    arm_base: String,
    flange: String,
    palm: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FingerToml {
    name: String,
    tip: String,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    stiffness: Vec<f64>,
    pretension: Vec<f64>,
}

/// The URDF as a graph: for each link its parent joint.
struct Graph<'a> {
    robot: &'a urdf_rs::Robot,
    file: &'a str,
    links: HashMap<&'a str, usize>,
    parent_joint: HashMap<&'a str, usize>,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

impl<'a> Graph<'a> {
    fn new(robot: &'a urdf_rs::Robot, file: &'a str) -> Result<Self, ModelError> {
        let mut links = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if links.insert(l.name.as_str(), i).is_some() {
                return Err(ModelError::BadValue {
                    file: file.to_owned(),
                    element: format!("link `{}`", l.name),
                    reason: "defined twice".into(),
                });
            }
            validate_inertial(file, l)?;
        }
        let mut parent_joint = HashMap::new();
        for (i, j) in robot.joints.iter().enumerate() {
            for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !links.contains_key(link.as_str()) {
                    return Err(ModelError::MissingLink {
                        file: file.to_owned(),
                        element: format!("joint `{}` {role}", j.name),
                        link: link.clone(),
                    });
                }
            }
            validate_origin(file, &format!("joint `{}`", j.name), "origin", &j.origin)?;
            match j.joint_type {
                urdf_rs::JointType::Revolute => {
                    let lim = limit_of(j);
                    lim.validate(file, &j.name)?;
                    let axis = Vector3::from(j.axis.xyz.0);
                    if !axis.iter().all(|v| v.is_finite()) {
                        return Err(ModelError::BadValue {
                            file: file.to_owned(),
                            element: format!("joint `{}` axis", j.name),
                            reason: format!("axis = {:?}: must be finite", j.axis.xyz.0),
                        });
                    }
                    if axis.norm() < 1e-12 {
                        return Err(ModelError::BadValue {
                            file: file.to_owned(),
                            element: format!("joint `{}` axis", j.name),
                            reason: "zero axis".into(),
                        });
                    }
                }
                urdf_rs::JointType::Fixed => {}
                ref other => {
                    return Err(ModelError::UnsupportedJoint {
                        file: file.to_owned(),
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            }
            if parent_joint.insert(j.child.link.as_str(), i).is_some() {
                return Err(ModelError::BadValue {
                    file: file.to_owned(),
                    element: format!("link `{}`", j.child.link),
                    reason: "child of two joints (not a tree)".into(),
                });
            }
        }
        Ok(Self {
            robot,
            file,
            links,
            parent_joint,
        })
    }

    fn require_link(&self, element: &str, link: &str) -> Result<(), ModelError> {
        if self.links.contains_key(link) {
            Ok(())
        } else {
            Err(ModelError::MissingLink {
                file: self.file.to_owned(),
                element: element.to_owned(),
                link: link.to_owned(),
            })
        }
    }

    /// Joint indices from link `from` down to link `to`, base first.
    fn path(&self, chain: &str, from: &str, to: &str) -> Result<Vec<usize>, ModelError> {
        let mut joints = Vec::new();
        let mut link = to;
        while link != from {
            let Some(&j) = self.parent_joint.get(link) else {
                return Err(ModelError::MissingChain {
                    file: self.file.to_owned(),
                    chain: chain.to_owned(),
                    from: from.to_owned(),
                    to: to.to_owned(),
                });
            };
            joints.push(j);
            link = self.robot.joints[j].parent.link.as_str();
            if joints.len() > self.robot.joints.len() {
                return Err(ModelError::BadValue {
                    file: self.file.to_owned(),
                    element: format!("link `{to}`"),
                    reason: "joint loop".into(),
                });
            }
        }
        joints.reverse();
        Ok(joints)
    }

    /// The chain from `from` to `to`, which must hold exactly N revolute joints.
    fn chain<const N: usize>(
        &self,
        name: &str,
        from: &str,
        to: &str,
    ) -> Result<Chain<N>, ModelError> {
        let path = self.path(name, from, to)?;
        let revolute: Vec<usize> = path
            .iter()
            .copied()
            .filter(|&j| self.robot.joints[j].joint_type == urdf_rs::JointType::Revolute)
            .collect();
        if revolute.len() != N {
            return Err(ModelError::WrongJointCount {
                file: self.file.to_owned(),
                chain: name.to_owned(),
                expected: N,
                found: revolute.len(),
            });
        }
        let mut origins = [Isometry3::identity(); N];
        let mut axes = [Vector3::z(); N];
        let mut limits = [JointLimit {
            lower: 0.0,
            upper: 0.0,
            velocity: 0.0,
            effort: 0.0,
        }; N];
        let mut acc = Isometry3::identity();
        let mut k = 0;
        for &j in &path {
            let joint = &self.robot.joints[j];
            acc *= pose(&joint.origin);
            if joint.joint_type == urdf_rs::JointType::Revolute {
                origins[k] = acc;
                axes[k] = Vector3::from(joint.axis.xyz.0);
                limits[k] = limit_of(joint);
                acc = Isometry3::identity();
                k += 1;
            }
        }
        Ok(Chain::new(origins, axes, acc, limits))
    }

    /// The nearest revolute joint above `link` (None for the base) and the pose of `link` in
    /// that joint's child-link frame.
    fn owner(&self, link: &str) -> (Option<usize>, Isometry3<f64>) {
        let mut acc = Isometry3::identity();
        let mut l = link;
        while let Some(&j) = self.parent_joint.get(l) {
            let joint = &self.robot.joints[j];
            if joint.joint_type == urdf_rs::JointType::Revolute {
                return (Some(j), acc);
            }
            acc = pose(&joint.origin) * acc;
            l = joint.parent.link.as_str();
        }
        (None, acc)
    }
}

fn limit_of(j: &urdf_rs::Joint) -> JointLimit {
    JointLimit {
        lower: j.limit.lower,
        upper: j.limit.upper,
        velocity: j.limit.velocity,
        effort: j.limit.effort,
    }
}

fn inertia_of(l: &urdf_rs::Link) -> RigidInertia {
    let i = &l.inertial.inertia;
    let local = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let o = pose(&l.inertial.origin);
    let r = o.rotation.to_rotation_matrix();
    RigidInertia {
        mass: l.inertial.mass.value,
        com: o.translation.vector,
        inertia: r.matrix() * local * r.matrix().transpose(),
    }
}

/// Relative tolerance of the inertia checks, in units of the link's largest principal moment:
/// the round-off of a rotated tensor's eigenvalues, far below any physical difference. Other
/// URDF consumers check the triangle inequality exactly, so a shipped file keeps a margin.
pub const INERTIA_TOLERANCE: f64 = 1e-12;

/// A link's mass is within [`LINK_MASS`], its centre of mass within [`LINK_COM`] of its
/// frame; a link with mass has a symmetric positive definite inertia whose principal moments
/// obey the triangle inequality (a + b >= c for every ordering: no real body breaks it),
/// within [`INERTIA_TOLERANCE`], and none exceeds the mass at [`LINK_RADIUS_M`]; a massless
/// link has no inertia.
fn validate_inertial(file: &str, l: &urdf_rs::Link) -> Result<(), ModelError> {
    let bad = |reason: String| ModelError::BadInertia {
        file: file.to_owned(),
        link: l.name.clone(),
        reason,
    };
    let m = l.inertial.mass.value;
    if let Some(e) = LINK_MASS.check("mass", m) {
        return Err(bad(e));
    }
    let o = &l.inertial.origin;
    for (i, &v) in o.xyz.0.iter().enumerate() {
        if let Some(e) = LINK_COM.check(&format!("inertial.origin.xyz[{i}]"), v) {
            return Err(bad(e));
        }
    }
    for (i, &v) in o.rpy.0.iter().enumerate() {
        if let Some(e) = ANGLE.check(&format!("inertial.origin.rpy[{i}]"), v) {
            return Err(bad(e));
        }
    }
    let i = &l.inertial.inertia;
    let parts = [
        ("ixx", i.ixx),
        ("ixy", i.ixy),
        ("ixz", i.ixz),
        ("iyy", i.iyy),
        ("iyz", i.iyz),
        ("izz", i.izz),
    ];
    if let Some((name, v)) = parts.iter().find(|(_, v)| !v.is_finite()) {
        return Err(bad(format!(
            "inertia {name} = {v}: allowed is a finite value"
        )));
    }
    let ri = inertia_of(l);
    let mut ev: Vec<f64> = ri.inertia.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    let (a, b, c) = (ev[0], ev[1], ev[2]);
    let tol = INERTIA_TOLERANCE * c.abs().max(f64::MIN_POSITIVE);
    // no part of the link is further than LINK_RADIUS_M from its centre of mass
    let most = m * LINK_RADIUS_M * LINK_RADIUS_M;
    if c > most * (1.0 + INERTIA_TOLERANCE) {
        return Err(bad(format!(
            "principal moment = {} kg m^2 of a {} kg link: must be within [0, {}] kg m^2 (its \
             mass at {LINK_RADIUS_M} m from its centre of mass, the largest a link of this robot \
             spans)",
            num(c),
            num(m),
            num(most)
        )));
    }
    if m == 0.0 {
        // a massless frame link: no inertia of its own beyond round-off
        if a < -tol {
            return Err(bad(format!(
                "principal moment {a:.6e} kg m^2 < 0: allowed is a positive semidefinite \
                 inertia (tolerance {INERTIA_TOLERANCE:e} x the largest moment)"
            )));
        }
        return Ok(());
    }
    if a <= tol {
        return Err(bad(format!(
            "principal moments ({a:.6e}, {b:.6e}, {c:.6e}) kg m^2 of a {m} kg link: allowed is a \
             positive definite inertia, every moment > {INERTIA_TOLERANCE:e} x the largest"
        )));
    }
    if a + b < c - tol {
        return Err(bad(format!(
            "principal moments ({a:.12e}, {b:.12e}, {c:.12e}) kg m^2 break the triangle \
             inequality: {a:.12e} + {b:.12e} = {:.12e} < {c:.12e} (allowed shortfall \
             {INERTIA_TOLERANCE:e} x the largest moment)",
            a + b
        )));
    }
    Ok(())
}

/// A pose's offset within [`JOINT_OFFSET`] and its angles within [`ANGLE`]; `element`
/// (e.g. ``joint `x` ``) and `what` (`origin`) name it in the error.
fn validate_origin(
    file: &str,
    element: &str,
    what: &str,
    p: &urdf_rs::Pose,
) -> Result<(), ModelError> {
    let bad = |reason: String| ModelError::BadValue {
        file: file.to_owned(),
        element: element.to_owned(),
        reason,
    };
    for (i, &v) in p.xyz.0.iter().enumerate() {
        if let Some(e) = JOINT_OFFSET.check(&format!("{what}.xyz[{i}]"), v) {
            return Err(bad(e));
        }
    }
    for (i, &v) in p.rpy.0.iter().enumerate() {
        if let Some(e) = ANGLE.check(&format!("{what}.rpy[{i}]"), v) {
            return Err(bad(e));
        }
    }
    Ok(())
}

fn matrix<const R: usize, const C: usize>(
    file: &str,
    finger: &str,
    name: &str,
    rows: &[Vec<f64>],
) -> Result<SMatrix<f64, R, C>, ModelError> {
    let shape_err = |cols: usize| ModelError::TendonShape {
        file: file.to_owned(),
        finger: finger.to_owned(),
        matrix: name.to_owned(),
        rows: rows.len(),
        cols,
        exp_rows: R,
        exp_cols: C,
    };
    if rows.len() != R {
        return Err(shape_err(rows.first().map_or(0, Vec::len)));
    }
    if let Some(r) = rows.iter().find(|r| r.len() != C) {
        return Err(shape_err(r.len()));
    }
    Ok(SMatrix::<f64, R, C>::from_fn(|r, c| rows[r][c]))
}

fn array6(file: &str, finger: &str, name: &str, v: &[f64]) -> Result<[f64; 6], ModelError> {
    v.try_into().map_err(|_| ModelError::TendonShape {
        file: file.to_owned(),
        finger: finger.to_owned(),
        matrix: name.to_owned(),
        rows: v.len(),
        cols: 1,
        exp_rows: TENDONS,
        exp_cols: 1,
    })
}

fn build(
    robot: &urdf_rs::Robot,
    ufile: &str,
    desc: &TomlFile,
    tfile: &str,
) -> Result<HandArm, ModelError> {
    let g = Graph::new(robot, ufile)?;
    let ch = &desc.chains;
    g.require_link("chains.arm_base (in the TOML)", &ch.arm_base)?;
    g.require_link("chains.flange (in the TOML)", &ch.flange)?;
    g.require_link("chains.palm (in the TOML)", &ch.palm)?;
    let arm: Chain<6> = g.chain("arm", &ch.arm_base, &ch.flange)?;
    let tool_chain: Chain<0> = g.chain("tool", &ch.flange, &ch.palm)?;
    let tool = *tool_chain.tip();

    if desc.finger.len() != 4 {
        return Err(ModelError::BadValue {
            file: tfile.to_owned(),
            element: "finger".into(),
            reason: format!("{} [[finger]] tables, expected 4", desc.finger.len()),
        });
    }
    desc.motor.validate(tfile)?;
    let mut fingers = Vec::with_capacity(4);
    let mut tendons = Vec::with_capacity(4);
    let mut radii = Vec::with_capacity(4);
    for f in &desc.finger {
        g.require_link(&format!("finger `{}` tip (in the TOML)", f.name), &f.tip)?;
        let c: Chain<4> = g.chain(&format!("finger {}", f.name), &ch.palm, &f.tip)?;
        fingers.push(c);
        let a = matrix::<TENDONS, FINGER_JOINTS>(tfile, &f.name, "a", &f.a)?;
        let b = matrix::<TENDONS, MOTORS>(tfile, &f.name, "b", &f.b)?;
        let k = array6(tfile, &f.name, "stiffness", &f.stiffness)?;
        let p = array6(tfile, &f.name, "pretension", &f.pretension)?;
        tendons.push(FingerTendons::new(tfile, &f.name, a, b, k, p)?);
        let link = &robot.links[g.links[f.tip.as_str()]];
        let r = link.collision.iter().find_map(|c| match c.geometry {
            urdf_rs::Geometry::Sphere { radius } => Some(radius),
            _ => None,
        });
        let Some(r) = r.filter(|r| r.is_finite() && *r > 0.0) else {
            return Err(ModelError::BadValue {
                file: ufile.to_owned(),
                element: format!("link `{}` collision", f.tip),
                reason: "no fingertip sphere with a positive radius".into(),
            });
        };
        radii.push(r);
    }
    if radii.iter().any(|r| (r - radii[0]).abs() > 1e-12) {
        return Err(ModelError::BadValue {
            file: ufile.to_owned(),
            element: "fingertip spheres".into(),
            reason: format!("radii differ: {radii:?}"),
        });
    }
    let dynamics = tree(&g, desc)?;
    let fingers: [Chain<4>; 4] = fingers.try_into().expect("four fingers checked above");
    let tendons: [FingerTendons; 4] = tendons.try_into().expect("four fingers checked above");
    let finger_names = std::array::from_fn(|i| desc.finger[i].name.clone());
    Ok(HandArm {
        arm,
        tool,
        fingers,
        fingertip_radius: radii[0],
        tendons,
        motor: desc.motor,
        dynamics,
        finger_names,
    })
}

/// The dynamics tree: bodies in the order arm (6), then finger i (4 each); fixed links are
/// welded to the nearest moving body above them.
fn tree(g: &Graph<'_>, desc: &TomlFile) -> Result<Tree, ModelError> {
    let ch = &desc.chains;
    let mut order: Vec<usize> = g.path("arm", &ch.arm_base, &ch.flange)?;
    let mut finger_paths = Vec::new();
    for f in &desc.finger {
        let p = g.path(&format!("finger {}", f.name), &ch.palm, &f.tip)?;
        finger_paths.push(p);
    }
    let revolute = |j: &usize| g.robot.joints[*j].joint_type == urdf_rs::JointType::Revolute;
    order.retain(revolute);
    for p in &finger_paths {
        order.extend(p.iter().copied().filter(revolute));
    }
    for (j, joint) in g.robot.joints.iter().enumerate() {
        if joint.joint_type == urdf_rs::JointType::Revolute && !order.contains(&j) {
            return Err(ModelError::BadValue {
                file: g.file.to_owned(),
                element: format!("joint `{}`", joint.name),
                reason: "revolute joint on neither the arm nor a finger chain".into(),
            });
        }
    }
    welded_tree(g, &order, &ch.arm_base)
}

/// The tree of the revolute joints `order` (URDF joint indices, every parent before its
/// children), with its base frame at link `base`: each body's origin is the pose of its joint
/// frame in the parent body's frame (through any fixed joints between them), and every link is
/// welded, mass properties moved by its full fixed-joint pose (rotation and translation), to
/// the body of the nearest revolute joint above it.
fn welded_tree(g: &Graph<'_>, order: &[usize], base: &str) -> Result<Tree, ModelError> {
    let mut body_of: HashMap<usize, usize> = HashMap::new();
    for (b, &j) in order.iter().enumerate() {
        body_of.insert(j, b);
    }
    // parent body and origin in the parent body's frame (the base frame for the first)
    let base_in_root = g.owner(base).1;
    let mut bodies = Vec::with_capacity(order.len());
    for &j in order {
        let joint = &g.robot.joints[j];
        let (parent_joint, above) = g.owner(&joint.parent.link);
        let above = match parent_joint {
            Some(_) => above,
            None => base_in_root.inverse() * above,
        };
        bodies.push(Body {
            joint: joint.name.clone(),
            parent: parent_joint.map(|pj| body_of[&pj]),
            origin: above * pose(&joint.origin),
            axis: nalgebra::Unit::new_normalize(Vector3::from(joint.axis.xyz.0)),
            inertia: RigidInertia::zero(),
            limit: limit_of(joint),
        });
    }
    for l in &g.robot.links {
        if let (Some(j), at) = g.owner(&l.name) {
            let b = &mut bodies[body_of[&j]];
            b.inertia = b.inertia.combined(&inertia_of(l).transformed(&at));
        }
    }
    for b in &bodies {
        if b.inertia.mass <= 0.0 {
            return Err(ModelError::BadInertia {
                file: g.file.to_owned(),
                link: format!("(moved by joint `{}`)", b.joint),
                reason: "no mass on this body: the mass matrix would be singular".into(),
            });
        }
    }
    Ok(Tree::new(bodies))
}

impl Tree {
    /// The dynamics tree of any URDF of revolute and fixed joints: one body per revolute
    /// joint, breadth-first from the root link (the one link that is no joint's child), which
    /// is the base frame; links behind fixed joints are welded to the body above them.
    /// The URDF is validated as by [`HandArm::load`].
    ///
    /// # Examples
    ///
    /// ```
    /// use handarm_model::{Tree, shipped_urdf};
    /// use nalgebra::{DVector, Vector3};
    ///
    /// let tree = Tree::load(&shipped_urdf()).unwrap();
    /// assert_eq!(tree.dof(), 22);
    /// let mut ws = tree.workspace();
    /// let mut tau = DVector::zeros(tree.dof());
    /// let q = DVector::zeros(tree.dof());
    /// tree.gravity_torques(&q, &Vector3::new(0.0, 0.0, -9.81), &mut ws, &mut tau);
    /// // the first joint's axis is vertical: gravity has no torque about it
    /// assert!(tau[0].abs() < 1e-12);
    /// ```
    pub fn load(urdf: &Path) -> Result<Tree, ModelError> {
        let text = std::fs::read_to_string(urdf).map_err(|source| ModelError::Io {
            file: urdf.to_owned(),
            source,
        })?;
        let robot = urdf_rs::read_from_string(&text).map_err(|source| ModelError::UrdfParse {
            file: urdf.to_owned(),
            source,
        })?;
        let file = urdf.display().to_string();
        let g = Graph::new(&robot, &file)?;
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !g.parent_joint.contains_key(l))
            .collect();
        let [root] = roots[..] else {
            return Err(ModelError::BadValue {
                file,
                element: "links".into(),
                reason: format!(
                    "{} root links ({}), expected exactly one",
                    roots.len(),
                    roots.join(", ")
                ),
            });
        };
        let mut order = Vec::new();
        let mut queue = std::collections::VecDeque::from([root]);
        while let Some(link) = queue.pop_front() {
            for (j, joint) in robot.joints.iter().enumerate() {
                if joint.parent.link == link {
                    if joint.joint_type == urdf_rs::JointType::Revolute {
                        order.push(j);
                    }
                    queue.push_back(joint.child.link.as_str());
                }
            }
        }
        if let Some(joint) = robot.joints.iter().enumerate().find_map(|(j, joint)| {
            (joint.joint_type == urdf_rs::JointType::Revolute && !order.contains(&j))
                .then_some(joint)
        }) {
            return Err(ModelError::BadValue {
                file,
                element: format!("joint `{}`", joint.name),
                reason: format!("not reachable from the root link `{root}` (a joint loop)"),
            });
        }
        welded_tree(&g, &order, root)
    }
}
