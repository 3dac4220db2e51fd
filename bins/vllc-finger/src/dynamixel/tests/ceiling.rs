use super::*;

#[test]
fn the_demand_is_u_max_times_the_stall_torque_on_each_motors_pulley() {
    let d = demand();
    let model = HandArm::load_shipped().unwrap();
    let config = Config::load(&vllc_config()).unwrap();
    let want = config.law.pid.u_max * model.motor.stall_torque;
    assert_eq!(d.torque_nm(), want);
    // the thesis's motor/tendon table: M1 T1, M2 T4, M3 T3, M4 T2, M5 T5 and T6
    let names: Vec<&str> = d.tendons.iter().map(|t| t.0.as_str()).collect();
    assert_eq!(names, ["T1", "T4", "T3", "T2", "T5/T6"]);
    for m in 0..MOTORS {
        let arm = model.tendons[1].b.column(m).amax();
        assert_eq!(d.tendons[m].1, arm);
        assert_eq!(d.tension_n(m, want), want / arm);
    }
    assert!(d.torque_per_amp_nm.is_some(), "the shipped config sets it");
}

#[test]
fn the_shipped_servos_and_config_pass_the_torque_check() {
    let cfg = cfg();
    let d = demand();
    let hw = checked(&cfg, Servos::new(cfg.ids()), &d).unwrap();
    // power-on Current Limit 1193 x 2.69 mA (e-manual, XM430-W210, "Current Limit(38)")
    let k = d.torque_per_amp_nm.unwrap();
    for (m, t) in hw.ceiling_torques_nm().into_iter().enumerate() {
        let t = t.expect("checked");
        assert!(
            (t - 1193.0 * 2.69e-3 * k).abs() < 1e-12,
            "motor {}: {t}",
            m + 1
        );
        assert!(t >= d.torque_nm(), "motor {}: {t} N m", m + 1);
    }
    assert!(hw.ceilings().iter().all(|c| c.pwm_limit == 885));
    assert!(hw.ceilings().iter().all(|c| c.current_limit == Some(1193)));
}

#[test]
fn a_current_limit_below_the_vllcs_torque_is_refused_with_torque_off() {
    let cfg = cfg();
    let d = demand();
    let k = d.torque_per_amp_nm.unwrap();
    // the least Current Limit that gives the demand, and one unit below it
    let need = (d.torque_nm() / k / 2.69e-3).ceil() as i64;
    let mut s = Servos::new(cfg.ids());
    s.set(13, table::CURRENT_LIMIT, need - 1);
    s.set(12, table::TORQUE_ENABLE, 1); // left on by an earlier run
    let e = start_lent(&cfg, &mut s, Some(&d)).unwrap_err();
    let amps = (need - 1) as f64 * 2.69e-3;
    let got = amps * k;
    for part in [
        bus_file().display().to_string(),
        "servo ID 13 (motor 3, tendon T3)".to_owned(),
        format!("Current Limit (38) is {} ({amps:.3} A)", need - 1),
        format!("{got:.4} N m at {k:.4} N m/A"),
        format!("{:.2} N on T3", got / 0.008),
        format!("the VLLC may command {:.4} N m", d.torque_nm()),
        format!("{:.2} N on T3", d.torque_nm() / 0.008),
        vllc_config().display().to_string(),
        format!("at least {need} "),
    ] {
        assert!(e.contains(&part), "{part:?} not in: {e}");
    }
    // torque is off on every servo, and was never switched on
    torque_off_everywhere(&cfg, &mut s);
    // at the least value it starts
    let mut s = Servos::new(cfg.ids());
    s.set(13, table::CURRENT_LIMIT, need);
    checked(&cfg, s, &d).unwrap();
}

/// The fake servos lent to a bus, so a test reads them after a start that consumed the
/// bus (a refused one).
impl Port for &mut Servos {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).send(bytes)
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        (**self).recv(buf, timeout)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        (**self).discard_input()
    }
}

/// A start of `servos` (lent) against `demand`: its error, or what it checked.
fn start_lent(
    cfg: &BusConfig,
    servos: &mut Servos,
    demand: Option<&TorqueDemand>,
) -> Result<[Option<f64>; MOTORS], String> {
    let bus = Bus::new(servos, cfg);
    DxlFinger::start_file(1, bus, cfg, Some(&bus_file()), None, demand)
        .map(|hw| hw.ceiling_torques_nm())
        .map_err(|e| e.to_string())
}

fn torque_off_everywhere(cfg: &BusConfig, servos: &mut Servos) {
    for id in cfg.ids() {
        assert_eq!(servos.reg(id, table::TORQUE_ENABLE), 0, "servo {id}");
        assert!(
            !servos
                .log
                .iter()
                .any(|o| *o == Op::Write(id, TORQUE as u16, vec![1])),
            "servo {id} was switched on"
        );
    }
}

fn xl430() -> BusConfig {
    let mut cfg = cfg();
    cfg.model = Model::Xl430W250;
    cfg
}

#[test]
fn a_pwm_limit_of_zero_is_refused_on_every_model_even_without_a_demand() {
    for cfg in [cfg(), xl430()] {
        let mut s = Servos::of_model(cfg.ids(), cfg.model);
        s.set(14, table::PWM_LIMIT, 0);
        let e = start_lent(&cfg, &mut s, None).unwrap_err();
        assert!(
            e.contains(&bus_file().display().to_string())
                && e.contains("servo ID 14 (motor 4)")
                && e.contains("PWM Limit (36) is 0")
                && e.contains("cannot move"),
            "{}: {e}",
            cfg.model
        );
        torque_off_everywhere(&cfg, &mut s);
    }
}

#[test]
fn a_pwm_limit_too_small_to_overcome_the_motors_friction_is_refused() {
    // XL430 without its full-load torque: the robot's motor at that share of its duty
    let cfg = xl430();
    let mut d = demand();
    d.full_load_torque_nm = None;
    let share = d.coulomb_friction_nm / d.stall_torque_nm;
    let below = (share * table::PWM_FULL_SCALE).floor() as i64;
    let mut s = Servos::of_model(cfg.ids(), cfg.model);
    s.set(11, table::PWM_LIMIT, below);
    let e = start_lent(&cfg, &mut s, Some(&d)).unwrap_err();
    assert!(
        e.contains("servo ID 11 (motor 1)")
            && e.contains(&format!("PWM Limit (36) is {below}"))
            && e.contains("Coulomb friction")
            && e.contains("cannot move"),
        "{e}"
    );
    torque_off_everywhere(&cfg, &mut s);
    // one unit above, the servo can move (its ceiling not checked: no full-load torque)
    let mut s = Servos::of_model(cfg.ids(), cfg.model);
    s.set(11, table::PWM_LIMIT, below + 1);
    assert_eq!(start_lent(&cfg, &mut s, Some(&d)).unwrap(), [None; MOTORS]);
}

#[test]
fn an_xl430_pwm_limit_below_the_vllcs_torque_is_refused_by_its_full_load_torque() {
    let cfg = xl430();
    let mut d = demand();
    // an XL430 of 0.5 N m at 100 %: half the PWM range gives the VLLC's 0.25 N m
    d.full_load_torque_nm = Some(0.5);
    let need = (d.torque_nm() / 0.5 * table::PWM_FULL_SCALE).ceil() as i64;
    let mut s = Servos::of_model(cfg.ids(), cfg.model);
    s.set(15, table::PWM_LIMIT, need - 1);
    let e = start_lent(&cfg, &mut s, Some(&d)).unwrap_err();
    let got = (need - 1) as f64 / table::PWM_FULL_SCALE * 0.5;
    for part in [
        "servo ID 15 (motor 5, tendon T5/T6)".to_owned(),
        format!("PWM Limit (36) is {} (", need - 1),
        format!("{got:.4} N m of 0.5 N m at 100 %"),
        format!("{:.2} N on T5/T6", got / 0.008),
        format!("the VLLC may command {:.4} N m", d.torque_nm()),
        format!("at least {need} "),
        "full_load_torque_nm".to_owned(),
    ] {
        assert!(e.contains(&part), "{part:?} not in: {e}");
    }
    assert!(!e.contains("Current Limit"), "{e}");
    torque_off_everywhere(&cfg, &mut s);
    let mut s = Servos::of_model(cfg.ids(), cfg.model);
    s.set(15, table::PWM_LIMIT, need);
    let t = start_lent(&cfg, &mut s, Some(&d)).unwrap();
    assert!(
        t.iter().all(|t| t.is_some_and(|t| t >= d.torque_nm())),
        "{t:?}"
    );
}

#[test]
fn without_torque_per_amp_the_current_limit_is_read_but_not_checked() {
    let cfg = cfg();
    let mut d = demand();
    d.torque_per_amp_nm = None;
    let mut s = Servos::new(cfg.ids());
    s.set(12, table::CURRENT_LIMIT, 1);
    let lent = &mut s;
    let hw = DxlFinger::start_file(
        1,
        Bus::new(lent, &cfg),
        &cfg,
        Some(&bus_file()),
        None,
        Some(&d),
    )
    .unwrap();
    assert_eq!(hw.ceiling_torques_nm(), [None; MOTORS]);
    assert_eq!(hw.ceilings()[1].current_limit, Some(1));
}

#[test]
fn in_pwm_mode_the_goal_pwm_is_clamped_to_the_pwm_limit() {
    let mut cfg = cfg();
    cfg.mode = OperatingModeConfig::Pwm;
    let mut s = Servos::new(cfg.ids());
    s.set(11, table::PWM_LIMIT, 300);
    let mut hw = checked(&cfg, s, &demand()).unwrap();
    hw.enable(0).unwrap();
    let mut health = Health::new();
    let mut cmd = MotorCommand::zero();
    cmd.duty = MotorVector::repeat(0.9);
    for k in 0..3 {
        let t = tick(k);
        hw.read(&t, &mut health).unwrap();
        hw.write(&t, &cmd, &mut health).unwrap();
    }
    let want = table::duty_to_pwm(0.9) as i64;
    for (m, id) in cfg.ids().into_iter().enumerate() {
        let d = cfg.servos[m].direction as i64;
        let goal = servos(&mut hw).reg(id, table::GOAL_PWM);
        let lim = if id == 11 { 300 } else { want };
        assert_eq!(goal, d * lim, "servo {id}");
    }
}
