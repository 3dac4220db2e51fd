//! The sphere: radius `r` about the center of mass.

use nalgebra::Vector3;

use super::SurfacePoint;

/// Closest point of the sphere to the body-frame point `p`, the outward normal there (`p`'s
/// direction; `+z` at the center) and the signed distance `|p| - r`.
pub(super) fn surface_point(r: f64, p: &Vector3<f64>) -> SurfacePoint {
    let d = p.norm();
    let normal = if d > 0.0 { p / d } else { Vector3::z() };
    SurfacePoint {
        point: r * normal,
        normal,
        distance: d - r,
    }
}

/// Principal inertia of a uniform ball of mass `m`: `2/5 m r^2` about every axis.
pub(super) fn inertia(r: f64, m: f64) -> Vector3<f64> {
    Vector3::repeat(0.4 * m * r * r)
}

/// The deepest point along the body-frame unit direction `down`: `r down` (no depth
/// correction).
pub(super) fn deepest(r: f64, down: &Vector3<f64>) -> (Vector3<f64>, f64) {
    (r * down, 0.0)
}
