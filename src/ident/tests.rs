//! Logs of machines with known parameters, read through noisy sensors: `identify` recovers
//! the dead time within one control step, lags within 15 %, the deadband within 0.01, the
//! speeds within 3 % and the links within 1 cm.

use super::*;
use crate::sim::SensorParams;
use log::Segment;

const DT: f64 = 0.05;

fn log_of(exc: &ExcavatorParams, act: &ActuatorParams, sensor: &SensorParams) -> Log {
    // designed on the nominal machine, as a user would before knowing theirs
    let u = excite::commands(&ExcavatorParams::default(), &ActuatorParams::default(), DT);
    let q0 = exc.inverse_vertical(&nalgebra::Vector3::new(6.0, 0.0, 1.0)).unwrap();
    excite::answer(exc, act, sensor, DT, q0, &u, 7)
}

fn assert_recovers(exc: &ExcavatorParams, act: &ActuatorParams, sensor: &SensorParams) -> Report {
    let rep = identify("test.csv", &log_of(exc, act, sensor), sensor.delay_s).unwrap();
    let (e, a) = (&rep.excavator, &rep.actuator);
    let rel = |got: f64, want: f64, tol: f64, what: &str| {
        assert!((got / want - 1.0).abs() <= tol, "{what}: got {got}, want {want}\n{}", rep.table());
    };
    assert!((a.dead_time(1) - act.dead_time(1)).abs() <= DT, "dead time {} vs {}", a.dead_time(1), act.dead_time(1));
    rel(a.lag(1), act.lag(1), 0.15, "lag_s");
    rel(a.swing_lag_s, act.swing_lag_s, 0.15, "swing_lag_s");
    assert!(
        (a.deadband.of(1) - act.deadband.of(1)).abs() <= 0.01,
        "deadband {} vs {}\n{}",
        a.deadband.of(1),
        act.deadband.of(1),
        rep.table()
    );
    let k = (a.valve_exponent, act.valve_exponent);
    assert!((k.0 - k.1).abs() <= 0.05 && (k.0 == 1.0) == (k.1 == 1.0), "valve exponent {k:?}\n{}", rep.table());
    for (j, name) in JOINT_NAMES.iter().enumerate() {
        let (gp, gn) = e.speed_limits(j);
        let (wp, wn) = exc.speed_limits(j);
        rel(gp, wp, 0.03, &format!("{name} speed +"));
        rel(gn, wn, 0.03, &format!("{name} speed -"));
    }
    for (got, want, what) in
        [(e.boom_m, exc.boom_m, "boom_m"), (e.arm_m, exc.arm_m, "arm_m"), (e.bucket_m, exc.bucket_m, "bucket_m")]
    {
        assert!((got - want).abs() < 0.01, "{what}: {got} vs {want}");
    }
    rep
}

#[test]
fn nominal_machine_through_noisy_sensors_is_recovered() {
    let sensor = SensorParams { joint_noise_rad: 0.001, tip_noise_m: 0.01, delay_s: 0.0 };
    let rep = assert_recovers(&ExcavatorParams::default(), &ActuatorParams::default(), &sensor);
    assert!(rep.notes.is_empty(), "{:?}", rep.notes);
    // the file reads back as a config section by section
    let text = rep.machine_toml("test.csv");
    let back: toml::Table = toml::from_str(&text).unwrap();
    let exc: ExcavatorParams = back["excavator"].clone().try_into().unwrap();
    assert!((exc.arm_m - rep.excavator.arm_m).abs() < 1e-3);
}

#[test]
fn worn_long_reach_machine_is_recovered() {
    let d = ExcavatorParams::default();
    let exc = ExcavatorParams {
        arm_m: d.arm_m * 1.07,
        boom_m: d.boom_m * 1.03,
        swing_speed_rad_s: d.swing_speed_rad_s * 0.85,
        boom_raise_speed_rad_s: d.boom_raise_speed_rad_s * 0.85,
        boom_lower_speed_rad_s: d.boom_lower_speed_rad_s * 0.8,
        arm_speed_rad_s: d.arm_speed_rad_s * 0.9,
        arm_speed_ratio_negative: 0.75,
        bucket_speed_rad_s: d.bucket_speed_rad_s * 0.85,
        ..d
    };
    let act = ActuatorParams {
        dead_time_s: 0.35.into(),
        lag_s: 0.28.into(),
        swing_lag_s: 0.6,
        deadband: 0.09.into(),
        ..Default::default()
    };
    assert_recovers(&exc, &act, &SensorParams { joint_noise_rad: 0.001, tip_noise_m: 0.005, delay_s: 0.0 });
    // readings one period late: the latency given, the rest is the dead time
    assert_recovers(&exc, &act, &SensorParams { joint_noise_rad: 0.001, tip_noise_m: 0.005, delay_s: 0.05 });
}

#[test]
fn lively_machine_is_recovered() {
    let d = ExcavatorParams::default();
    let exc = ExcavatorParams {
        swing_speed_rad_s: d.swing_speed_rad_s * 1.25,
        boom_raise_speed_rad_s: d.boom_raise_speed_rad_s * 1.25,
        boom_lower_speed_rad_s: d.boom_lower_speed_rad_s * 1.25,
        arm_speed_rad_s: d.arm_speed_rad_s * 1.25,
        bucket_speed_rad_s: d.bucket_speed_rad_s * 1.25,
        bucket_speed_ratio_negative: 1.2,
        ..d
    };
    let act = ActuatorParams {
        dead_time_s: 0.08.into(),
        lag_s: 0.08.into(),
        swing_lag_s: 0.18,
        deadband: 0.02.into(),
        ..Default::default()
    };
    assert_recovers(&exc, &act, &SensorParams { joint_noise_rad: 0.0005, tip_noise_m: 0.0, delay_s: 0.0 });
}

/// A progressive valve (outside the first-order class, inside the fit's): its exponent is
/// kept, and the deadband and speeds come back with it; the file says so.
#[test]
fn progressive_valve_is_recovered() {
    let act = ActuatorParams {
        dead_time_s: 0.2.into(),
        lag_s: 0.25.into(),
        swing_lag_s: 0.45,
        deadband: 0.07.into(),
        valve_exponent: 1.6,
        ..Default::default()
    };
    let rep = assert_recovers(
        &ExcavatorParams::default(),
        &act,
        &SensorParams { joint_noise_rad: 0.001, ..Default::default() },
    );
    assert!(rep.machine_toml("test.csv").contains("\nvalve_exponent = 1."), "{}", rep.machine_toml("test.csv"));
}

#[test]
fn short_or_motionless_logs_are_refused_naming_the_joint() {
    let mut log = log_of(&ExcavatorParams::default(), &ActuatorParams::default(), &SensorParams::default());
    let err = |log: &Log| identify("l.csv", log, 0.0).unwrap_err().to_string();
    let mut short = log.clone();
    let s = &log.segments[0];
    short.segments[0] =
        Segment { t_s: s.t_s[..200].to_vec(), u: s.u[..200].to_vec(), q: s.q[..200].to_vec(), tip: vec![] };
    let seg = &mut log.segments[0];
    assert!(err(&short).contains("holds 10.0 s"), "{}", err(&short));
    let q_arm0 = seg.q[0][2];
    seg.q.iter_mut().for_each(|q| q[2] = q_arm0);
    seg.u.iter_mut().for_each(|u| u[2] = 0.0);
    let e = err(&log);
    assert!(e.contains("l.csv: arm: the joint moves 0.000 rad"), "{e}");
}
