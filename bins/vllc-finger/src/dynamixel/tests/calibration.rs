use super::*;

#[test]
fn the_first_reading_puts_each_motor_within_half_a_turn_of_its_zero_and_keeps_the_turns() {
    let mut cfg = cfg();
    // the calibration found each zero some whole turns away from where the servos,
    // after a power cycle, count from ([0, 4096) ticks): zero_ticks = 2048 + k 4096,
    // the servo at 2048 + a small offset (within half a turn)
    let turns = [-2i32, -1, 0, 1, 3];
    let small = [37i32, -1500, 0, 2000, -2047];
    for (servo, k) in cfg.servos.iter_mut().zip(turns) {
        servo.zero_ticks = 2048 + k * TICKS_PER_TURN;
    }
    let mut s = Servos::new(cfg.ids());
    for (m, id) in cfg.ids().into_iter().enumerate() {
        s.set(id, table::PRESENT_POSITION, i64::from(2048 + small[m]));
    }
    let mut hw = finger(&cfg, s).unwrap();
    let r = read_one(&mut hw, 0);
    for (m, off) in small.into_iter().enumerate() {
        let d = cfg.servos[m].direction as f64;
        let want = d * table::ticks_to_rad(off);
        assert!(
            (r.motor_angles[m] - want).abs() < 1e-12,
            "motor {}: {} rad, want {want}",
            m + 1,
            r.motor_angles[m]
        );
    }
    assert_eq!(hw.turns_applied(), turns);
    // velocity mode counts turns from then on: a motor that turns on past half a turn
    // from its zero keeps its angle, the offset is not chosen again
    let id = cfg.ids()[1];
    let moved = 2048 + small[1] - 3000;
    servos(&mut hw).set(id, table::PRESENT_POSITION, i64::from(moved));
    let r = read_one(&mut hw, 1);
    let d = cfg.servos[1].direction as f64;
    let want = d * table::ticks_to_rad(small[1] - 3000);
    assert!(
        (r.motor_angles[1] - want).abs() < 1e-12,
        "{}",
        r.motor_angles[1]
    );
    assert_eq!(hw.turns_applied(), turns);
}

#[test]
fn a_servo_that_answers_late_is_calibrated_at_its_own_first_reading() {
    let mut cfg = cfg();
    cfg.servos[2].zero_ticks = 2048 - 2 * TICKS_PER_TURN;
    let id = cfg.ids()[2];
    let mut s = Servos::new(cfg.ids());
    s.set(id, table::PRESENT_POSITION, 2100);
    s.silent = Some(id);
    let mut hw = finger(&cfg, s).unwrap();
    let mut health = Health::new();
    // its reply is lost: no reading yet, and no turns chosen for it
    assert!(hw.read(&tick(0), &mut health).unwrap().is_none());
    assert_eq!(hw.turns_applied(), [0; MOTORS]);
    servos(&mut hw).silent = None;
    let r = read_one(&mut hw, 1);
    assert_eq!(hw.turns_applied()[2], -2);
    let d = cfg.servos[2].direction as f64;
    assert!((r.motor_angles[2] - d * table::ticks_to_rad(52)).abs() < 1e-12);
}
