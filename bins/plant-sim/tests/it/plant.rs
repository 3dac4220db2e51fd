//! Whole-plant tests on the shipped robot description and the thesis scene: the ones that
//! need the full tree (the object-only ones live in `object`).

// Index loops over joints, tendons and motors read like the equations.
#![allow(clippy::needless_range_loop, clippy::field_reassign_with_default)]

use handarm_dims::tree_index;
use std::sync::OnceLock;

use handarm_model::HandArm;
use handarm_plant::dynamics::Dynamics;
use handarm_plant::fast_tree::FastTree;
use handarm_plant::finger::tensions;
use handarm_plant::{Plant, PlantInputs, RobotParts, Scene};
use nalgebra::{DMatrix, DVector, SVector, Vector4};

fn model() -> &'static HandArm {
    static M: OnceLock<HandArm> = OnceLock::new();
    M.get_or_init(|| HandArm::load_shipped().expect("shipped robot description"))
}

fn scene() -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/thesis.toml");
    Scene::load(&path).expect("thesis scene")
}

/// A motor position hold as a VLLC would do it: PD on the motor angle plus the duty that
/// balances the tendon load `B^T f` at the held angle.
fn hold(plant: &Plant, alpha0: &[SVector<f64, 5>; 4], u: &mut [[f64; 5]; 4]) {
    for i in 0..4 {
        let d = plant.drive(i);
        let f = SVector::<f64, 6>::from(plant.tendon_tensions(i));
        let load = d.tendons.b.transpose() * f;
        for j in 0..5 {
            let ff = -load[j] / d.motor.stall_torque;
            u[i][j] = ff + 20.0 * (alpha0[i][j] - d.alpha[j]) - 0.1 * d.alpha_d[j];
        }
    }
}

fn alphas(plant: &Plant) -> [SVector<f64, 5>; 4] {
    std::array::from_fn(|i| plant.drive(i).alpha)
}

#[test]
fn energy_is_conserved_without_gravity_damping_or_actuation() {
    let mut s = scene();
    s.sim.gravity = [0.0; 3];
    s.arm.friction = Default::default();
    s.hand.friction = Default::default();
    s.arm.stops.damping = 0.0;
    s.hand.stops.damping = 0.0;
    s.arm.servo.kp = [0.0; 6];
    s.arm.servo.ki = [0.0; 6];
    s.arm.servo.gravity_feedforward = false;
    // no torque at all: its speed limit would brake a joint swung past it
    s.arm.servo.torque_limit = [0.0; 6];
    s.object.position = [2.0, 2.0, 2.0]; // floating, far from everything
    // The free fingers swing the wrist through its singularity (joints 4 and 6 aligned),
    // where joint 6's effective inertia 1/(M^-1)_66 falls to 4e-5 kg m^2: the shipped
    // 2000 N m/rad stop would ring there at w dt = 0.7, an impact no explicit 10 kHz step
    // resolves (it gained 0.6 % of the energy in this run). A softer stop (w dt = 0.2)
    // keeps the test about the integrator, not about an unresolved mode.
    s.arm.stops.stiffness = 200.0;
    let mut parts = RobotParts::from_model(model());
    parts.motor.stall_torque = 0.0; // windings open: no drive, no back-EMF
    parts.motor.viscous = 0.0;
    parts.motor.coulomb = 0.0;
    let mut p = Plant::from_parts(parts, &s).expect("plant");
    let qd0 = [0.3, -0.2, 0.25, 0.5, -0.4, 0.6];
    for j in 0..6 {
        p.joints_mut().qd[j] = qd0[j];
    }
    for i in 0..4 {
        for (j, v) in [0.5, -0.5, 0.8, -0.8].into_iter().enumerate() {
            p.joints_mut().qd[tree_index(i, j)] = v;
        }
    }
    p.object_mut().l = nalgebra::Vector3::new(1e-4, -2e-4, 3e-4);
    let inputs = PlantInputs::default();
    // Symplectic Euler has a bounded O(dt) energy error (it conserves a nearby "shadow"
    // energy) and no drift: compare the mean energy of the first and the last 0.1 s, and
    // bound the pointwise deviation separately.
    let mut energies = Vec::with_capacity(10_001);
    energies.push(p.energy());
    for _ in 0..10_000 {
        for _ in 0..10 {
            p.step(&inputs).expect("step");
        }
        energies.push(p.energy());
    }
    assert!(p.time() > 9.999);
    let e0 = energies[0];
    let mean = |w: &[f64]| w.iter().sum::<f64>() / w.len() as f64;
    let drift = (mean(&energies[energies.len() - 100..]) - mean(&energies[..100])).abs() / e0;
    let worst = energies.iter().map(|e| (e - e0).abs()).fold(0.0, f64::max) / e0;
    assert!(drift < 1e-3, "energy drift {drift:.3e} of {e0:.4} J");
    assert!(worst < 5e-3, "energy error {worst:.3e} of {e0:.4} J");
}

#[test]
fn held_motors_keep_the_finger_still_and_the_tendons_at_pretension() {
    let mut s = scene();
    s.sim.gravity = [0.0; 3];
    let mut p = Plant::new(model(), &s).expect("plant");
    let a0 = alphas(&p);
    let q0 = s.hand.q0;
    let f0: Vec<[f64; 6]> = (0..4).map(|i| p.tendon_tensions(i)).collect();
    for i in 0..4 {
        for t in 0..6 {
            let want = model().tendons[i].pretension[t];
            assert!(
                (f0[i][t] - want).abs() < 1e-9,
                "finger {i} T{}: {} vs {want}",
                t + 1,
                f0[i][t]
            );
        }
    }
    let mut inputs = PlantInputs::default();
    for _ in 0..1000 {
        hold(&p, &a0, &mut inputs.motor_cmd);
        p.tick(&inputs).expect("tick"); // 1 s of 1 ms ticks
    }
    for i in 0..4 {
        let (q, _) = p.finger_state(i);
        for j in 0..4 {
            assert!(
                (q[j] - q0[i][j]).abs() < 1e-5,
                "finger {i} joint {j} moved to {}",
                q[j]
            );
        }
        let f = p.tendon_tensions(i);
        for t in 0..6 {
            assert!(
                (f[t] - f0[i][t]).abs() < 1e-2,
                "finger {i} T{}: {} vs {}",
                t + 1,
                f[t],
                f0[i][t]
            );
        }
    }
}

#[test]
fn tendons_restore_a_displaced_joint() {
    // with the motors where they are, flexing joint 2 stretches some tendons and the torque
    // they apply, -A^T f, turns it back
    let p = Plant::new(model(), &scene()).expect("plant");
    let d = p.drive(1);
    let (q, _) = p.finger_state(1);
    for j in 0..4 {
        let mut qq = Vector4::from(q);
        qq[j] += 0.01;
        let f = tensions(&d.tendons, &qq, &d.alpha);
        let tau = -(d.tendons.a.transpose() * f);
        assert!(
            tau[j] < 0.0,
            "joint {j}: tendon torque {} does not restore",
            tau[j]
        );
    }
}

#[test]
fn driving_a_motor_backwards_slackens_its_tendon() {
    let mut p = Plant::new(model(), &scene()).expect("plant");
    let a0 = alphas(&p);
    let mut inputs = PlantInputs::default();
    let t1 = p.tendon_tensions(1)[0];
    assert!(t1 > 1.0, "T1 starts pretensioned: {t1}");
    let mut slack_at = None;
    for k in 0..500 {
        hold(&p, &a0, &mut inputs.motor_cmd);
        // M1 pays T1 out at full duty (B[T1][M1] > 0)
        inputs.motor_cmd[1][0] = 1.0;
        p.tick(&inputs).expect("tick");
        for i in 0..4 {
            for f in p.tendon_tensions(i) {
                assert!(f >= 0.0, "negative tension {f}");
            }
        }
        if slack_at.is_none() && p.tendon_tensions(1)[0] == 0.0 {
            slack_at = Some(k);
        }
    }
    let k = slack_at.expect("T1 went slack");
    assert!(k < 200, "slack only after {k} ms");
    assert_eq!(
        p.tendon_tensions(1)[0],
        0.0,
        "T1 stays slack while paid out"
    );
    // the other fingers are unaffected
    assert!(p.tendon_tensions(2)[0] > 1.0);
}

#[test]
fn arm_servo_follows_a_velocity_step_within_its_torque_limits() {
    let s = scene();
    let mut p = Plant::new(model(), &s).expect("plant");
    let a0 = alphas(&p);
    let mut inputs = PlantInputs::default();
    inputs.arm_qd_ref = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0];
    let limits = s.arm.servo.torque_limit;
    let mut settled_at = None;
    for k in 0..400 {
        hold(&p, &a0, &mut inputs.motor_cmd);
        p.tick(&inputs).expect("tick");
        let (tau, _) = p.servo_torques();
        for j in 0..6 {
            assert!(
                tau[j].abs() <= limits[j],
                "joint {j} torque {} over {}",
                tau[j],
                limits[j]
            );
        }
        let (_, qd) = p.arm_state();
        if settled_at.is_none() && (qd[0] - 0.5).abs() < 0.01 {
            settled_at = Some(k);
        }
    }
    let k = settled_at.expect("joint 1 reached the reference");
    assert!(k < 150, "settled only after {k} ms");
    let (_, qd) = p.arm_state();
    assert!((qd[0] - 0.5).abs() < 2e-3, "joint 1 at {}", qd[0]);
    for j in 1..6 {
        assert!(qd[j].abs() < 0.02, "joint {j} drifts at {}", qd[j]);
    }
    // a step beyond what the motor can give saturates, and the torque stays at the limit
    // (the reference held at the joint's speed limit)
    inputs.arm_qd_ref = [20.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    for _ in 0..20 {
        p.tick(&inputs).expect("tick");
        let (tau, _) = p.servo_torques();
        assert!(tau[0].abs() <= limits[0] && tau[0] > 0.0);
    }
    assert!(p.servo_torques().1 > 0, "saturation counted");
}

#[test]
fn the_arm_servo_holds_every_joint_within_its_urdf_speed_limit() {
    // one joint at a time driven with three times its URDF limit, away from its stops at
    // arm.q0 (all six at once, the wrist's 1-1.5 N m cannot hold the reaction of the
    // shoulder and elbow accelerating at full torque)
    let s = scene();
    let limits = model().arm.limits();
    let dir = [1.0, 1.0, 1.0, 1.0, -1.0, 1.0];
    let mut worst = [0.0f64; 6];
    for j in 0..6 {
        let mut p = Plant::new(model(), &s).expect("plant");
        let a0 = alphas(&p);
        let mut inputs = PlantInputs::default();
        inputs.arm_qd_ref[j] = 3.0 * dir[j] * limits[j].velocity;
        for _ in 0..300 {
            hold(&p, &a0, &mut inputs.motor_cmd);
            for _ in 0..10 {
                p.step(&inputs).expect("step");
                let qd = p.arm_state().1[j];
                worst[j] = worst[j].max(qd.abs() / limits[j].velocity);
            }
            p.sample_sensors();
        }
    }
    for j in 0..6 {
        assert!(worst[j] <= 1.02, "joint {j} at {} of its limit", worst[j]);
        assert!(
            worst[j] > 0.95,
            "joint {j} reaches only {} of its limit",
            worst[j]
        );
    }
    eprintln!("largest |qd| / limit per joint: {worst:?}");
}

#[test]
fn fingertip_contact_engages_pushes_and_releases() {
    let mut s = scene();
    s.sim.gravity = [0.0; 3];
    s.object.size = Some([0.02; 3]); // small enough to touch only the index fingertip
    let mut p = Plant::new(model(), &s).expect("plant");
    let a0 = alphas(&p);
    // put the box so that the index fingertip is 0.5 mm inside its top face
    let tip = nalgebra::Vector3::from(p.tip_position(1));
    let half_z = p.object().half_extent_along(&nalgebra::Vector3::z());
    p.object_mut().x = tip - nalgebra::Vector3::new(0.0, 0.0, half_z - 5e-4);
    let mut inputs = PlantInputs::default();
    hold(&p, &a0, &mut inputs.motor_cmd);
    p.step(&inputs).expect("step");
    let c = p.truth().contacts[1];
    assert!(c.active);
    assert!(
        c.force[2] < -0.5,
        "fingertip pushes down on the box: {:?}",
        c.force
    );
    assert!(
        (c.margin - s.object.mu.atan()).abs() < 0.05,
        "along the normal: {}",
        c.margin
    );
    for _ in 0..5 {
        p.step(&inputs).expect("step");
    }
    assert!(p.truth().contacts[1].active);
    assert!(p.object().v.z < 0.0, "the box is pushed away");
    assert!(!p.truth().contacts[0].active && !p.truth().contacts[2].active);
    inputs.open[1] = true;
    p.step(&inputs).expect("step");
    let c = p.truth().contacts[1];
    assert!(!c.active && c.force == [0.0; 3] && c.slips == 0);
}

#[test]
fn sensors_are_quantized_noisy_and_seeded() {
    let mut s = scene();
    s.sensors.joint_angle_quantum = 1e-3;
    s.sensors.joint_angle_noise = 2e-3;
    s.sensors.motor_velocity_noise = 0.01;
    let mut a = Plant::new(model(), &s).expect("plant");
    let mut b = Plant::new(model(), &s).expect("plant");
    let inputs = PlantInputs::default();
    let mut err = 0.0;
    let mut n = 0.0;
    for _ in 0..20 {
        a.tick(&inputs).expect("tick");
        b.tick(&inputs).expect("tick");
        for i in 0..4 {
            let (sa, sb) = (a.finger_sensors(i), b.finger_sensors(i));
            assert_eq!(sa, sb, "same seed, same readings");
            let (q, _) = a.finger_state(i);
            for j in 0..4 {
                let k = sa.joint_angles[j] / 1e-3;
                assert!(
                    (k - k.round()).abs() < 1e-6,
                    "not quantized: {}",
                    sa.joint_angles[j]
                );
                err += (sa.joint_angles[j] - q[j]).powi(2);
                n += 1.0;
            }
        }
    }
    let rms = (err / n).sqrt();
    assert!(rms > 1e-3 && rms < 4e-3, "noise rms {rms}");
    s.sim.seed += 1;
    let mut c = Plant::new(model(), &s).expect("plant");
    c.tick(&inputs).expect("tick");
    let mut a2 = Plant::new(model(), &scene_with(&s, s.sim.seed - 1)).expect("plant");
    a2.tick(&inputs).expect("tick");
    assert_ne!(
        c.finger_sensors(0),
        a2.finger_sensors(0),
        "another seed, other noise"
    );
}

fn scene_with(s: &Scene, seed: u64) -> Scene {
    let mut s = s.clone();
    s.sim.seed = seed;
    s
}

#[test]
fn the_fast_and_hand_trees_match_the_model_tree_at_random_postures() {
    use handarm_plant::hand_tree::HandTree;
    let tree = &model().dynamics;
    let mut ws = tree.workspace();
    let mut fast = FastTree::new(tree);
    let mut hand = HandTree::new(tree).expect("hand-arm tree");
    let g = nalgebra::Vector3::new(0.2, -0.3, -9.81);
    let mut rng = handarm_plant::noise::SplitMix64::new(5);
    for _ in 0..24 {
        let q = DVector::from_fn(22, |i, _| {
            let l = &tree.bodies()[i].limit;
            l.lower + (l.upper - l.lower) * rng.next_f64()
        });
        let qd = DVector::from_fn(22, |_, _| 4.0 * rng.next_f64() - 2.0);
        let mut m_ref = DMatrix::zeros(22, 22);
        let mut h_ref = DVector::zeros(22);
        tree.mass_matrix(&q, &mut ws, &mut m_ref);
        tree.rnea(&q, &qd, &DVector::zeros(22), &g, &mut ws, &mut h_ref);
        for (name, dynamics) in [
            ("fast", &mut fast as &mut dyn Dynamics),
            ("hand", &mut hand as &mut dyn Dynamics),
        ] {
            let mut m = DMatrix::zeros(22, 22);
            let mut h = DVector::zeros(22);
            dynamics.mass_matrix(&q, &mut m);
            dynamics.bias(&q, &qd, &g, &mut h);
            let dm = (&m - &m_ref).amax();
            let dh = (&h - &h_ref).amax();
            assert!(dm < 1e-12 * m_ref.amax(), "{name}: M differs by {dm}");
            assert!(dh < 1e-11 * h_ref.amax(), "{name}: h differs by {dh}");
        }
    }
}

#[test]
fn the_arm_servo_feeds_forward_the_model_gravity_torques() {
    // with no feedback gains the servo's torque is its gravity feed-forward alone: the model
    // tree's g(q) with gravity in the (tilted) arm base frame
    let mut s = scene();
    s.arm.base_rpy = [0.2, -0.1, 0.5];
    s.arm.servo.kp = [0.0; 6];
    s.arm.servo.ki = [0.0; 6];
    s.arm.servo.torque_limit = [1e3; 6];
    let tree = &model().dynamics;
    let mut ws = tree.workspace();
    let base = nalgebra::Rotation3::from_euler_angles(0.2, -0.1, 0.5);
    let g_base = base.inverse() * nalgebra::Vector3::from(s.sim.gravity);
    let mut rng = handarm_plant::noise::SplitMix64::new(9);
    for _ in 0..20 {
        let mut p = Plant::new(model(), &s).expect("plant");
        let q = DVector::from_fn(22, |i, _| {
            let l = &tree.bodies()[i].limit;
            l.lower + (l.upper - l.lower) * rng.next_f64()
        });
        p.joints_mut().q.copy_from(&q);
        p.joints_mut().qd.fill(0.0);
        p.step(&PlantInputs::default()).expect("step");
        let mut g = DVector::zeros(22);
        tree.gravity_torques(&q, &g_base, &mut ws, &mut g);
        let (servo, _) = p.servo_torques();
        for j in 0..6 {
            assert!(
                (servo[j] - g[j]).abs() < 1e-9 * (1.0 + g[j].abs()),
                "joint {j}: servo {} vs g(q) {}",
                servo[j],
                g[j]
            );
        }
    }
}

#[test]
fn the_model_tree_and_the_fast_tree_integrate_alike() {
    use handarm_plant::dynamics::{JointParams, JointSpace};
    use handarm_plant::plant::TreeDynamics;
    let mut reference = TreeDynamics::new(model().dynamics.clone());
    let mut fast = FastTree::new(&model().dynamics);
    let q0: Vec<f64> = (0..22).map(|i| 0.05 * i as f64 - 0.4).collect();
    let mut a = JointSpace::new(&reference, &q0, vec![JointParams::free(); 22]);
    let mut b = JointSpace::new(&fast, &q0, vec![JointParams::free(); 22]);
    let g = nalgebra::Vector3::new(0.0, 0.0, -9.81);
    // gravity only, 50 ms: long enough to move, short enough that the (chaotic) free
    // fingers do not amplify round-off
    let tau = [0.0; 22];
    for _ in 0..500 {
        a.prepare(&mut reference, &g, 1e-4).expect("spd");
        a.integrate(&reference, &tau, 1e-4);
        b.prepare(&mut fast, &g, 1e-4).expect("spd");
        b.integrate(&fast, &tau, 1e-4);
    }
    assert!((&a.q - &b.q).amax() < 1e-9, "{}", (&a.q - &b.q).amax());
    assert!(
        (a.q[1] - q0[1]).abs() > 1e-4,
        "the arm fell under gravity: {}",
        a.q[1] - q0[1]
    );
}

#[test]
fn tree_and_chain_fingertip_kinematics_agree() {
    let mut s = scene();
    s.arm.base_position = [0.1, -0.2, 0.3];
    s.arm.base_rpy = [0.1, -0.2, 0.7];
    let mut p = Plant::new(model(), &s).expect("plant");
    let mut rng = handarm_plant::noise::SplitMix64::new(11);
    for _ in 0..50 {
        for j in 0..22 {
            p.joints_mut().q[j] = 3.0 * rng.next_f64() - 1.5;
            p.joints_mut().qd[j] = 4.0 * rng.next_f64() - 2.0;
        }
        let m = p.kinematics_mismatch();
        assert!(m < 1e-9, "mismatch {m}");
    }
}

#[test]
fn the_10khz_step_resolves_the_stiffest_modes() {
    // phalanges loaded by the tendons and an engaged fingertip contact
    // (M_f^-1 (A^T K A + k_c J^T J)) and tendon-loaded motors (B^T K B / J) with the shipped
    // numbers: the symplectic Euler step needs w dt < 2; keep it < 0.5
    let s = scene();
    let dt = s.dt();
    let mut tree = FastTree::new(&model().dynamics);
    let mut q = DVector::zeros(22);
    for i in 0..4 {
        for j in 0..4 {
            q[tree_index(i, j)] = s.hand.q0[i][j];
        }
    }
    let mut m = DMatrix::zeros(22, 22);
    tree.mass_matrix(&q, &mut m);
    let p = Plant::new(model(), &s).expect("plant");
    for i in 0..4 {
        let d = p.drive(i);
        let qf = SVector::<f64, 4>::from(s.hand.q0[i]);
        let jl = model().fingers[i]
            .jacobian(&qf)
            .fixed_rows::<3>(0)
            .into_owned();
        let k = d.tendons.a.transpose()
            * nalgebra::SMatrix::<f64, 6, 6>::from_diagonal(&d.tendons.stiffness)
            * d.tendons.a
            + jl.transpose() * jl * s.contact.fingertip_stiffness;
        let mf = m
            .view((tree_index(i, 0), tree_index(i, 0)), (4, 4))
            .into_owned();
        let mf = nalgebra::Matrix4::from_fn(|r, c| mf[(r, c)]);
        // generalized eigenvalues of (K, M_f) through the Cholesky factor of M_f
        let l = mf.cholesky().expect("spd").l();
        let li = l.try_inverse().expect("invertible");
        let w2 = (li * k * li.transpose()).symmetric_eigenvalues().max();
        let w_joint = w2.sqrt();
        let w_motor = d.motor_frequency();
        eprintln!(
            "finger {i}: w_joint dt = {:.3}, w_motor dt = {:.4}",
            w_joint * dt,
            w_motor * dt
        );
        assert!(w_joint * dt < 0.5, "finger {i}: joint mode {w_joint} rad/s");
        assert!(w_motor * dt < 0.5, "finger {i}: motor mode {w_motor} rad/s");
        assert_eq!(d.substeps, 1);
    }
}

#[test]
fn advance_to_and_tick_count_whole_steps() {
    let mut p = Plant::new(model(), &scene()).expect("plant");
    let inputs = PlantInputs::default();
    p.tick(&inputs).expect("tick");
    assert_eq!(p.steps(), 10, "1 kHz tick of a 10 kHz plant");
    p.advance_to(0.0105, &inputs).expect("advance");
    assert_eq!(p.steps(), 105);
    p.advance_to(0.005, &inputs).expect("advance");
    assert_eq!(p.steps(), 105, "the past is not replayed");
    assert!((p.time() - 0.0105).abs() < 1e-15);
}

#[test]
fn an_initial_posture_outside_the_joint_limits_is_refused() {
    let mut s = scene();
    s.arm.q0[2] = 1.2; // joint 3 upper limit is 0.785
    match Plant::new(model(), &s) {
        Err(handarm_plant::PlantError::SceneValue { field, .. }) => assert_eq!(field, "arm.q0[2]"),
        other => panic!("expected a scene value error, got {other:?}"),
    }
    let mut s = scene();
    s.hand.q0[1][0] = 0.5; // finger joint 1 limit is 0.35
    match Plant::new(model(), &s) {
        Err(handarm_plant::PlantError::SceneValue { field, .. }) => {
            assert_eq!(field, "hand.q0[1][0]")
        }
        other => panic!("expected a scene value error, got {other:?}"),
    }
}

#[test]
fn a_fingertip_dragged_over_a_box_on_the_table_slips() {
    // the box rests on the table with the index fingertip 2 mm inside its top face; the
    // arm then swings the hand sideways: the table holds the box (mu (m g + N) is larger
    // than mu N at the fingertip), so the fingertip force leaves its cone and slips
    let mut s = scene();
    // a 0.3 kg box, whatever the thesis scene's (the premise is the table's friction)
    s.object.mass = Some(0.3);
    s.object.density = None;
    let p0 = Plant::new(model(), &s).expect("plant");
    let tip = p0.tip_position(1);
    let size = s.object.size.expect("the thesis object is a box");
    s.table.height = tip[2] + 2e-3 - size[2];
    s.object.position = [tip[0], tip[1], s.table.height + size[2] / 2.0];
    s.support.position = [tip[0], tip[1] + 1.0, s.table.height + 0.02]; // out of the way
    let mut p = Plant::new(model(), &s).expect("plant");
    let a0 = alphas(&p);
    let mut inputs = PlantInputs::default();
    // the impact of a 2 mm press makes the compliant finger ring for ~50 ms (slips while
    // it rings are counted too); 200 ms later it presses steadily
    for _ in 0..200 {
        hold(&p, &a0, &mut inputs.motor_cmd);
        p.tick(&inputs).expect("tick");
    }
    // settled: the finger (tendon-compliant) presses inside the cone
    let c = p.truth().contacts[1];
    assert!(
        c.active && c.margin > 0.0 && c.force[2] < -0.1,
        "pressing inside the cone: {c:?}"
    );
    let slips0 = c.slips;
    let x0 = p.object().x;
    inputs.arm_qd_ref[0] = 0.3;
    for _ in 0..100 {
        hold(&p, &a0, &mut inputs.motor_cmd);
        p.tick(&inputs).expect("tick");
    }
    let c = p.truth().contacts[1];
    assert!(c.slips > slips0, "no slip counted: {c:?}");
    assert!(
        c.margin < 0.0 || c.slips > slips0 + 1,
        "the drag keeps it slipping: {c:?}"
    );
    assert!((p.object().x - x0).norm() < 1e-3, "the table held the box");
}

#[test]
fn a_prepared_step_is_the_same_step_bit_for_bit() {
    let mut inputs = PlantInputs::default();
    inputs.arm_qd_ref = [0.05, -0.05, 0.05, 0.1, -0.1, 0.1];
    inputs.motor_cmd = [[0.1, -0.1, 0.05, -0.05, 0.02]; 4];
    let mut plain = Plant::new(model(), &scene()).expect("plant");
    let mut prepared = Plant::new(model(), &scene()).expect("plant");
    for k in 0..2000 {
        prepared.prepare_step().expect("prepare");
        if k % 3 == 0 {
            // a second call does nothing
            prepared.prepare_step().expect("prepare");
        }
        if k == 1000 {
            // a state changed after the preparation makes it stale
            for p in [&mut plain, &mut prepared] {
                p.joints_mut().qd[8] += 0.5;
            }
        }
        plain.step(&inputs).expect("step");
        prepared.step(&inputs).expect("step");
    }
    assert_eq!(plain.joints().q, prepared.joints().q);
    assert_eq!(plain.joints().qd, prepared.joints().qd);
    assert_eq!(plain.truth(), prepared.truth());
}
