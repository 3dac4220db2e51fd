//! The solid cylinder: radius `r`, half height `hh`, axis along body z, centred on the
//! center of mass. Its edges are the two rim circles `z = ±hh`, `x^2 + y^2 = r^2`.

use nalgebra::Vector3;

use super::SurfacePoint;

/// Points on each rim that stay fixed to the body, so that a cylinder standing on a cap
/// rests on a triangle of them with the rim's deepest point, not on that point alone (four
/// points on a plane, as a box's face).
pub(super) const RIM_POINTS: usize = 3;

/// Unit radial direction of `p` in the body xy plane, and the radial distance (`+x` on the
/// axis).
fn radial(p: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let rho = p.x.hypot(p.y);
    if rho > 0.0 {
        (Vector3::new(p.x / rho, p.y / rho, 0.0), rho)
    } else {
        (Vector3::x(), 0.0)
    }
}

/// Closest point of the cylinder surface to the body-frame point `p`, the outward normal
/// there and the signed distance (negative inside). Outside both the mantle and a cap the
/// closest point is on a rim and the normal points from it to `p` (the distance's
/// gradient); inside, the nearer of the mantle and the cap.
pub(super) fn surface_point(r: f64, hh: f64, p: &Vector3<f64>) -> SurfacePoint {
    let (u, rho) = radial(p);
    let sz = if p.z >= 0.0 { 1.0 } else { -1.0 };
    let dr = rho - r;
    let dz = p.z.abs() - hh;
    let side = |z: f64| r * u + Vector3::new(0.0, 0.0, z);
    let cap = Vector3::new(p.x, p.y, sz * hh);
    if dr > 0.0 && dz > 0.0 {
        let c = side(sz * hh);
        let distance = dr.hypot(dz);
        SurfacePoint {
            point: c,
            normal: (p - c) / distance,
            distance,
        }
    } else if dr > dz {
        SurfacePoint {
            point: side(p.z),
            normal: u,
            distance: dr,
        }
    } else {
        SurfacePoint {
            point: cap,
            normal: Vector3::new(0.0, 0.0, sz),
            distance: dz,
        }
    }
}

/// Principal inertia of a uniform cylinder of mass `m`: `m (3 r^2 + h^2) / 12` about the
/// x and y axes (`h` the height), `m r^2 / 2` about its axis.
pub(super) fn inertia(r: f64, hh: f64, m: f64) -> Vector3<f64> {
    let h = 2.0 * hh;
    let across = m * (3.0 * r * r + h * h) / 12.0;
    Vector3::new(across, across, 0.5 * m * r * r)
}

/// Half extent along the body-frame unit direction `d`: `r |d_xy| + hh |d_z|`.
pub(super) fn half_extent(r: f64, hh: f64, d: &Vector3<f64>) -> f64 {
    r * d.x.hypot(d.y) + hh * d.z.abs()
}

/// Width of the rounding of a rim's support function near level, in `|down_xy|` (the sine
/// of the tilt): `r |down_xy|` becomes `r (sqrt(|down_xy|^2 + e^2) - e)`, smooth where the
/// rim is level, so a cylinder standing on a cap is not rocked from one side of the rim to
/// the other from step to step (at a larger tilt the rim's point rests up to `r e` deeper
/// than its depth says).
const LEVEL: f64 = 1e-3;

/// The deepest point of each rim along the body-frame unit direction `down`, with its
/// depth correction (m, added to the point's own penetration): the gradient of the
/// rounded support function `h(d) = r (sqrt(|d_xy|^2 + e^2) - e) + (±hh) d_z` (see
/// [`LEVEL`]), `r d_xy / sqrt(|d_xy|^2 + e^2) + (±hh) z` (the lowest rim point when
/// tilted, the cap's center when level), and `h(d)` minus that point's own depth along
/// `d`. Force on that point with that depth is the gradient of the spring's energy.
pub(super) fn deepest(r: f64, hh: f64, down: &Vector3<f64>) -> [(Vector3<f64>, f64); 2] {
    let s2 = down.x * down.x + down.y * down.y;
    let root = (s2 + LEVEL * LEVEL).sqrt();
    let radial = Vector3::new(r * down.x / root, r * down.y / root, 0.0);
    let correction = r * (root - LEVEL) - r * s2 / root;
    [
        (radial + Vector3::new(0.0, 0.0, -hh), correction),
        (radial + Vector3::new(0.0, 0.0, hh), correction),
    ]
}

/// The body-fixed rim points: [`RIM_POINTS`] evenly spaced on each rim, half a spacing off
/// the `+x` axis.
pub(super) fn rim_points(r: f64, hh: f64) -> [Vector3<f64>; 2 * RIM_POINTS] {
    std::array::from_fn(|k| {
        let (i, rim) = (k % RIM_POINTS, k / RIM_POINTS);
        let phi = (i as f64 + 0.5) * std::f64::consts::TAU / RIM_POINTS as f64;
        let z = if rim == 0 { -hh } else { hh };
        Vector3::new(r * phi.cos(), r * phi.sin(), z)
    })
}
