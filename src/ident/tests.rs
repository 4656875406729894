//! Logs of machines with known parameters, read through noisy sensors: `identify` recovers
//! the dead time within one control step, lags within 15 %, the deadband within 0.01, the
//! speeds within 3 % and the links within 1 cm.

use super::*;
use crate::sim::angle_gain::AngleGains;
use crate::sim::learned::Learned;
use crate::sim::{Excavator, Machine, SensorParams};
use log::Segment;
use std::sync::Arc;

const DT: f64 = 0.05;

fn log_of(exc: &ExcavatorParams, act: &ActuatorParams, sensor: &SensorParams) -> Log {
    // designed on the nominal machine, as a user would before knowing theirs
    let u = excite::commands(&ExcavatorParams::default(), &ActuatorParams::default(), DT, 0).unwrap();
    let q0 = exc.inverse_vertical(&nalgebra::Vector3::new(6.0, 0.0, 1.0)).unwrap();
    excite::answer(exc, act, sensor, DT, q0, &u, 7)
}

fn assert_recovers(exc: &ExcavatorParams, act: &ActuatorParams, sensor: &SensorParams) -> Report {
    let rep =
        identify("test.csv", &log_of(exc, act, sensor), sensor.delay_s, &Machine::default(), "nominal", false).unwrap();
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
    let err = |log: &Log| identify("l.csv", log, 0.0, &Machine::default(), "nominal", false).unwrap_err().to_string();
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

/// Held commands at every twentieth of the stroke from 0.3 out, then back until the joint is
/// where it started, all joints at once in different orders (so that the pump is shared in
/// many combinations), from rest at the home pose.
/// A staircase of commands on the joints `on` (the others at rest and not logged).
fn staircase_log(m: &Machine, seed: u64, on: [bool; N_JOINTS]) -> Log {
    let levels: Vec<f64> = (6..=20).map(|k| k as f64 * 0.05).collect();
    let q0 = m.excavator.inverse_vertical(&nalgebra::Vector3::new(6.0, 0.0, 1.0)).unwrap();
    let mut plant = m.plant(DT);
    plant.reset(q0);
    let mut u: Vec<[f64; N_JOINTS]> = Vec::new();
    let run = |cmd: &dyn Fn(&Excavator) -> [f64; N_JOINTS], steps: usize, p: &mut Excavator, u: &mut Vec<_>| {
        for _ in 0..steps {
            let c = cmd(p);
            p.step(&c);
            u.push(c);
        }
    };
    for rep in 0..4 {
        for i in 0..levels.len() {
            // joint j takes level (i·c_j + 3·rep) mod n, c_j prime to n: every level once per pass
            let c = [1, 2, 4, 7];
            let a: [f64; N_JOINTS] =
                std::array::from_fn(|j| if on[j] { levels[(i * c[j] + rep * 3) % levels.len()] } else { 0.0 });
            let start = *plant.q();
            run(&|_| a, (0.8 / DT) as usize, &mut plant, &mut u);
            run(&|_| [0.0; N_JOINTS], 10, &mut plant, &mut u);
            // back, each joint until what is in flight takes it to its start (at most 3 s)
            let back = |p: &Excavator| {
                std::array::from_fn(|j| {
                    let coast = p.qdot()[j].abs() * m.preview_s(j);
                    if p.q()[j] - start[j] > coast { -a[j] } else { 0.0 }
                })
            };
            run(&back, (3.0 / DT) as usize, &mut plant, &mut u);
            run(&|_| [0.0; N_JOINTS], 10, &mut plant, &mut u);
        }
    }
    let mut log = excite::answer(&m.excavator, &m.actuator, &m.sensor, DT, q0, &u, seed);
    log.joints = on;
    Log::parse("staircase.csv", &log.to_csv()).unwrap()
}

/// The hydraulic class recovers a machine of it (logged_like: S-shaped tables, per-joint dead
/// times and lags, a shared pump, the boom's load) from a noisy log: each joint's dead time
/// within a sub-step of a period, its lag within 15 %, its valve curve within 3 % of its
/// speed limit wherever the log commands it; and the file free-runs a second log of almost
/// five minutes to ≥ 85 % (measured: 89 / 96 / 91 / 95).
#[test]
fn hydraulic_machine_is_recovered() {
    let text = include_str!("../../configs/machines/logged_like.toml");
    let mut m: Machine = toml::from_str(text).unwrap();
    m.sensor = SensorParams { joint_noise_rad: 0.0005, tip_noise_m: 0.005, delay_s: 0.0 };
    let lg = staircase_log(&m, 3, [true; N_JOINTS]);
    let rep = identify("test.csv", &lg, 0.0, &Machine::default(), "nominal", false).unwrap();
    assert_eq!(rep.class, "hydraulic", "{}", rep.table());
    let a = &rep.actuator;
    for j in 0..N_JOINTS {
        let name = JOINT_NAMES[j];
        let (dt, want) = (a.dead_time(j), m.actuator.dead_time(j));
        assert!((dt - want).abs() <= DT, "{name} dead time {dt} vs {want}\n{}", rep.table());
        let (lag, want) = (a.lag(j), m.actuator.lag(j));
        assert!((lag / want - 1.0).abs() <= 0.15, "{name} lag {lag} vs {want}\n{}", rep.table());
        for positive in [true, false] {
            let got = |x: f64| a.speed_target(j, if positive { x } else { -x }, rep.excavator.speed_limits(j)).abs();
            let truth = |x: f64| m.speed_target(j, if positive { x } else { -x }).abs();
            let top = truth(1.0);
            let sign = if positive { 1.0 } else { -1.0 };
            for k in 6..=20 {
                let x = k as f64 * 0.05;
                // where the fitted part of the log holds this command for half a second at least
                let held = lg.segments[0].u[..3 * lg.rows() / 4].iter().filter(|u| (sign * u[j] - x).abs() < 1e-9);
                if held.count() < 10 {
                    continue;
                }
                let (g, w) = (got(x), truth(x));
                assert!((g - w).abs() <= 0.03 * top, "{name} {positive} at {x}: {g} vs {w}\n{}", rep.table());
            }
        }
    }
    let file: Machine = toml::from_str(&rep.machine_toml("test.csv")).unwrap();
    let r = replay::replay(&file, &staircase_log(&m, 4, [true; N_JOINTS]));
    assert!(r.joints.iter().all(|j| j.fit_percent.unwrap() >= 85.0), "{}", r.table());
}

/// A joint driven into its end stop and held there: the pinned rows are named and left out,
/// and the fit is as without them (a pinned joint read as a slow one would bias the speeds).
#[test]
fn end_stops_are_detected_and_left_out() {
    let (exc, act, sensor) = (ExcavatorParams::default(), ActuatorParams::default(), SensorParams::default());
    let mut log = log_of(&exc, &act, &sensor);
    let q0 = exc.inverse_vertical(&nalgebra::Vector3::new(6.0, 0.0, 1.0)).unwrap();
    // the arm in for 6 s (it reaches its stop after about 3), then out
    let u: Vec<[f64; N_JOINTS]> = (0..200).map(|i| [0.0, 0.0, if i < 120 { -1.0 } else { 0.6 }, 0.0]).collect();
    log.segments.insert(0, excite::answer(&exc, &act, &sensor, DT, q0, &u, 1).segments.remove(0));
    let rep = identify("stops.csv", &log, 0.0, &Machine::default(), "nominal", false).unwrap();
    let note = rep.notes.iter().find(|n| n.contains("end stop")).expect("a note on the stop");
    assert!(note.starts_with("arm: ") && note.contains("-2.705 rad"), "{note}");
    let (got, want) = (rep.excavator.speed_limits(2), exc.speed_limits(2));
    assert!((got.1 / want.1 - 1.0).abs() < 0.03, "arm speed - {got:?} vs {want:?}\n{}", rep.table());
}

/// Step tests as loggers of real machines write them: one file per joint, direction and duty,
/// each driving one joint from rest at one stop into the other and holding it there, every
/// "in" file before every "out" one. The search reads them spread over the log (its head moves each joint one
/// way only), the stops the machine has beyond the base's ranges become the file's, and the
/// speeds are those of the machine.
fn step_tests(exc: &ExcavatorParams, act: &ActuatorParams, duties: &[f64]) -> Log {
    let sensor = SensorParams { joint_noise_rad: 0.0005, ..SensorParams::default() };
    let q0 = exc.inverse_vertical(&nalgebra::Vector3::new(6.0, 0.0, 1.0)).unwrap();
    let mut segments = Vec::new();
    for sign in [-1.0, 1.0] {
        for j in 1..N_JOINTS {
            for &duty in duties {
                // 1 s at rest, 12 s commanded (into the stop), 2 s at rest
                let u: Vec<[f64; N_JOINTS]> = (0..300)
                    .map(|i| std::array::from_fn(|k| if k == j && (20..260).contains(&i) { sign * duty } else { 0.0 }))
                    .collect();
                // from the other stop, as a test stand runs stroke after stroke
                let (lo, hi) = exc.joint_range(j).unwrap();
                let mut q0 = q0;
                q0[j] = if sign > 0.0 { lo + 0.05 } else { hi - 0.05 };
                segments.push(excite::answer(exc, act, &sensor, DT, q0, &u, segments.len() as u64).segments.remove(0));
            }
        }
    }
    Log { segments, dt_s: DT, joints: [false, true, true, true], jitter_percent: 0.0 }
}

#[test]
fn step_tests_into_stops_are_read_spread_and_set_the_range() {
    let d = ExcavatorParams::default();
    let exc = ExcavatorParams { arm_max_rad: (-34f64).to_radians(), bucket_min_rad: (-135f64).to_radians(), ..d };
    let act = ActuatorParams { dead_time_s: 0.2.into(), lag_s: 0.15.into(), ..ActuatorParams::default() };
    let log = step_tests(&exc, &act, &[0.5, 0.6, 0.7, 0.8, 0.9, 1.0]);
    assert!(!log.head(FIRST_ORDER_SEARCH_ROWS).moves_both_ways(1, MIN_TRAVEL_RAD));
    let rep = identify("steps", &log, 0.0, &Machine::default(), "nominal", false).unwrap();
    assert!(rep.notes.iter().any(|n| n.contains("spread over the log")), "{:?}", rep.notes);
    for j in 1..N_JOINTS {
        let (got, want) = (rep.excavator.joint_range(j).unwrap(), exc.joint_range(j).unwrap());
        assert!((got.0 - want.0).abs() < 0.01 && (got.1 - want.1).abs() < 0.01, "{j}: {got:?} vs {want:?}");
        let (got, want) = (rep.excavator.speed_limits(j), exc.speed_limits(j));
        for (g, w) in [(got.0, want.0), (got.1, want.1)] {
            assert!((g / w - 1.0).abs() < 0.03, "{j}: speeds {got:?} vs {want:?}\n{}", rep.table());
        }
    }
}

/// A machine whose arm and bucket move faster and slower along their strokes (a cylinder's
/// lever arm, a linkage: 1.4x and 3.5x): from its step tests the hydraulic class holds both
/// angle gains, the full-command speed along each stroke within 5 % of the machine's, and the
/// file replays step tests at other duties to 97 % or more per joint.
#[test]
fn angle_gains_are_recovered_from_step_tests() {
    let exc = ExcavatorParams::default();
    // smooth, as a lever arm changes: 1.15 at the arm's ends, 0.8 mid-stroke; the bucket 2.4
    // curled in, 0.7 near 0.3 rad
    let table = |lo: f64, hi: f64, g: &dyn Fn(f64) -> f64| -> Vec<[f64; 2]> {
        (0..=30).map(|k| lo + (hi - lo) * k as f64 / 30.0).map(|q| [q, g(q)]).collect()
    };
    let arm = table(-2.75, -0.65, &|q| 0.8 + 0.35 * (q + 1.7) * (q + 1.7));
    let bucket = table(-2.15, 0.9, &|q| 0.7 + 0.3 * (q - 0.3) * (q - 0.3));
    let act = ActuatorParams {
        dead_time_s: 0.2.into(),
        lag_s: 0.15.into(),
        angle_gain: AngleGains { arm: Some(arm), bucket: Some(bucket), ..Default::default() },
        ..ActuatorParams::default()
    };
    // each duty twice (two loads on a test stand): the held-out quarter leaves every one fitted
    let duties = [0.4, 0.5, 0.6, 0.8, 1.0, 0.4, 0.5, 0.6, 0.8, 1.0];
    let rep = identify("steps", &step_tests(&exc, &act, &duties), 0.0, &Machine::default(), "nominal", false).unwrap();
    assert_eq!(rep.class, "hydraulic", "{}", rep.table());
    let file: Machine = toml::from_str(&rep.machine_toml("steps")).unwrap();
    let truth = Machine { excavator: exc.clone(), actuator: act.clone(), ..Machine::default() };
    let full = |m: &Machine, j: usize, q: f64, u: f64| m.speed_target(j, u) * m.actuator.angle_gain.at(j, q);
    for j in [2, 3] {
        let (lo, hi) = exc.joint_range(j).unwrap();
        // a knot (0.25 rad) or more inside the stops: the ends are reached from one side only
        for q in (0..=20).map(|k| lo + 0.25 + (hi - lo - 0.5) * k as f64 / 20.0) {
            for u in [1.0, -1.0] {
                let (got, want) = (full(&file, j, q, u), full(&truth, j, q, u));
                assert!(
                    (got / want - 1.0).abs() < 0.05,
                    "joint {j} at {q:.2} rad, u {u}: {got} vs {want}\n{}",
                    rep.table()
                );
            }
        }
    }
    let r = replay::replay(&file, &step_tests(&exc, &act, &[0.7, 0.9]));
    assert!(r.joints.iter().all(|j| j.fit_percent.unwrap() >= 97.0), "{}", r.table());
}

/// A log without the swing (as loggers of boom, arm and bucket write): the swing is the base
/// machine's, exactly, and named; the other joints are fitted as with it.
#[test]
fn a_log_without_swing_takes_it_from_the_base() {
    let d = ExcavatorParams::default();
    let exc = ExcavatorParams {
        boom_raise_speed_rad_s: 0.9 * d.boom_raise_speed_rad_s,
        arm_speed_rad_s: 1.1 * d.arm_speed_rad_s,
        ..d.clone()
    };
    let act = ActuatorParams { dead_time_s: 0.25.into(), lag_s: 0.2.into(), ..ActuatorParams::default() };
    let mut log = log_of(&exc, &act, &SensorParams::default());
    log.joints[0] = false;
    let log = Log::parse("no_swing.csv", &log.to_csv()).unwrap();
    let base = Machine {
        excavator: ExcavatorParams { swing_speed_rad_s: 0.61, ..d },
        actuator: ActuatorParams { swing_lag_s: 0.45, ..ActuatorParams::default() },
        ..Machine::default()
    };
    let rep = identify("no_swing.csv", &log, 0.0, &base, "base.toml", false).unwrap();
    assert!(
        rep.notes[0].starts_with("swing: not in the log") && rep.notes[0].ends_with("base.toml"),
        "{:?}",
        rep.notes
    );
    assert_eq!(rep.joints.iter().map(|j| j.joint).collect::<Vec<_>>(), ["boom", "arm", "bucket"]);
    let file: Machine = toml::from_str(&rep.machine_toml("no_swing.csv")).unwrap();
    let a = &file.actuator;
    assert_eq!((file.excavator.swing_speed_rad_s, a.lag(0), a.dead_time(0)), (0.61, 0.45, 0.15));
    for j in 1..N_JOINTS {
        assert!((a.dead_time(j) - 0.25).abs() <= DT && (a.lag(j) / 0.2 - 1.0).abs() < 0.15, "{}", rep.table());
        let (got, want) = (file.excavator.speed_limits(j), exc.speed_limits(j));
        assert!((got.0 / want.0 - 1.0).abs() < 0.03 && (got.1 / want.1 - 1.0).abs() < 0.03, "{j}: {got:?} {want:?}");
    }
}

/// The hydraulic class without the swing: the three joints fitted (their second log replays
/// to >= 85 %), the swing the base's (a first-order machine: its linear valve as a table).
#[test]
fn hydraulic_class_without_swing() {
    let text = include_str!("../../configs/machines/logged_like.toml");
    let m: Machine = toml::from_str(text).unwrap();
    let on = [false, true, true, true];
    let base = Machine { actuator: ActuatorParams { swing_lag_s: 0.45, ..ActuatorParams::default() }, ..m.clone() };
    let rep = identify("test.csv", &staircase_log(&m, 3, on), 0.0, &base, "base", false).unwrap();
    assert_eq!(rep.class, "hydraulic", "{}", rep.table());
    let text = rep.machine_toml("test.csv");
    // four lags, the swing's first: no swing_lag_s beside them (a config refuses both)
    assert!(!text.contains("swing_lag_s"), "{text}");
    let file: Machine = toml::from_str(&text).unwrap();
    assert_eq!(file.actuator.valve_table.swing.as_ref().unwrap().pos, [[0.05, 0.0], [1.0, 1.0]]);
    assert_eq!((file.actuator.dead_time(0), file.actuator.lag(0)), (0.15, 0.45));
    let r = replay::replay(&file, &staircase_log(&m, 4, on));
    assert_eq!(r.joints.len(), 3);
    assert!(r.joints.iter().all(|j| j.fit_percent.unwrap() >= 85.0), "{}\n{}", r.table(), rep.table());
}

/// A value the search stopped at a bound of (a lag of 5 s against the bound of 3) is a note
/// and an unbounded interval, not a confident figure.
#[test]
fn values_at_a_search_bound_get_a_note_and_no_confident_error() {
    let act = ActuatorParams { lag_s: 5.0.into(), ..ActuatorParams::default() };
    let log = log_of(&ExcavatorParams::default(), &act, &SensorParams::default());
    let rep = identify("slow.csv", &log, 0.0, &Machine::default(), "nominal", false).unwrap();
    assert!(
        rep.notes.iter().any(|n| n.starts_with("boom: the lag 3.000 s is at the search's bound")),
        "{:?}",
        rep.notes
    );
    assert!(rep.joints[1].lag_s.se.is_infinite(), "{}", rep.table());
}

/// A command column of the wrong sign gives a negative speed: refused, naming the joint.
#[test]
fn a_negated_command_is_refused() {
    let mut log = log_of(&ExcavatorParams::default(), &ActuatorParams::default(), &SensorParams::default());
    log.segments[0].u.iter_mut().for_each(|u| u[1] = -u[1]);
    let err = identify("neg.csv", &log, 0.0, &Machine::default(), "nominal", false).unwrap_err().to_string();
    assert!(err.contains("neg.csv: boom: the log does not identify the joint"), "{err}");
}

/// Rows repeated (each t_s twice) start a segment each: named as such, not as a joint that
/// does not move.
#[test]
fn repeated_rows_are_named() {
    let log = log_of(&ExcavatorParams::default(), &ActuatorParams::default(), &SensorParams::default());
    let text = log.to_csv();
    let mut lines = text.lines();
    let mut twice = format!("{}\n", lines.next().unwrap());
    lines.for_each(|l| twice += &format!("{l}\n{l}\n"));
    let log = Log::parse("twice.csv", &twice).unwrap();
    let err = identify("twice.csv", &log, 0.0, &Machine::default(), "nominal", false).unwrap_err().to_string();
    assert!(err.contains("beyond the first 1 s of each") && err.contains("are rows repeated?"), "{err}");
}

/// docs/limits.md's rows for excite's speed ratio and the log's angles and tip state these
/// constants.
#[test]
fn the_limits_table_states_the_log_and_excite_bounds() {
    let doc = include_str!("../../docs/limits.md");
    let row = |start: &str| doc.lines().find(|l| l.starts_with(start)).unwrap_or_else(|| panic!("no row {start}"));
    let ratio = row("| `excite`: a joint's two speed limits |");
    assert!(ratio.contains(&format!("within {}x", excite::MAX_SPEED_RATIO)), "{ratio}");
    let log = row("| log: boom, arm and bucket angles / the tip / `t_s` |");
    assert!(log.contains(&format!("±2π rad / ±{} m / ±{:e} s", log::MAX_TIP_M, log::MAX_TIME_S)), "{log}");
    assert_eq!(log::MAX_ANGLE_RAD, std::f64::consts::TAU, "the row states 2π");
    let step = row("| log: a step of `t_s` |");
    assert!(step.contains(&format!("within {:.0} % of the sample period", 100.0 * log::MAX_JITTER)), "{step}");
}

/// The learned actuator model over a class that cannot hold the machine (the first-order one
/// on `machines/logged_like`'s S-shaped valves and shared pump) takes up much of what the
/// class misses, on an excitation it was not fitted on.
#[test]
fn learned_model_corrects_a_class_that_misses() {
    let m: Machine = toml::from_str(include_str!("../../configs/machines/logged_like.toml")).unwrap();
    let q0 = m.excavator.inverse_vertical(&nalgebra::Vector3::new(6.0, 0.0, 1.0)).unwrap();
    let log_of = |seeds: &[u64]| {
        let segs = seeds.iter().flat_map(|&s| {
            let u = excite::commands(&m.excavator, &m.actuator, DT, s).unwrap();
            excite::answer(&m.excavator, &m.actuator, &m.sensor, DT, q0, &u, s).segments
        });
        Log { segments: segs.collect(), dt_s: DT, joints: [true; N_JOINTS], jitter_percent: 0.0 }
    };
    let (fit_log, check) = (log_of(&[0, 2]), log_of(&[1]));
    let rep = identify("l.csv", &fit_log, 0.0, &Machine::default(), "nominal", false).unwrap();
    let class =
        Machine { excavator: rep.excavator.clone(), actuator: rep.actuator.first_order(), sensor: rep.sensor.clone() };
    let model = learned::fit(&class, &fit_log, fit_log.rows(), 0);
    let mut with = class.clone();
    with.actuator.learned = Some(Learned { path: String::new(), model: Some(Arc::new(model)) });
    let (a, b) = (replay::replay(&class, &check), replay::replay(&with, &check));
    // measured: boom -84.0 -> 33.3, arm -43.8 -> 25.6, bucket -108.6 -> 85.1, swing 89.1 -> 88.0
    for (ja, jb) in a.joints.iter().zip(&b.joints) {
        let (a, b) = (ja.fit_percent.unwrap(), jb.fit_percent.unwrap());
        // the joints the class misses gain 50 points or more; the one it holds loses at most 5
        let ok = if a < 80.0 { b >= a + 50.0 } else { b >= a - 5.0 };
        assert!(ok, "{}: class {a:.1} %, learned {b:.1} %", ja.joint);
    }
}
