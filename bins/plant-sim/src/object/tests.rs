//! The object's own tests: the body (2.9), the shapes behind the seam, the contacts with
//! the table and the support block.
use super::*;
use crate::object::Ground;

#[test]
fn principal_rotations_are_those_of_axis_and_angle() {
    for axis in 0..3 {
        let mut e = Vector3::zeros();
        e[axis] = 1.0;
        let e = nalgebra::Unit::new_unchecked(e);
        for theta in [0.0, 1e-6, -3e-4, 0.02, -0.099, 0.1, 0.5, -2.0] {
            let (a, sin, cos) = principal_rotation(axis, theta);
            let b = UnitQuaternion::from_axis_angle(&e, theta);
            assert!((a.coords - b.coords).amax() < 1e-16, "{axis} {theta}");
            assert!((sin - theta.sin()).abs() < 1e-15 && (cos - theta.cos()).abs() < 1e-15);
        }
    }
}

/// Half the object's extent along world z at its orientation.
fn half_z(b: &RigidObject) -> f64 {
    b.half_extent_along(&Vector3::z())
}

fn scene() -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
    Scene::load(&path).expect("thesis scene")
}

fn run(
    body: &mut RigidObject,
    ground: Option<&Ground>,
    g: Vector3<f64>,
    dt: f64,
    steps: usize,
    mut f: impl FnMut(&RigidObject),
) {
    for _ in 0..steps {
        if let Some(gr) = ground {
            gr.apply_contacts(body);
        }
        body.integrate(&g, dt);
        f(body);
    }
}

#[test]
fn object_left_on_the_table_stays_at_rest() {
    let s = scene();
    let mut body = RigidObject::from_scene(&s);
    body.x.z = s.table.height + half_z(&body);
    body.rot = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3);
    let (x0, r0) = (body.x, body.rot);
    let ground = Ground::from_scene(&s);
    let g = Vector3::from(s.sim.gravity);
    let (mut dx, mut dr) = (0.0f64, 0.0f64);
    run(&mut body, Some(&ground), g, s.dt(), 100_000, |b| {
        dx = dx.max((b.x - x0).norm());
        dr = dr.max(b.rot.angle_to(&r0));
    });
    assert!(dx < 1e-4, "moved {dx} m");
    assert!(dr < 1e-3, "turned {dr} rad");
    // and it is really held by the table: it sank by about m g / (4 k)
    let sink = x0.z - body.x.z;
    let expect = body.mass * 9.81 / (4.0 * ground.k);
    assert!(
        (sink - expect).abs() < 0.05 * expect,
        "sink {sink} vs {expect}"
    );
}

#[test]
fn dropped_object_falls_with_g() {
    let s = scene();
    let mut body = RigidObject::from_scene(&s);
    body.x.z = s.table.height + 0.5;
    body.l = Vector3::new(0.001, -0.002, 0.003);
    let z0 = body.x.z;
    let ground = Ground::from_scene(&s);
    let g = Vector3::from(s.sim.gravity);
    let dt = s.dt();
    let steps = 2000; // 0.2 s, still in the air
    run(&mut body, Some(&ground), g, dt, steps, |_| {});
    let t = steps as f64 * dt;
    let fall = z0 - body.x.z;
    assert!(
        (fall - 0.5 * 9.81 * t * t).abs() < 1e-3 * fall + 1e-4 * t,
        "fell {fall}"
    );
    assert!((body.v.z + 9.81 * t).abs() < 1e-9, "vz {}", body.v.z);
    // then it lands and comes to rest on the table
    run(&mut body, Some(&ground), g, dt, 30_000, |_| {});
    assert!(body.v.norm() < 1e-3, "still moving {}", body.v.norm());
    assert!(
        (body.x.z - (s.table.height + half_z(&body))).abs() < 1e-3 || body.x.z > s.table.height,
        "z {}",
        body.x.z
    );
}

#[test]
fn object_on_the_support_rests_on_its_top() {
    let s = scene();
    let mut body = RigidObject::from_scene(&s);
    let top = s.support.position[2] + s.support.size[2] / 2.0;
    body.x = Vector3::new(
        s.support.position[0],
        s.support.position[1],
        top + half_z(&body) + 0.01,
    );
    let ground = Ground::from_scene(&s);
    run(
        &mut body,
        Some(&ground),
        Vector3::from(s.sim.gravity),
        s.dt(),
        20_000,
        |_| {},
    );
    assert!(
        (body.x.z - half_z(&body) - top).abs() < 1e-4,
        "z {} top {top}",
        body.x.z
    );
}

#[test]
fn free_tumbling_conserves_energy_and_momentum() {
    let s = scene();
    let mut body = RigidObject::from_scene(&s);
    body.inertia = Vector3::new(1e-4, 2e-4, 2.5e-4);
    body.l = Vector3::new(1e-3, 2e-3, -5e-4); // near the unstable middle axis
    body.v = Vector3::new(0.1, 0.0, 0.0);
    let (e0, l0) = (body.kinetic_energy(), body.l);
    let mut worst = 0.0f64;
    run(&mut body, None, Vector3::zeros(), s.dt(), 100_000, |b| {
        worst = worst.max((b.kinetic_energy() - e0).abs() / e0);
    });
    assert!(worst < 1e-3, "energy drift {worst}");
    assert!((body.l - l0).norm() < 1e-15);
}

#[test]
fn surface_point_inside_and_outside() {
    let s = scene();
    let body = RigidObject::from_scene(&s);
    let Shape::Box { half: h } = body.shape else {
        panic!("the thesis object is a box")
    };
    let sp = body.surface_point(&Vector3::new(h.x + 0.01, 0.0, 0.0));
    let (c, n, d) = (sp.point, sp.normal, sp.distance);
    assert!(
        (c - Vector3::new(h.x, 0.0, 0.0)).norm() < 1e-15
            && n == Vector3::x()
            && (d - 0.01).abs() < 1e-15
    );
    let sp = body.surface_point(&Vector3::new(0.0, 0.0, -h.z + 0.002));
    let (c, n, d) = (sp.point, sp.normal, sp.distance);
    assert!((c.z + h.z).abs() < 1e-15 && n == -Vector3::z() && (d + 0.002).abs() < 1e-15);
}

// ---- the shapes behind the seam, and their contacts with the table and the support ----

use crate::noise::SplitMix64;

const MASS: f64 = 0.1;

/// A box, a cylinder and a sphere of the thesis box's size (6 cm across).
fn shapes() -> [(&'static str, Shape); 3] {
    [
        (
            "box",
            Shape::Box {
                half: Vector3::repeat(0.03),
            },
        ),
        (
            "cylinder",
            Shape::Cylinder {
                radius: 0.03,
                half_height: 0.03,
            },
        ),
        ("sphere", Shape::Sphere { radius: 0.03 }),
    ]
}

fn object(shape: Shape) -> RigidObject {
    RigidObject::new(shape, MASS, shape.inertia(MASS), 0.6)
}

/// Kinetic + potential energy of the body and the elastic energy of its contact springs, J.
fn energy(body: &RigidObject, ground: &Ground, g: &Vector3<f64>) -> f64 {
    body.kinetic_energy() - body.mass * g.dot(&body.x) + ground.elastic_energy(body)
}

/// [`energy`] as the semi-implicit Euler step of `dt` conserves it: plus half a step of the
/// conservative forces' power (gravity's and the contact springs'), the first-order
/// correction of the kick-drift step (for a linear spring alone it is the step's exact
/// invariant). The plain energy also rises by the elastic energy a spring picks up in the
/// step that enters a surface (the force was evaluated outside it), which this one does not.
fn step_energy(body: &RigidObject, ground: &Ground, g: &Vector3<f64>, dt: f64) -> f64 {
    energy(body, ground, g) + 0.5 * dt * (ground.spring_power(body) + body.mass * g.dot(&body.v))
}

/// The deepest contact point, m (0 when nothing touches).
fn depth(body: &RigidObject, ground: &Ground) -> f64 {
    ground
        .contacts(body)
        .as_slice()
        .iter()
        .map(|c| c.depth)
        .fold(0.0, f64::max)
}

/// The support block's top face height, world z, m.
fn support_top(s: &Scene) -> f64 {
    s.support.position[2] + 0.5 * s.support.size[2]
}

/// The body at orientation `rot`, its lowest point `gap` above the plane z = `z`, at
/// horizontal position `xy`.
fn place(body: &mut RigidObject, rot: UnitQuaternion<f64>, xy: [f64; 2], z: f64, gap: f64) {
    body.rot = rot;
    let h = body.half_extent_along(&Vector3::z());
    body.x = Vector3::new(xy[0], xy[1], z + h + gap);
}

/// A random unit quaternion (uniform enough for a test) from `rng`.
fn random_rotation(rng: &mut SplitMix64) -> UnitQuaternion<f64> {
    let q = nalgebra::Quaternion::new(
        rng.next_gaussian(),
        rng.next_gaussian(),
        rng.next_gaussian(),
        rng.next_gaussian(),
    );
    UnitQuaternion::from_quaternion(q)
}

/// Follows a body left at rest for 1 s: the deepest contact point, the largest move and
/// turn over the last half second, the final speed.
fn settle(body: &mut RigidObject, ground: &Ground, s: &Scene) -> (f64, f64, f64, f64) {
    let g = Vector3::from(s.sim.gravity);
    let dt = s.dt();
    let (mut deepest, mut moved, mut turned) = (0.0f64, 0.0f64, 0.0f64);
    let mut mid = None;
    for k in 0..10_000 {
        ground.apply_contacts(body);
        body.integrate(&g, dt);
        deepest = deepest.max(depth(body, ground));
        if k == 5_000 {
            mid = Some((body.x, body.rot));
        }
        if let Some((x, r)) = mid {
            moved = moved.max((body.x - x).norm());
            turned = turned.max(body.rot.angle_to(&r));
        }
    }
    let speed = body.v.norm() + body.omega().norm() * body.shape.bounding_radius();
    (deepest, moved, turned, speed)
}

#[test]
fn every_shape_rests_on_the_table_and_the_support_without_sinking_or_drifting() {
    let s = scene();
    let ground = Ground::from_scene(&s);
    let sx = s.support.position;
    let lying = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.4);
    for (name, shape) in shapes() {
        let mut poses = vec![
            ("upright", UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3)),
            (
                "upside down",
                UnitQuaternion::from_euler_angles(3.0, 0.0, 0.0),
            ),
        ];
        if name != "sphere" {
            poses.push(("on its side", lying));
        }
        for (pose, rot) in poses {
            for (surface, xy, z) in [
                ("table", [0.5, 0.0], s.table.height),
                ("support", [sx[0], sx[1]], support_top(&s)),
            ] {
                let mut body = object(shape);
                place(&mut body, rot, xy, z, 0.0);
                let (deepest, moved, turned, speed) = settle(&mut body, &ground, &s);
                let what = format!("{name} {pose} on the {surface}");
                assert!(deepest < 1e-4, "{what}: sank {deepest} m");
                assert!(
                    moved < 1e-6 && turned < 1e-5,
                    "{what}: drifts {moved} m, {turned} rad"
                );
                assert!(speed < 1e-4, "{what}: still moving at {speed} m/s");
                let lowest = body.x.z - body.half_extent_along(&Vector3::z());
                assert!(
                    (lowest - z).abs() < 1e-4,
                    "{what}: rests at {lowest}, not {z}"
                );
            }
        }
    }
}

#[test]
fn a_box_lying_over_the_support_edge_rests_on_the_edge() {
    // the box's center 1 cm inside the block's +x edge: 2 cm of it overhang, two of its
    // corners are in the air, the block's edge carries that side
    let s = scene();
    let ground = Ground::from_scene(&s);
    let edge = s.support.position[0] + 0.5 * s.support.size[0];
    for (name, shape) in shapes() {
        if name == "sphere" {
            continue;
        }
        let mut body = object(shape);
        place(
            &mut body,
            UnitQuaternion::identity(),
            [edge - 0.01, s.support.position[1]],
            support_top(&s),
            0.0,
        );
        let (deepest, moved, turned, speed) = settle(&mut body, &ground, &s);
        assert!(deepest < 1e-4, "{name}: sank {deepest} m");
        assert!(
            moved < 1e-6 && turned < 1e-5,
            "{name}: drifts {moved} m, {turned} rad"
        );
        assert!(speed < 1e-4, "{name}: moving at {speed}");
        assert!(
            body.rot.angle() < 1e-3,
            "{name}: tipped by {}",
            body.rot.angle()
        );
    }
}

/// What a drop did: the largest rise of the step's energy ([`step_energy`]) and of the
/// plain [`energy`] over their starts, J, the deepest penetration during the first 0.3 s
/// and after it, m.
#[derive(Debug, Clone, Copy)]
struct Drop {
    gain: f64,
    plain_gain: f64,
    impact: f64,
    after: f64,
}

/// Drops a body with a seeded random tilt and spin (about 5 rad/s) from 5 cm above `z` at
/// `xy` and follows it for 1.5 s.
fn drop_on(shape: Shape, seed: u64, xy: [f64; 2], z: f64) -> Drop {
    let s = scene();
    let ground = Ground::from_scene(&s);
    let g = Vector3::from(s.sim.gravity);
    let dt = s.dt();
    let mut rng = SplitMix64::new(seed);
    let mut body = object(shape);
    place(&mut body, random_rotation(&mut rng), xy, z, 0.05);
    let w = Vector3::new(
        rng.next_gaussian(),
        rng.next_gaussian(),
        rng.next_gaussian(),
    ) * 5.0;
    body.l = body.world_inertia() * w;
    let (e0, p0) = (
        step_energy(&body, &ground, &g, dt),
        energy(&body, &ground, &g),
    );
    let mut out = Drop {
        gain: f64::NEG_INFINITY,
        plain_gain: f64::NEG_INFINITY,
        impact: 0.0,
        after: 0.0,
    };
    for k in 0..15_000 {
        ground.apply_contacts(&mut body);
        body.integrate(&g, dt);
        out.gain = out.gain.max(step_energy(&body, &ground, &g, dt) - e0);
        out.plain_gain = out.plain_gain.max(energy(&body, &ground, &g) - p0);
        let d = depth(&body, &ground);
        if k < 3_000 {
            out.impact = out.impact.max(d);
        } else {
            out.after = out.after.max(d);
        }
    }
    out
}

#[test]
fn tumbling_drops_never_gain_energy_and_settle_without_sinking() {
    let s = scene();
    let sp = s.support.position;
    let edge = sp[0] + 0.5 * s.support.size[0];
    let mut worst = Drop {
        gain: f64::NEG_INFINITY,
        plain_gain: f64::NEG_INFINITY,
        impact: 0.0,
        after: 0.0,
    };
    for (name, shape) in shapes() {
        for seed in 0..6 {
            for (onto, xy, z) in [
                ("table", [0.6, 0.0], s.table.height),
                ("support top", [sp[0], sp[1]], support_top(&s)),
                ("support edge", [edge, sp[1]], support_top(&s)),
            ] {
                let d = drop_on(shape, seed, xy, z);
                let what = format!("{name} seed {seed} onto the {onto}: {d:?}");
                assert!(d.gain < 1e-6, "{what}: the step's energy rose");
                // the plain energy's rise is bounded by the entry step's k (v dt)^2 / 2
                assert!(d.plain_gain < 1e-3, "{what}: the energy rose");
                assert!(d.impact < 1e-3, "{what}: too deep at the impact");
                assert!(d.after < 1e-3, "{what}: too deep after it");
                worst.gain = worst.gain.max(d.gain);
                worst.plain_gain = worst.plain_gain.max(d.plain_gain);
                worst.impact = worst.impact.max(d.impact);
                worst.after = worst.after.max(d.after);
            }
        }
    }
    eprintln!("worst over the drops: {worst:?}");
}

/// The signed distance of `p` from the shape by brute force: the nearest of many surface
/// points, with the sign of "inside".
fn brute_force_distance(shape: &Shape, p: &Vector3<f64>) -> f64 {
    let mut best = f64::INFINITY;
    let n = 120;
    let mut visit = |q: Vector3<f64>| best = best.min((p - q).norm());
    match *shape {
        Shape::Box { half } => {
            for axis in 0..3 {
                let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                for sign in [-1.0, 1.0] {
                    for i in 0..=n {
                        for j in 0..=n {
                            let mut q = Vector3::zeros();
                            q[axis] = sign * half[axis];
                            q[a] = half[a] * (2.0 * i as f64 / n as f64 - 1.0);
                            q[b] = half[b] * (2.0 * j as f64 / n as f64 - 1.0);
                            visit(q);
                        }
                    }
                }
            }
        }
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            for i in 0..(4 * n) {
                let phi = i as f64 * std::f64::consts::TAU / (4 * n) as f64;
                for j in 0..=n {
                    let z = half_height * (2.0 * j as f64 / n as f64 - 1.0);
                    visit(Vector3::new(radius * phi.cos(), radius * phi.sin(), z));
                    let rho = radius * j as f64 / n as f64;
                    for zc in [-half_height, half_height] {
                        visit(Vector3::new(rho * phi.cos(), rho * phi.sin(), zc));
                    }
                }
            }
        }
        Shape::Sphere { radius } => {
            for i in 0..=n {
                let theta = std::f64::consts::PI * i as f64 / n as f64;
                for j in 0..(2 * n) {
                    let phi = std::f64::consts::TAU * j as f64 / (2 * n) as f64;
                    visit(
                        radius
                            * Vector3::new(
                                theta.sin() * phi.cos(),
                                theta.sin() * phi.sin(),
                                theta.cos(),
                            ),
                    );
                }
            }
        }
    }
    best
}

/// Whether `p` is inside the shape (by its definition, not by `surface_point`).
fn inside(shape: &Shape, p: &Vector3<f64>) -> bool {
    match *shape {
        Shape::Box { half } => (0..3).all(|i| p[i].abs() < half[i]),
        Shape::Cylinder {
            radius,
            half_height,
        } => p.x.hypot(p.y) < radius && p.z.abs() < half_height,
        Shape::Sphere { radius } => p.norm() < radius,
    }
}

#[test]
fn surface_points_are_the_closest_with_an_outward_unit_normal_for_every_shape() {
    let mut rng = SplitMix64::new(11);
    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.next_f64();
    for case in 0..240 {
        let shape = match case % 3 {
            0 => Shape::Box {
                half: Vector3::new(u(0.005, 0.05), u(0.005, 0.05), u(0.005, 0.05)),
            },
            1 => Shape::Cylinder {
                radius: u(0.005, 0.05),
                half_height: u(0.005, 0.05),
            },
            _ => Shape::Sphere {
                radius: u(0.005, 0.05),
            },
        };
        let p = Vector3::new(u(-0.08, 0.08), u(-0.08, 0.08), u(-0.08, 0.08));
        let sp = shape.surface_point(&p);
        let what = format!("{shape:?} at {p:?}: {sp:?}");
        // the sign says inside or out
        assert_eq!(sp.distance < 0.0, inside(&shape, &p), "{what}");
        // the point is on the surface: its own distance is zero
        let on = shape.surface_point(&sp.point);
        assert!(on.distance.abs() < 1e-12, "{what}: {on:?}");
        // |distance| is the distance to that point
        assert!(
            ((p - sp.point).norm() - sp.distance.abs()).abs() < 1e-12,
            "{what}"
        );
        // the normal is unit and outward: a step along it leaves, a step against it enters
        assert!((sp.normal.norm() - 1.0).abs() < 1e-12, "{what}");
        let eps = 1e-6;
        assert!(
            shape.surface_point(&(sp.point + eps * sp.normal)).distance > 0.5 * eps,
            "{what}"
        );
        assert!(
            shape.surface_point(&(sp.point - eps * sp.normal)).distance <= 1e-12,
            "{what}"
        );
        // and it is the closest: no sampled surface point is nearer (and the nearest sample
        // is within the sampling's spacing, under 1 mm, of it)
        let brute = brute_force_distance(&shape, &p);
        assert!(
            sp.distance.abs() <= brute + 1e-12,
            "{what}: brute force {brute}"
        );
        assert!(
            sp.distance.abs() >= brute - 1e-3,
            "{what}: brute force {brute}"
        );
    }
}

#[test]
fn uniform_inertias_and_extents_are_those_of_the_solids() {
    let m = 2.0;
    let b = Shape::Box {
        half: Vector3::new(0.1, 0.2, 0.3),
    };
    let i = b.inertia(m);
    assert!((i.x - m * (0.16 + 0.36) / 12.0).abs() < 1e-15);
    let c = Shape::Cylinder {
        radius: 0.1,
        half_height: 0.2,
    };
    let i = c.inertia(m);
    assert!((i.x - m * (3.0 * 0.01 + 0.16) / 12.0).abs() < 1e-15 && (i.z - 0.01).abs() < 1e-15);
    let sph = Shape::Sphere { radius: 0.1 };
    assert!((sph.inertia(m).x - 0.4 * m * 0.01).abs() < 1e-15);
    // extents: along z, and along a diagonal direction for the cylinder
    assert_eq!(b.half_extent(&Vector3::z()), 0.3);
    let d = Vector3::new(1.0, 0.0, 1.0).normalize();
    assert!((c.half_extent(&d) - (0.1 + 0.2) / 2f64.sqrt()).abs() < 1e-15);
    assert_eq!(sph.half_extent(&d), 0.1);
    // the deepest points of a cylinder, with their depth corrections, lie at its extent
    // (but for the rounding of a level rim, under r 1e-3)
    let mut out = [(Vector3::zeros(), 0.0); 2];
    assert_eq!(c.deepest_points(&d, &mut out), 2);
    let deepest = (out[0].0.dot(&d) + out[0].1).max(out[1].0.dot(&d) + out[1].1);
    assert!(
        (deepest - c.half_extent(&d)).abs() < 0.1 * 1e-3,
        "{deepest}"
    );
    assert!(deepest <= c.half_extent(&d));
    // a level cap's deepest point is its center, exactly as deep as the cap
    assert_eq!(c.deepest_points(&-Vector3::z(), &mut out), 2);
    assert_eq!(out[0], (Vector3::new(0.0, 0.0, -0.2), 0.0));
}
