use super::*;

#[test]
fn start_up_clears_a_stale_watchdog_verifies_the_mode_and_clamps_to_the_servo_limit() {
    let cfg = cfg();
    let mut s = Servos::new(cfg.ids());
    // servo 13's watchdog expired when an earlier vllc-finger died
    s.table(13)[WATCHDOG] = table::BUS_WATCHDOG_ERROR;
    let mut hw = finger(&cfg, s).unwrap();
    let limit = table::velocity_to_radps(330);
    assert!(limit < cfg.velocity_limit_radps);
    assert_eq!(hw.velocity_limit, [limit; MOTORS]);
    for id in cfg.ids() {
        let s = servos(&mut hw);
        assert_eq!(s.reg(id, table::BUS_WATCHDOG), 0, "servo {id}");
        assert_eq!(
            s.reg(id, table::OPERATING_MODE),
            OperatingMode::Velocity as i64
        );
        assert_eq!(s.reg(id, table::RETURN_DELAY_TIME), 0);
        assert_eq!(s.reg(id, table::VELOCITY_LIMIT), 330, "not written");
    }
    hw.enable(0).unwrap();
    // a goal far above the limit is sent at the servo's limit, not refused
    run(&mut hw, 3, 20.0);
    for (m, id) in cfg.ids().into_iter().enumerate() {
        let d = cfg.servos[m].direction as i64;
        assert_eq!(servos(&mut hw).reg(id, table::GOAL_VELOCITY), 330 * d);
    }
}

#[test]
fn write_velocity_limit_writes_the_bus_files_limit_into_the_servos() {
    let mut cfg = cfg();
    cfg.write_velocity_limit = true;
    let mut hw = finger(&cfg, Servos::new(cfg.ids())).unwrap();
    let want = table::radps_to_velocity(cfg.velocity_limit_radps) as i64;
    assert!(want > 330);
    for id in cfg.ids() {
        // an EEPROM register: the fake refuses it with torque on, so it went with torque off
        assert_eq!(servos(&mut hw).reg(id, table::VELOCITY_LIMIT), want);
    }
    // the limit as the servo holds it (rounded to its units), at most the bus file's
    let held = table::velocity_to_radps(want as i32);
    assert!(held <= cfg.velocity_limit_radps);
    assert_eq!(hw.velocity_limit, [held; MOTORS]);
}

#[test]
fn a_servo_of_another_model_is_refused_naming_the_bus_file_the_id_and_both_models() {
    let cfg = cfg();
    let mut s = Servos::new(cfg.ids());
    s.table(14)[..2].copy_from_slice(&Model::Xl430W250.number().to_le_bytes());
    let e = finger(&cfg, s).unwrap_err().to_string();
    for part in [
        bus_file().display().to_string().as_str(),
        "servo ID 14 (motor 4)",
        "1060 (XL430-W250)",
        "XM430-W210",
        "1030",
    ] {
        assert!(e.contains(part), "{part:?} not in: {e}");
    }
}

#[test]
fn an_operating_mode_that_does_not_take_is_refused() {
    let cfg = cfg();
    let mut s = Servos::new(cfg.ids());
    s.mode_sticks = false;
    let e = finger(&cfg, s).unwrap_err().to_string();
    assert!(
        e.contains("servo ID 11") && e.contains("Operating Mode reads 3 after 1"),
        "{e}"
    );
}
