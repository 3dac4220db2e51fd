use super::*;

fn loaded(
    torque_per_amp_nm: Option<f64>,
    full_load_torque_nm: Option<f64>,
) -> LoadedEstimateConfig {
    LoadedEstimateConfig {
        torque_per_amp_nm,
        full_load_torque_nm,
        load_filter_s: 0.01,
        coulomb_velocity_radps: 0.05,
        motor_acceleration_noise: 0.01,
    }
}

#[test]
fn present_current_becomes_the_motor_torque_by_the_configured_torque_per_amp() {
    let cfg = cfg();
    let mut s = Servos::new(cfg.ids());
    let units = [100i64, -50, 0, 1193, -7];
    for (m, id) in cfg.ids().into_iter().enumerate() {
        s.set(id, table::PRESENT_CURRENT, units[m]);
    }
    let scale = EffortScale::new(Model::Xm430W210, &loaded(Some(1.5), None), "f.toml").unwrap();
    let mut hw = finger(&cfg, s).unwrap().with_effort(scale);
    let r = read_one(&mut hw, 0);
    let e = r.motor_effort.expect("the effort is read");
    for m in 0..MOTORS {
        let d = cfg.servos[m].direction as f64;
        // XM430: 2.69 mA per unit (e-manual, XM430-W210, "Present Current(126)")
        let want = d * units[m] as f64 * 2.69e-3 * 1.5;
        assert!(
            (e[m] - want).abs() < 1e-12,
            "motor {}: {} N m, want {want}",
            m + 1,
            e[m]
        );
    }
    assert_eq!(hw.efforts(), Some(&e));
}

#[test]
fn present_load_of_an_xl430_becomes_the_motor_torque_by_the_full_load_torque() {
    let mut cfg = cfg();
    cfg.model = Model::Xl430W250;
    let mut s = Servos::of_model(cfg.ids(), Model::Xl430W250);
    let per_mille = [250i64, -1000, 0, 10, 999];
    for (m, id) in cfg.ids().into_iter().enumerate() {
        s.set(id, table::PRESENT_LOAD, per_mille[m]);
    }
    let scale =
        EffortScale::new(Model::Xl430W250, &loaded(Some(9.0), Some(1.4)), "f.toml").unwrap();
    let mut hw = finger(&cfg, s).unwrap().with_effort(scale);
    let e = read_one(&mut hw, 0).motor_effort.unwrap();
    for m in 0..MOTORS {
        let d = cfg.servos[m].direction as f64;
        // XL430: 0.1 % of the maximum torque per unit (e-manual, XL430-W250,
        // "Present Load(126)"); the torque per amp is not used
        let want = d * per_mille[m] as f64 * 1e-3 * 1.4;
        assert!(
            (e[m] - want).abs() < 1e-12,
            "motor {}: {} N m, want {want}",
            m + 1,
            e[m]
        );
    }
}

#[test]
fn a_missing_effort_scale_names_the_field_the_servo_model_needs_and_the_file() {
    let e = EffortScale::new(Model::Xm430W350, &loaded(None, Some(1.4)), "dxl.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("dxl.toml")
            && e.contains("`hardware.loaded_estimate.torque_per_amp_nm` not set")
            && e.contains("Present Current")
            && !e.contains("NaN"),
        "{e}"
    );
    let e = EffortScale::new(Model::Xl430W250, &loaded(Some(1.3), None), "dxl.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("hardware.loaded_estimate.full_load_torque_nm") && e.contains("Present Load"),
        "{e}"
    );
}

#[test]
fn without_an_effort_scale_the_readings_carry_no_effort_and_the_raw_angles() {
    let cfg = cfg();
    let mut s = Servos::new(cfg.ids());
    for (m, id) in cfg.ids().into_iter().enumerate() {
        s.set(id, table::PRESENT_CURRENT, 300);
        s.set(id, table::PRESENT_POSITION, 2048 + 10 * m as i64);
        s.set(id, table::PRESENT_VELOCITY, 3);
    }
    let mut hw = finger(&cfg, s).unwrap();
    let r = read_one(&mut hw, 0);
    assert_eq!(r.motor_effort, None);
    assert_eq!(hw.efforts(), None);
    for m in 0..MOTORS {
        let d = cfg.servos[m].direction as f64;
        assert_eq!(r.motor_angles[m], d * table::ticks_to_rad(10 * m as i32));
        assert_eq!(r.motor_velocities[m], d * table::velocity_to_radps(3));
    }
}

#[test]
fn with_the_observer_a_turning_motor_is_read_finer_than_the_registers() {
    let cfg = cfg();
    let s = Servos::new(cfg.ids());
    let mut hw = finger(&cfg, s).unwrap().with_observer(0.01, None).unwrap();
    // motor 1 swings slowly over a few ticks (the tendon load changing), both registers
    // rounded to their steps
    let step = table::ticks_to_rad(1);
    let id = cfg.ids()[0];
    let (mut raw_sq, mut obs_sq, mut raw_w_sq, mut obs_w_sq) = (0.0, 0.0, 0.0, 0.0);
    let mut t_ns = handarm_runtime::monotonic_ns();
    let mut health = Health::new();
    let n = 4000u64;
    for k in 0..n {
        let t = k as f64 * 1e-3;
        let (a, f) = (6.3 * step, 0.4);
        let truth = a * (std::f64::consts::TAU * f * t).sin();
        let w = a * std::f64::consts::TAU * f * (std::f64::consts::TAU * f * t).cos();
        let (ticks, units) = (table::rad_to_ticks(truth), table::radps_to_velocity(w));
        let srv = servos(&mut hw);
        srv.set(id, table::PRESENT_POSITION, 2048 + i64::from(ticks));
        srv.set(id, table::PRESENT_VELOCITY, i64::from(units));
        t_ns += 1_000_000;
        let tk = Tick {
            k,
            t_ns,
            dt_ns: 1_000_000,
            mode: ClockMode::Realtime,
        };
        let r = hw.read(&tk, &mut health).unwrap().unwrap();
        let (raw, raw_w) = (table::ticks_to_rad(ticks), table::velocity_to_radps(units));
        // never more than half a step from what the registers say
        assert!((r.motor_angles[0] - raw).abs() <= step / 2.0 + 1e-12);
        assert!((r.motor_velocities[0] - raw_w).abs() <= table::velocity_to_radps(1) / 2.0 + 1e-12);
        if k >= 1000 {
            raw_sq += (raw - truth).powi(2);
            obs_sq += (r.motor_angles[0] - truth).powi(2);
            raw_w_sq += (raw_w - w).powi(2);
            obs_w_sq += (r.motor_velocities[0] - w).powi(2);
        }
    }
    let (raw, obs) = (raw_sq.sqrt(), obs_sq.sqrt());
    assert!(
        obs < 0.7 * raw,
        "angle: observer rms {obs}, registers {raw}"
    );
    let (raw_w, obs_w) = (raw_w_sq.sqrt(), obs_w_sq.sqrt());
    assert!(
        obs_w < raw_w,
        "velocity: observer rms {obs_w}, registers {raw_w}"
    );
}
