//! The whole kinematic hierarchy of Chapter 4 on the shipped robot: the MLC at 100 Hz
//! feeds the arm LLC and four finger LLCs at 500 Hz, whose joint velocities are integrated
//! exactly (ideal VLLCs / servo amplifiers). The object is where the four contact points
//! are. The object error converges (at the summed rate, delayed by the LLC loops), the
//! grasp's mutual distances are kept, and the joint speeds respect the arm's limits.

use handarm_control::frames::integrate_pose;
use handarm_control::llc::{
    ArmLlc, ArmLlcConfig, ArmLlcInput, FingerLlc, FingerLlcConfig, FingerLlcInput, ToolOffset,
};
use handarm_control::mlc::{Mlc, MlcConfig, MlcGains, MlcInput};
use handarm_control::pose::GraspGeometry;
use handarm_model::HandArm;
use nalgebra::{Isometry3, SVector, Translation3, UnitQuaternion, Vector3, Vector6};

const DT_LLC: f64 = 2e-3;
const MLC_EVERY: usize = 5; // 100 Hz

struct World {
    q_arm: SVector<f64, 6>,
    q_fingers: [SVector<f64, 4>; 4],
}

fn tips_in_palm(ha: &HandArm, w: &World) -> [Vector3<f64>; 4] {
    std::array::from_fn(|i| ha.fingers[i].fk(&w.q_fingers[i]).translation.vector)
}

#[test]
fn mlc_over_llcs_on_the_shipped_hand_arm() {
    let ha = HandArm::load_shipped().expect("shipped robot description");
    let arm_llc = ArmLlc::new(
        ArmLlcConfig {
            tool: ToolOffset::from(&ha.tool),
            ..ArmLlcConfig::default()
        },
        SVector::<f64, 6>::from_fn(|i, _| ha.arm.limits()[i].velocity),
    )
    .unwrap();
    let finger_llcs: [FingerLlc; 4] = std::array::from_fn(|i| {
        let c = &ha.fingers[i];
        FingerLlc::new(
            FingerLlcConfig::default(),
            SVector::<f64, 4>::from_fn(|j, _| c.limits()[j].lower),
            SVector::<f64, 4>::from_fn(|j, _| c.limits()[j].upper),
        )
        .unwrap()
    });

    let mut w = World {
        q_arm: SVector::<f64, 6>::new(0.3, 0.8, -1.2, 0.5, 0.9, 0.2),
        q_fingers: std::array::from_fn(|i| {
            let c = &ha.fingers[i];
            SVector::<f64, 4>::from_fn(|j, _| {
                let l = c.limits()[j];
                l.lower + 0.45 * (l.upper - l.lower)
            })
        }),
    };

    // The grasp: object frame at the centroid of the initial contact points, palm-aligned.
    let tips0 = tips_in_palm(&ha, &w);
    let centroid = tips0.iter().sum::<Vector3<f64>>() / 4.0;
    let sigma: [Vector3<f64>; 4] = std::array::from_fn(|i| tips0[i] - centroid);
    let grasp = GraspGeometry::new(sigma).expect("the four contact points span a plane");
    let mut mlc = Mlc::new(grasp, MlcConfig::default()).unwrap();
    let gains = MlcGains {
        gamma_h: 1.0,
        gamma_a: 1.0,
        gamma_d: 5.0,
    };

    let palm0 = ha.arm.fk(&w.q_arm) * ha.tool;
    let object0 = palm0 * Isometry3::translation(centroid.x, centroid.y, centroid.z);
    let goal = Isometry3::from_parts(
        Translation3::from(object0.translation.vector + Vector3::new(0.02, -0.015, 0.01)),
        UnitQuaternion::from_scaled_axis(Vector3::new(0.1, 0.15, -0.1)) * object0.rotation,
    );

    let mut e0 = None;
    let mut e_last = f64::NAN;
    let mut worst_grasp: f64 = 0.0;
    let mut worst_speed: f64 = 0.0;
    let mut mlc_out = None;
    let mut t_mlc = 0.0;
    let steps = 2000; // 4 s
    for k in 0..steps {
        let t = k as f64 * DT_LLC;
        let (flange, j_arm) = ha.arm.fk_jacobian(&w.q_arm);
        let palm = flange * ha.tool;
        let tips = tips_in_palm(&ha, &w);
        if k % MLC_EVERY == 0 {
            let out = mlc
                .step(&MlcInput {
                    palm,
                    tips,
                    goal,
                    goal_twist: Vector6::zeros(),
                    gains,
                    dt: DT_LLC * MLC_EVERY as f64,
                })
                .unwrap();
            let e = out.error.norm();
            e0.get_or_insert(e);
            e_last = e;
            mlc_out = Some(out);
            t_mlc = t;
        }
        let out = mlc_out.as_ref().unwrap();
        let age = t - t_mlc;
        // arm LLC, goal brought forward to now
        let arm = arm_llc
            .step(&ArmLlcInput {
                flange,
                jacobian: j_arm,
                goal: integrate_pose(&out.palm_goal, &out.palm_goal_twist, age),
                goal_twist: out.palm_goal_twist,
            })
            .unwrap();
        for i in 0..6 {
            worst_speed = worst_speed.max(arm.qdot[i].abs() / ha.arm.limits()[i].velocity);
        }
        // finger LLCs, palm frame
        for (f, (llc, q)) in finger_llcs.iter().zip(w.q_fingers.iter_mut()).enumerate() {
            let (pose, j) = ha.fingers[f].fk_jacobian(q);
            let fo = llc
                .step(&FingerLlcInput {
                    q: *q,
                    jacobian: j.fixed_rows::<3>(0).into_owned(),
                    tip: pose.translation.vector,
                    tip_ref: out.tip_ref[f] + out.tip_vel_ref[f] * age,
                    tip_vel_ref: out.tip_vel_ref[f],
                })
                .unwrap();
            *q += fo.qdot * DT_LLC;
        }
        w.q_arm += arm.qdot * DT_LLC;
        // grasp kept: mutual distances of the contact points
        for i in 0..4 {
            for j in i + 1..4 {
                let dij = (tips[j] - tips[i]).norm() - grasp.distance(i, j);
                worst_grasp = worst_grasp.max(dij.abs());
            }
        }
    }
    let e0 = e0.unwrap();
    eprintln!(
        "|e| {e0:.4} -> {e_last:.2e} in 4 s; worst mutual-distance error {:.3} mm; worst arm speed ratio {worst_speed:.3}",
        worst_grasp * 1e3
    );
    // gamma_A + gamma_H = 2/s: exp(-8) = 3.4e-4 in 4 s; the LLC lag costs a little
    assert!(e_last < 2e-3 * e0, "object error {e0} -> {e_last}");
    assert!(worst_grasp < 5e-4, "grasp distorted by {worst_grasp} m");
    assert!(worst_speed <= 1.0 + 1e-12);
}
