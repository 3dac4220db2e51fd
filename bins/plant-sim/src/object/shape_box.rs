//! The box: half edge lengths `h` along the body axes, centred on the center of mass.

use nalgebra::Vector3;

use super::SurfacePoint;

/// Closest point of the box surface to the body-frame point `p`, the outward normal of the
/// face it lies on (outside a face's slab, the face of the largest excess) and the signed
/// distance (negative inside: minus the depth below the nearest face).
pub(super) fn surface_point(h: &Vector3<f64>, p: &Vector3<f64>) -> SurfacePoint {
    let out = Vector3::new(p.x.abs() - h.x, p.y.abs() - h.y, p.z.abs() - h.z);
    let axis = out.imax();
    let sign = if p[axis] >= 0.0 { 1.0 } else { -1.0 };
    let mut normal = Vector3::zeros();
    normal[axis] = sign;
    if out.max() > 0.0 {
        let c = Vector3::new(
            p.x.clamp(-h.x, h.x),
            p.y.clamp(-h.y, h.y),
            p.z.clamp(-h.z, h.z),
        );
        SurfacePoint {
            point: c,
            normal,
            distance: (p - c).norm(),
        }
    } else {
        let mut c = *p;
        c[axis] = sign * h[axis];
        SurfacePoint {
            point: c,
            normal,
            distance: out[axis],
        }
    }
}

/// The 8 corners, corner `c` at `(±h.x, ±h.y, ±h.z)` with bit `i` of `c` the sign of axis `i`.
pub(super) fn corners(h: &Vector3<f64>) -> [Vector3<f64>; 8] {
    std::array::from_fn(|c| {
        Vector3::new(
            if c & 1 == 0 { -1.0 } else { 1.0 },
            if c & 2 == 0 { -1.0 } else { 1.0 },
            if c & 4 == 0 { -1.0 } else { 1.0 },
        )
        .component_mul(h)
    })
}

/// Principal inertia of a uniform box of mass `m`: `m (b^2 + c^2) / 12` and its turns, with
/// `a, b, c` the edge lengths.
pub(super) fn inertia(h: &Vector3<f64>, m: f64) -> Vector3<f64> {
    let (a, b, c) = (2.0 * h.x, 2.0 * h.y, 2.0 * h.z);
    Vector3::new(
        m * (b * b + c * c) / 12.0,
        m * (a * a + c * c) / 12.0,
        m * (a * a + b * b) / 12.0,
    )
}

/// Half extent along the body-frame unit direction `d`: `sum |d_i| h_i`.
pub(super) fn half_extent(h: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    d.x.abs() * h.x + d.y.abs() * h.y + d.z.abs() * h.z
}
