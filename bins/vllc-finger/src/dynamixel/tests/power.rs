use super::*;

#[test]
fn the_bus_watchdog_is_armed_after_torque_on() {
    let cfg = cfg();
    let mut hw = finger(&cfg, Servos::new(cfg.ids())).unwrap();
    servos(&mut hw).log.clear();
    hw.enable(0).unwrap();
    let units = vec![(cfg.watchdog_ms / 20) as u8];
    let log = servos(&mut hw).log.clone();
    for id in cfg.ids() {
        let on = log
            .iter()
            .position(|o| *o == Op::Write(id, TORQUE as u16, vec![1]))
            .unwrap_or_else(|| panic!("no torque on of {id}: {log:?}"));
        let armed = log
            .iter()
            .position(|o| *o == Op::Write(id, WATCHDOG as u16, units.clone()))
            .unwrap_or_else(|| panic!("watchdog of {id} not armed: {log:?}"));
        assert!(on < armed, "servo {id}: armed before torque on: {log:?}");
        assert_eq!(
            servos(&mut hw).reg(id, table::BUS_WATCHDOG),
            units[0] as i64
        );
    }
    assert!(
        matches!(log[0], Op::SyncWrite(a, ref z) if a == GOAL as u16 && z.iter().skip(1).step_by(5).all(|&b| b == 0))
    );
}

#[test]
fn a_failed_enable_leaves_every_servo_stopped() {
    let cfg = cfg();
    let mut hw = finger(&cfg, Servos::new(cfg.ids())).unwrap();
    // servo 14 refuses torque on (servos 11-13 have taken it)
    servos(&mut hw).refuse = Some((14, TORQUE as u16));
    let e = hw.enable(0).unwrap_err().to_string();
    servos(&mut hw).refuse = None;
    assert!(e.contains("ID 14"), "{e}");
    for id in cfg.ids() {
        let s = servos(&mut hw);
        assert_eq!(s.reg(id, table::TORQUE_ENABLE), 0, "servo {id}");
        assert_eq!(s.reg(id, table::BUS_WATCHDOG), 0, "servo {id}");
    }
}

/// The ops of the stop: everything after the last cycle's SYNC WRITE.
fn stop_ops(hw: &mut DxlFinger<Servos>) -> Vec<Op> {
    servos(hw).log.clear();
    hw.disable(0).unwrap();
    servos(hw).log.clone()
}

#[test]
fn a_stop_zeroes_the_goals_then_switches_torque_off_and_disarms_the_watchdog() {
    let cfg = cfg();
    let mut hw = finger(&cfg, Servos::new(cfg.ids())).unwrap();
    hw.enable(0).unwrap();
    run(&mut hw, 5, 2.0);
    assert_ne!(servos(&mut hw).reg(11, table::GOAL_VELOCITY), 0);
    let ops = stop_ops(&mut hw);
    let zeros: Vec<u8> = cfg.ids().iter().flat_map(|&i| [i, 0, 0, 0, 0]).collect();
    let mut want = vec![Op::SyncWrite(GOAL as u16, zeros)];
    want.extend(cfg.ids().map(|i| Op::Write(i, TORQUE as u16, vec![0])));
    want.extend(cfg.ids().map(|i| Op::Write(i, WATCHDOG as u16, vec![0])));
    assert_eq!(ops, want);
    for id in cfg.ids() {
        let s = servos(&mut hw);
        assert_eq!(s.reg(id, table::GOAL_VELOCITY), 0);
        assert_eq!(s.reg(id, table::TORQUE_ENABLE), 0);
    }
}

#[test]
fn a_stop_with_on_stop_hold_keeps_torque_on_with_zero_goals() {
    let mut cfg = cfg();
    cfg.on_stop = OnStop::Hold;
    let mut hw = finger(&cfg, Servos::new(cfg.ids())).unwrap();
    hw.enable(0).unwrap();
    run(&mut hw, 5, -2.0);
    let ops = stop_ops(&mut hw);
    assert!(
        matches!(ops[0], Op::SyncWrite(a, _) if a == GOAL as u16),
        "{ops:?}"
    );
    assert!(
        !ops.iter()
            .any(|o| matches!(o, Op::Write(_, a, _) if *a == TORQUE as u16))
    );
    for id in cfg.ids() {
        let s = servos(&mut hw);
        assert_eq!(s.reg(id, table::GOAL_VELOCITY), 0);
        assert_eq!(s.reg(id, table::TORQUE_ENABLE), 1);
        // disarmed: the holding servo does not stop on the watchdog after the process
        assert_eq!(s.reg(id, table::BUS_WATCHDOG), 0);
    }
}

#[test]
fn a_stop_under_signal_interruptions_still_zeroes_and_switches_off_every_servo() {
    let cfg = cfg();
    let mut hw = finger(&cfg, Servos::new(cfg.ids())).unwrap();
    hw.enable(0).unwrap();
    run(&mut hw, 5, 2.0);
    // from now on every third port call is interrupted (a signal storm during the stop)
    servos(&mut hw).interrupt_every = 3;
    hw.disable(0).unwrap();
    for id in cfg.ids() {
        let s = servos(&mut hw);
        assert_eq!(s.reg(id, table::GOAL_VELOCITY), 0, "servo {id}");
        assert_eq!(s.reg(id, table::TORQUE_ENABLE), 0, "servo {id}");
    }
    assert!(hw.bus.counters().interrupted > 0);
    assert!(hw.counts().servo.iter().all(|s| s.total() == 0));
}

#[test]
fn a_watchdog_expired_in_a_host_stall_is_cleared_and_armed_again() {
    let mut cfg = cfg();
    cfg.watchdog_ms = 20;
    let mut hw = finger(&cfg, Servos::new(cfg.ids())).unwrap();
    hw.enable(0).unwrap();
    run(&mut hw, 3, 2.0);
    // the host stalls for twice the watchdog period: the servos stop
    std::thread::sleep(Duration::from_millis(40));
    run(&mut hw, 3, 2.0);
    for id in cfg.ids() {
        let s = servos(&mut hw);
        assert_eq!(s.reg(id, table::BUS_WATCHDOG), 1, "servo {id} armed again");
        assert_ne!(
            s.reg(id, table::GOAL_VELOCITY),
            0,
            "servo {id} takes goals again"
        );
    }
    assert_eq!(hw.watchdog_trips, 1);
    assert!(hw.stats_json().contains("\"watchdog_trips\": 1"));
}
