//! The VLLC on the shipped DIST-Hand tendon maps (`robots/handarm.toml` via handarm-model):
//! the pretension direction agrees with the model's, and a closed loop with the shipped
//! motor model (HS-81MG torque-speed line, tendon load `B^T f`) keeps every tendon taut.

use handarm_control::vllc::{
    JointVector, MotorVector, PidGains, TendonVector, Vllc, VllcGains, VllcInput, VllcParams,
};
use handarm_model::{FingerTendons, HandArm, MotorModel};

fn gains() -> VllcGains {
    VllcGains {
        lambda: 30.0,
        hold_gain: 20.0,
        pid: PidGains {
            // command is a fraction of the supply voltage; no-load speed 9.5 rad/s
            kff: 1.0 / 9.5,
            kp: 0.2,
            ki: 4.0,
            kd: 0.0,
            derivative_filter: 0.002,
            u_max: 1.0,
        },
    }
}

fn params(t: &FingerTendons) -> VllcParams {
    VllcParams::new(t.a, t.b, t.stiffness, t.pretension, gains()).expect("shipped routing")
}

#[test]
fn shipped_pretension_direction_matches_the_model() {
    let hand = HandArm::load_shipped().expect("shipped model loads");
    for t in &hand.tendons {
        let p = params(t);
        assert_eq!(
            p.pretensioned_tendons(),
            [true, true, true, true, false, false]
        );
        let mine = p.pretension_direction();
        let model = &t.pretension_elongation;
        let cos = mine.dot(model) / (mine.norm() * model.norm());
        assert!((cos - 1.0).abs() < 1e-12, "mine {mine} model {model}");
        // moving the motors along the VLLC's pretension direction raises every T1-T4
        // elongation and tension (model's own elongation and tensions) and no joint torque
        // a taut posture (the model floors slack tensions at zero)
        let q = JointVector::new(0.1, 0.2, 0.3, 0.1);
        let alpha = p.motor_per_joint() * q;
        let step = p.pretension_motor_direction() * 1e-4;
        let d = t.elongation(&q, &(alpha + step)) - t.elongation(&q, &alpha);
        for i in 0..4 {
            assert!(d[i] > 0.0, "T{} elongation change {}", i + 1, d[i]);
        }
        assert!(d[4].abs() < 1e-15 && d[5].abs() < 1e-15);
        let df = t.tensions(&q, &(alpha + step)) - t.tensions(&q, &alpha);
        assert!(
            t.joint_torque(&df).amax() < 1e-12,
            "{}",
            t.joint_torque(&df)
        );
        // the motion law is the model's B+ A q_dot
        let qd = JointVector::new(0.3, -0.5, 0.7, 0.2);
        assert!((p.motor_velocity_ref(&qd) - t.motor_velocity(&qd)).amax() < 1e-12);
    }
}

/// Motors at the output shaft: `J w' = stall u - slope w - viscous w + (B^T f)_m`, the
/// tendon tension paying the motor out. Joints follow `q_dot_ref` (the LLC's view). At
/// t = 2.5 s motor 1 slips by 0.05 rad (T1 paid out by 0.4 mm: slack); the pretension law
/// must bring its tension back within 0.5 s while the finger keeps moving.
#[test]
fn shipped_closed_loop_keeps_tendons_taut() {
    let hand = HandArm::load_shipped().expect("shipped model loads");
    let motor: MotorModel = hand.motor;
    let t = &hand.tendons[1];
    let p = params(t);
    let mut vllc = Vllc::new(p.clone()).unwrap();
    let inertia = motor.output_inertia();
    let (dt, sub) = (1e-3, 10);
    let mut q = JointVector::zeros();
    let mut alpha = MotorVector::zeros();
    let mut w = MotorVector::zeros();
    let mut min_tension = f64::INFINITY;
    let mut min_after = f64::INFINITY;
    let mut max_dx = 0.0f64;
    let mut slipped = false;
    for k in 0..5000 {
        let time = k as f64 * dt;
        // rest for 1 s (the PID builds the holding torque), then move every joint
        let qd = if time < 1.0 {
            JointVector::zeros()
        } else {
            let s = (std::f64::consts::TAU * 0.5 * (time - 1.0)).sin();
            JointVector::new(0.3 * s, 0.6 * s, -0.5 * s, 0.4 * s)
        };
        let out = vllc
            .step(
                &VllcInput {
                    q,
                    q_dot_ref: qd,
                    alpha,
                    alpha_dot: w,
                },
                dt,
            )
            .unwrap();
        for _ in 0..sub {
            let h = dt / sub as f64;
            let f = t.tensions(&q, &alpha);
            let load = t.motor_load(&f);
            for m in 0..5 {
                let tau =
                    motor.torque(out.motor_cmd[m], w[m]) - motor.viscous_friction * w[m] + load[m];
                w[m] += tau / inertia * h;
            }
            alpha += w * h;
            q += qd * h;
        }
        if k == 2500 {
            alpha[0] += 0.05;
            slipped = t.tensions(&q, &alpha)[0] == 0.0;
        }
        let f: TendonVector = t.tensions(&q, &alpha);
        if k < 2500 {
            min_tension = min_tension.min(f.min());
            max_dx = max_dx.max(p.elongation(&q, &alpha).amax());
        } else if time >= 3.0 {
            min_after = min_after.min(f.min());
        }
    }
    assert!(slipped, "the disturbance must slacken T1");
    assert!(
        min_after > 0.0,
        "T1 not re-tensioned after the slip (min tension {min_after} N)"
    );
    assert!(
        min_tension > 0.0,
        "a tendon went slack (min tension {min_tension} N)"
    );
    // the tendons stay near their pretensioned rest: within 1 mm
    assert!(max_dx < 1e-3, "max |dx| = {max_dx} m");
}
