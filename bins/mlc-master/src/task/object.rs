//! The object as the controller knows it (the task's prior, never the plant's): its shape,
//! size and mass, where a grasp point named relative to it lies on its surface, and its
//! uniform-density inertia for the load the grasp must carry.
//!
//! Grasp points are named by a side of the object and where on that side: `side = "+x"`
//! and `at = [y, z]` is the point where the line through (y, z) parallel to the object's x
//! axis, coming from +x, meets the surface (for `"+y"`/`"-y"`, `at = [x, z]`; for `"+z"`/
//! `"-z"`, `at = [x, y]`). So one task serves objects of other sizes and shapes: a 4 cm and
//! an 8 cm box put the contact on their own faces, a cylinder (axis z) and a sphere on their
//! curved surfaces, each with its own normal.

use nalgebra::Vector3;
use serde::Deserialize;

/// The shape of the object, body frame at its centre (a cylinder's axis is z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// half edge lengths, m
    Box {
        /// half sizes along x, y, z
        half: Vector3<f64>,
    },
    /// radius and half height, m
    Cylinder {
        /// radius
        radius: f64,
        /// half the height, along z
        half_height: f64,
    },
    /// radius, m
    Sphere {
        /// radius
        radius: f64,
    },
}

/// The shape's name as task files write it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    /// `size = [x, y, z]`
    #[default]
    Box,
    /// `radius`, `height` (axis z)
    Cylinder,
    /// `radius`
    Sphere,
}

/// A side of the object a grasp point is on: an axis of the object frame and a sign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Side {
    /// +x
    #[serde(rename = "+x")]
    PlusX,
    /// -x
    #[serde(rename = "-x")]
    MinusX,
    /// +y
    #[serde(rename = "+y")]
    PlusY,
    /// -y
    #[serde(rename = "-y")]
    MinusY,
    /// +z
    #[serde(rename = "+z")]
    PlusZ,
    /// -z
    #[serde(rename = "-z")]
    MinusZ,
}

impl Side {
    /// The axis (0 x, 1 y, 2 z) and the sign.
    pub fn axis_sign(self) -> (usize, f64) {
        match self {
            Side::PlusX => (0, 1.0),
            Side::MinusX => (0, -1.0),
            Side::PlusY => (1, 1.0),
            Side::MinusY => (1, -1.0),
            Side::PlusZ => (2, 1.0),
            Side::MinusZ => (2, -1.0),
        }
    }
}

/// A grasp point named relative to the object (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspPoint {
    /// the side the finger comes from
    pub side: Side,
    /// where on it: the other two coordinates in axis order, m
    pub at: [f64; 2],
}

impl Shape {
    /// The point where the line through `p.at`, parallel to the side's axis and coming from
    /// that side, meets the surface, and the outward unit normal there (object frame);
    /// `None` if the line misses the object.
    pub fn surface_point(&self, p: &GraspPoint) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let (axis, sign) = p.side.axis_sign();
        let others: [usize; 2] = match axis {
            0 => [1, 2],
            1 => [0, 2],
            _ => [0, 1],
        };
        let mut x = Vector3::zeros();
        x[others[0]] = p.at[0];
        x[others[1]] = p.at[1];
        let inside = |v: f64, h: f64| v.abs() <= h;
        match *self {
            Shape::Box { half } => {
                if !(inside(x[others[0]], half[others[0]]) && inside(x[others[1]], half[others[1]]))
                {
                    return None;
                }
                x[axis] = sign * half[axis];
                let mut n = Vector3::zeros();
                n[axis] = sign;
                Some((x, n))
            }
            Shape::Sphere { radius } => {
                let rest = radius * radius - x.norm_squared();
                if rest <= 0.0 {
                    return None;
                }
                x[axis] = sign * rest.sqrt();
                Some((x, x / radius))
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                if axis == 2 {
                    if x.norm_squared() > radius * radius {
                        return None;
                    }
                    x.z = sign * half_height;
                    return Some((x, Vector3::new(0.0, 0.0, sign)));
                }
                // a line parallel to x or y at height z, offset `o` along the other one
                if !inside(x.z, half_height) {
                    return None;
                }
                let o = x[others[0]];
                let rest = radius * radius - o * o;
                if rest <= 0.0 {
                    return None;
                }
                x[axis] = sign * rest.sqrt();
                let n = Vector3::new(x.x, x.y, 0.0) / radius;
                Some((x, n))
            }
        }
    }

    /// The outward unit normal at `c` (object frame) if `c` lies on the surface (within
    /// 0.1 mm), with the point itself.
    pub fn surface_at(&self, c: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
        const ON: f64 = 1e-4;
        match *self {
            Shape::Box { half } => {
                let mut best = 0;
                for a in 1..3 {
                    if c[a].abs() / half[a] > c[best].abs() / half[best] {
                        best = a;
                    }
                }
                if (c[best].abs() - half[best]).abs() > ON {
                    return None;
                }
                let mut n = Vector3::zeros();
                n[best] = c[best].signum();
                Some((*c, n))
            }
            Shape::Sphere { radius } => {
                ((c.norm() - radius).abs() <= ON).then(|| (*c, c.normalize()))
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let r = c.xy().norm();
                if (r - radius).abs() <= ON && c.z.abs() <= half_height + ON {
                    Some((*c, Vector3::new(c.x, c.y, 0.0) / r))
                } else if (c.z.abs() - half_height).abs() <= ON && r <= radius + ON {
                    Some((*c, Vector3::new(0.0, 0.0, c.z.signum())))
                } else {
                    None
                }
            }
        }
    }

    /// The size fields of the shape with their values, m (for bounds and messages).
    pub fn dimensions(&self) -> Vec<(&'static str, f64)> {
        match *self {
            Shape::Box { half } => half.iter().map(|h| ("object.size", 2.0 * h)).collect(),
            Shape::Cylinder {
                radius,
                half_height,
            } => vec![
                ("object.radius", radius),
                ("object.height", 2.0 * half_height),
            ],
            Shape::Sphere { radius } => vec![("object.radius", radius)],
        }
    }

    /// Principal inertia about the centre, body axes, of a uniform body of `mass` kg.
    pub fn inertia(&self, mass: f64) -> Vector3<f64> {
        match *self {
            Shape::Box { half } => {
                let s = half * 2.0;
                Vector3::new(
                    s.y * s.y + s.z * s.z,
                    s.x * s.x + s.z * s.z,
                    s.x * s.x + s.y * s.y,
                ) * (mass / 12.0)
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let h = 2.0 * half_height;
                let side = mass * (3.0 * radius * radius + h * h) / 12.0;
                Vector3::new(side, side, 0.5 * mass * radius * radius)
            }
            Shape::Sphere { radius } => Vector3::repeat(0.4 * mass * radius * radius),
        }
    }

    /// Half the object's extent along its body z axis, m: how far its centre is above a
    /// surface it rests on upright.
    pub fn half_height(&self) -> f64 {
        match *self {
            Shape::Box { half } => half.z,
            Shape::Cylinder { half_height, .. } => half_height,
            Shape::Sphere { radius } => radius,
        }
    }

    /// The largest distance of a surface point from the centre, m.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Box { half } => half.norm(),
            Shape::Cylinder {
                radius,
                half_height,
            } => radius.hypot(half_height),
            Shape::Sphere { radius } => radius,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gp(side: Side, at: [f64; 2]) -> GraspPoint {
        GraspPoint { side, at }
    }

    #[test]
    fn grasp_points_lie_on_the_surface_with_outward_normals() {
        let shapes = [
            Shape::Box {
                half: Vector3::new(0.03, 0.02, 0.04),
            },
            Shape::Cylinder {
                radius: 0.03,
                half_height: 0.04,
            },
            Shape::Sphere { radius: 0.035 },
        ];
        let sides = [
            Side::PlusX,
            Side::MinusX,
            Side::PlusY,
            Side::MinusY,
            Side::PlusZ,
            Side::MinusZ,
        ];
        for s in shapes {
            for side in sides {
                for at in [[0.0, 0.0], [0.0125, -0.01], [-0.015, 0.005]] {
                    let (x, n) = s.surface_point(&gp(side, at)).expect("hits");
                    let (axis, sign) = side.axis_sign();
                    assert!((n.norm() - 1.0).abs() < 1e-12);
                    assert!(x[axis] * sign > 0.0, "{s:?} {side:?}: on its side");
                    assert!(n[axis] * sign > 0.0, "outward");
                    // on the surface: a little inside along -n is inside, outside is out
                    let inside = x - n * 1e-6;
                    let outside = x + n * 1e-6;
                    let contains = |p: Vector3<f64>| match s {
                        Shape::Box { half } => {
                            p.x.abs() <= half.x && p.y.abs() <= half.y && p.z.abs() <= half.z
                        }
                        Shape::Cylinder {
                            radius,
                            half_height,
                        } => p.xy().norm() <= radius && p.z.abs() <= half_height,
                        Shape::Sphere { radius } => p.norm() <= radius,
                    };
                    assert!(
                        contains(inside) && !contains(outside),
                        "{s:?} {side:?} {at:?}"
                    );
                }
            }
        }
        // a line past the object misses it
        let ball = Shape::Sphere { radius: 0.01 };
        assert!(ball.surface_point(&gp(Side::PlusX, [0.02, 0.0])).is_none());
    }

    #[test]
    fn inertias_are_the_uniform_bodies() {
        let cube = Shape::Box {
            half: Vector3::repeat(0.03),
        };
        assert!((cube.inertia(0.1).x - 0.1 * 0.06 * 0.06 / 6.0).abs() < 1e-15);
        let ball = Shape::Sphere { radius: 0.035 };
        assert!((ball.inertia(0.2).z - 0.4 * 0.2 * 0.035 * 0.035).abs() < 1e-15);
        let can = Shape::Cylinder {
            radius: 0.03,
            half_height: 0.04,
        };
        assert!((can.inertia(1.0).z - 0.5 * 0.03 * 0.03).abs() < 1e-15);
        assert!((can.inertia(1.0).x - (3.0 * 0.03 * 0.03 + 0.08 * 0.08) / 12.0).abs() < 1e-15);
    }
}
