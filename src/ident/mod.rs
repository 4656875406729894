//! System identification: a machine file (`[excavator]` speeds and links, `[actuator]` dead
//! time, lags, deadband) from a log of commands and joint angles, and the excitation that makes
//! such a log. Fits the simulator's model classes (sim/actuator.rs) and, with `--learned`, the
//! networks of its learned actuator model (sim/learned.rs) with the learner's MLP and Adam.

mod angle;
mod coupling;
pub mod excite;
mod first_order;
pub mod fit;
pub mod hydraulic;
pub mod learned;
pub mod log;
pub mod replay;
mod report;

pub use report::{ChannelReport, ClassReport, Estimate, JointReport, LinksReport, Report};

use crate::error::Error;
use crate::sim::angle_gain::AngleGains;
use crate::sim::learned::{Learned, LearnedActuator};
use crate::sim::valve::{self, PerJoint, ValveTables};
use crate::sim::{ActuatorParams, ExcavatorParams, Machine, N_JOINTS, kinematics::JOINT_NAMES};
use first_order::{Keys, Prepared, Profile, Speeds, first_order_machine, keys, no_fit, prepare, profile, speeds};
use fit::{Fit, JointData, Param, Role, StdErrors};
use log::Log;
use std::sync::Arc;

/// Σ_i Q_i of the nominal machine, L/min: the scale an identified pump is written at.
fn nominal_flow_l_min() -> f64 {
    ActuatorParams::default().joint_flow_l_min.iter().sum()
}
/// Points of mean held-out NRMSE fit the hydraulic class must gain over the first-order one
/// to be written, and a joint's learned network over the class: a machine the simpler model
/// explains keeps its simpler file.
const MIN_CLASS_GAIN: f64 = 1.0;
/// Rows the first-order class's dead-time profile uses at most (the first ones).
const FIRST_ORDER_SEARCH_ROWS: usize = 4_000;
/// Share of a log's rows, the last ones, held out of the fit to score it.
pub const HOLDOUT: f64 = 0.25;
/// Shortest log, s.
pub const MIN_LOG_S: f64 = 20.0;
/// Smallest departure of the valve exponent from 1 the machine file records.
const VALVE_TOL: f64 = 0.05;
/// Least travel of a joint each way over the fit rows, rad.
const MIN_TRAVEL_RAD: f64 = 0.05;
/// Rows skipped at a segment's start, s: the state before the log (the dead-time line, the
/// speeds) is unknown, and forgotten after the dead time and a few lags.
const BURN_S: f64 = 1.0;

/// Joint `j` as `base` has it at dead time `delay` (sub-steps): a joint the log does not record.
fn base_fit(base: &Machine, j: usize, delay: usize) -> Fit {
    let a = &base.actuator;
    let shape =
        fit::Shape { delay, lag_s: a.lag(j), deadband: a.valve(j, true).deadband(), valve_exponent: a.valve_exponent };
    let (v_pos, v_neg) = base.excavator.speed_limits(j);
    Fit { shape, v_pos, v_neg, ssr: 0.0, n: 0 }
}

/// Fit the machine of `log`; `file` names it in errors. `sensor_delay_s` is the latency of
/// the readings if known (the rest of the fitted delay is the actuator's dead time). What the
/// log does not show is `base`'s: the joints it does not record (each named in a note, `base`
/// called `base_name` there), the links when it has no tip, the sensor's noise.
/// With `learned`, a learned actuator model is fitted over the chosen class (`learned`) and
/// kept for the joints whose held-out free run it betters.
pub fn identify(
    file: &str,
    log: &Log,
    sensor_delay_s: f64,
    base: &Machine,
    base_name: &str,
    learned: bool,
) -> Result<Report, Error> {
    let rows = log.rows();
    // many short files, each one motion (a step test per joint and direction): the search's
    // head, the fit and the held-out quarter each read segments spread over the log
    let head_moves =
        |log: &Log| (0..N_JOINTS).filter(|&j| log.joints[j]).all(|j| log.moves_both_ways(j, MIN_TRAVEL_RAD));
    let spread = (!head_moves(&log.head(FIRST_ORDER_SEARCH_ROWS))).then(|| log.spread());
    let log = spread.as_ref().unwrap_or(log);
    let mut prepared = prepare(file, log, base, base_name)?;
    if spread.is_some() {
        prepared.notes.push(format!(
            "the first {FIRST_ORDER_SEARCH_ROWS} rows do not move every joint both ways: the {} segments are read \
             spread over the log (0, n/2, n/4, 3n/4, ...)",
            log.segments.len()
        ));
    }
    let on = |j: usize| log.joints[j];
    let js: Vec<usize> = (0..N_JOINTS).filter(|&j| on(j)).collect();
    let Profile { fits: profiles, best, shared } = profile(file, log, &prepared, base)?;
    let Prepared { data, duration_s, holdout_from, ranges, mut notes, .. } = prepared;
    let h = data[0].h;
    let linear: Vec<Fit> = (0..N_JOINTS)
        .map(|j| if on(j) { profiles[j][shared].ok_or_else(|| no_fit(file, j)) } else { Ok(base_fit(base, j, shared)) })
        .collect::<Result<_, _>>()?;
    // a joint not in the log weighs nothing in the means below
    let errors = |f: &Fit, j: usize, free_valve: bool| {
        if on(j) { data[j].standard_errors(f, free_valve) } else { StdErrors::UNBOUNDED }
    };
    let mut keys = keys(log, &data, linear, &errors, &mut notes);
    let last_delay = shared + 1 == profiles[js[0]].len();
    let speeds = speeds(file, log, &data, &mut keys, (base, shared, last_delay), &errors, &mut notes)?;
    let loop_delay_s = shared as f64 * h;
    let (mut first_order, dead_time_s) =
        first_order_machine(file, log, &keys, &speeds, base, &ranges, (loop_delay_s, sensor_delay_s, h))?;
    let joints = joint_reports(&js, &profiles, &best, &data, &keys, &speeds, h);
    let joint_cost = |d: usize| -> f64 {
        js.iter().map(|&j| profiles[j][d].map_or(f64::INFINITY, |f| f.ssr / best[j].ssr.max(1e-300))).sum()
    };
    let n_min = js.iter().map(|&j| best[j].n).min().unwrap_or(1);
    let loop_delay_interval_s = delay_interval(&joint_cost, joint_cost(shared), n_min, profiles[js[0]].len(), h);
    let links = match log.has_tip() {
        true => Some(fit_links(file, log, holdout_from, &mut first_order.excavator)?),
        false => None,
    };
    let fo_ssr: Vec<(f64, usize, usize)> = js.iter().map(|&j| (speeds.fits[j].ssr, speeds.fits[j].n, 5)).collect();
    let coupled = hydraulic_fit(&data, &js, log, &first_order.excavator, base);
    let fitted = FirstOrder { machine: first_order, ssr: fo_ssr };
    let (mut class, mut classes, channels, machine) =
        choose_class(fitted, coupled, (h, sensor_delay_s), (log, holdout_from), base, &mut notes);
    let learned = learned.then(|| {
        let (model, report) = learn(&machine, class, &classes, (log, holdout_from), &mut notes);
        classes.push(report);
        if model.nets.iter().any(Option::is_some) {
            class = "learned";
        }
        model
    });
    Ok(Report {
        rows,
        segments: log.segments.len(),
        duration_s,
        control_dt_s: log.dt_s,
        holdout_rows: rows - holdout_from.min(rows),
        loop_delay_s,
        loop_delay_interval_s,
        sensor_delay_s,
        dead_time_s,
        joints,
        links,
        class,
        classes,
        channels,
        notes,
        learned,
        excavator: machine.excavator,
        actuator: machine.actuator,
        sensor: machine.sensor,
    })
}

/// The dead times on the grid (`grid` sub-steps of `h`) whose `cost` is within the 95 %
/// likelihood-ratio bound of its minimum `min` over `n` rows (χ²₁ = 3.84), s.
fn delay_interval(cost: &dyn Fn(usize) -> f64, min: f64, n: usize, grid: usize, h: f64) -> [f64; 2] {
    let bound = min * (1.0 + 3.84 / n.max(1) as f64);
    let inside: Vec<usize> = (0..grid).filter(|&d| cost(d) <= bound).collect();
    [inside.first().copied().unwrap_or(0) as f64 * h, inside.last().copied().unwrap_or(0) as f64 * h]
}

/// Each joint of the log: its own dead time and interval, the shared shape's lag and
/// deadband, its free valve exponent and the file's speeds, with their standard errors and
/// the held-out rmse.
fn joint_reports(
    js: &[usize],
    profiles: &[Vec<Option<Fit>>],
    best: &[Fit],
    data: &[JointData],
    keys: &Keys,
    speeds: &Speeds,
    h: f64,
) -> Vec<JointReport> {
    let (at_shared, curved, se, k_se) = (&keys.at_shared, &keys.curved, &keys.se, &keys.k_se);
    js.iter()
        .map(|&j| {
            let cost = |d: usize| profiles[j][d].map_or(f64::INFINITY, |f| f.ssr);
            let (fit, f_se) = (&speeds.fits[j], &speeds.se[j]);
            let (one, free) = holdout_rmse(&data[j], fit);
            JointReport {
                joint: JOINT_NAMES[j],
                dead_time_s: best[j].shape.delay as f64 * h,
                dead_time_interval_s: delay_interval(&cost, best[j].ssr, best[j].n, profiles[j].len(), h),
                lag_s: Estimate { value: at_shared[j].shape.lag_s, se: se[j][Param::Lag] },
                deadband: Estimate { value: at_shared[j].shape.deadband, se: se[j][Param::Deadband] },
                valve_exponent: Estimate { value: curved[j].shape.valve_exponent, se: k_se[j][Param::ValveExponent] },
                speed_pos_rad_s: Estimate { value: fit.v_pos, se: f_se[Param::SpeedPos] },
                speed_neg_rad_s: Estimate { value: fit.v_neg, se: f_se[Param::SpeedNeg] },
                one_step_rmse_rad: one,
                free_run_rmse_rad: free,
            }
        })
        .collect()
}

/// The hydraulic class's channels, one joint per thread, and the pump and load factors
/// fitted around them; none when a joint's channel does not fit.
fn hydraulic_fit(
    data: &[JointData],
    js: &[usize],
    log: &Log,
    excavator: &ExcavatorParams,
    base: &Machine,
) -> Option<(coupling::Coupling, Vec<hydraulic::ChannelFit>, AngleGains)> {
    let channels: Vec<Option<hydraulic::ChannelFit>> = std::thread::scope(|s| {
        let on = |j: usize| log.joints[j];
        let hs: Vec<_> = data
            .iter()
            .enumerate()
            .map(|(j, d)| s.spawn(move || if on(j) { d.fit_channel(None, None, usize::MAX) } else { Some(absent()) }))
            .collect();
        hs.into_iter().map(|h| h.join().expect("a channel fit does not panic")).collect()
    });
    let channels = channels.into_iter().collect::<Option<Vec<_>>>()?;
    let (coupling, mut fits) = coupling::fit_coupling(data, js, log, &channels, excavator, &base_draws(base));
    // each joint's angle gain, kept where the information criterion prefers it
    let gains = (coupling != coupling::Coupling::NONE).then(|| coupling.gains(log, &fits, excavator, None));
    let tried: Vec<(usize, Option<angle::Gained>)> = std::thread::scope(|s| {
        let hs: Vec<_> = (js.iter())
            .map(|&j| {
                let (d, f, g) = (&data[j], &fits[j], gains.as_ref().map(|g| &g[j]));
                s.spawn(move || (j, angle::fit(d, log, j, f, g)))
            })
            .collect();
        hs.into_iter().map(|h| h.join().expect("an angle gain fit does not panic")).collect()
    });
    let of = |f: &hydraulic::ChannelFit| bic(f.ssr, f.n, f.params);
    let mut angle_gain = AngleGains::default();
    for (j, gained) in tried {
        if let Some(g) = gained.filter(|g| of(&g.fit) < of(&fits[j])) {
            *angle_gain.joint_mut(j) = Some(g.table);
            fits[j] = g.fit;
        }
    }
    Some((coupling, fits, angle_gain))
}

/// The Bayesian information criterion of a fit of `p` parameters with residual `ssr` over `n`
/// rows: n ln(SSR/n) + p ln n.
fn bic(ssr: f64, n: usize, p: usize) -> f64 {
    n as f64 * (ssr.max(1e-300) / n as f64).ln() + p as f64 * (n as f64).ln()
}

/// The values of `fit` (at the shared dead time) and `curved` (its valve exponent) that stopped
/// at a bound of the search (`last_delay`: the dead time at the grid's end), each described
/// with its parameter (none for the dead time, which has no standard error).
fn at_bounds(fit: &Fit, curved: &Fit, last_delay: bool, h: f64) -> Vec<(String, Option<Param>)> {
    let mut out = Vec::new();
    let (lag, db, k) = (fit.shape.lag_s, fit.shape.deadband, curved.shape.valve_exponent);
    if lag >= 0.98 * fit::LAG_RANGE_S.1 {
        out.push((format!("the lag {lag:.3} s is at the search's bound {} s", fit::LAG_RANGE_S.1), Some(Param::Lag)));
    }
    if db >= fit::MAX_DEADBAND - 0.02 {
        out.push((
            format!("the deadband {db:.3} is at the search's bound {}", fit::MAX_DEADBAND),
            Some(Param::Deadband),
        ));
    }
    if k <= 1.02 * fit::VALVE_RANGE.0 || k >= 0.98 * fit::VALVE_RANGE.1 {
        out.push((
            format!("the valve exponent {k:.3} is at a bound of the search {:?}", fit::VALVE_RANGE),
            Some(Param::ValveExponent),
        ));
    }
    if last_delay {
        let d = fit.shape.delay as f64 * h;
        out.push((format!("the delay {d:.3} s is at the search's bound {} s", fit::MAX_DEAD_TIME_S), None));
    }
    out
}

/// A joint's fitted speeds must be positive and finite: anything else is a log the model does
/// not explain (a command column of the wrong sign, readings that do not follow the commands).
fn physical(file: &str, j: usize, f: &Fit) -> Result<(), Error> {
    for (v, way) in [(f.v_pos, "larger"), (f.v_neg, "smaller")] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(Error::Input(format!(
                "{file}: {}: the log does not identify the joint: its fitted speed toward {way} angles is {v:.4} rad/s \
                 (is the command column's sign that of the angle? do the readings follow the commands?)",
                JOINT_NAMES[j]
            )));
        }
    }
    Ok(())
}

/// θ_j = Q_j/P of `base`'s joints (0: its pump never runs short).
fn base_draws(base: &Machine) -> [f64; N_JOINTS] {
    let a = &base.actuator;
    if a.pump_flow_l_min > 0.0 { a.joint_flow_l_min.map(|q| q / a.pump_flow_l_min) } else { [0.0; N_JOINTS] }
}

/// χ² at 0.95 for 1 to 4 degrees of freedom.
const CHI2_95: [f64; N_JOINTS] = [3.84, 5.99, 7.81, 9.49];

/// The channel of a joint the log does not record: never read but where `hydraulic_machine`
/// takes the base's values.
fn absent() -> hydraulic::ChannelFit {
    let none = hydraulic::Curve { start: 0.0, u: Vec::new(), speed: Vec::new() };
    hydraulic::ChannelFit { delay: 0, lag_s: 0.0, pos: none.clone(), neg: none, ssr: 0.0, n: 0, params: 0 }
}

/// Joint `j`'s valve curves in `a` as tables (the linear valve exact in two points).
fn base_valve(a: &ActuatorParams, j: usize) -> valve::DirTables {
    let n = if a.valve_exponent == 1.0 { 1 } else { 20 };
    valve::DirTables { pos: a.valve(j, true).points(n), neg: a.valve(j, false).points(n) }
}

/// The first-order class's machine and its residuals per joint of the log (SSR, rows,
/// parameters).
struct FirstOrder {
    machine: Machine,
    ssr: Vec<(f64, usize, usize)>,
}

/// The hydraulic class's machine: the first-order file's geometry and swing, each joint's own
/// dead time, lag and valve table and the tables' speed limits; the joints not in the log as
/// `base` has them.
fn hydraulic_machine(
    first_order: &Machine,
    (ch, coupling, angle_gain): (&[hydraulic::ChannelFit], &coupling::Coupling, &AngleGains),
    (h, sensor_delay_s): (f64, f64),
    on: [bool; N_JOINTS],
    base: &Machine,
) -> Machine {
    let mut excavator = first_order.excavator.clone();
    let mut valve_table = ValveTables::default();
    for j in 0..N_JOINTS {
        *valve_table.joint_mut(j) = Some(if on[j] {
            excavator.set_speed_limits(j, (ch[j].pos.limit(), ch[j].neg.limit()));
            valve::DirTables {
                pos: ch[j].pos.table().expect("a channel moves both ways"),
                neg: ch[j].neg.table().expect("a channel moves both ways"),
            }
        } else {
            base_valve(&base.actuator, j)
        });
    }
    let b = &base.actuator;
    let per_joint = |fitted: &dyn Fn(usize) -> f64, of_base: &dyn Fn(usize) -> f64| {
        PerJoint::Four(std::array::from_fn(|j| if on[j] { fitted(j) } else { of_base(j) }))
    };
    // only the ratios θ_i = Q_i/P are identified: the draws sum to the nominal machine's
    let total: f64 = coupling.flow.iter().sum();
    let actuator = ActuatorParams {
        dead_time_s: per_joint(&|j| (ch[j].delay as f64 * h - sensor_delay_s).max(0.0), &|j| b.dead_time(j)),
        lag_s: per_joint(&|j| ch[j].lag_s, &|j| b.lag(j)),
        valve_exponent: 1.0,
        pump_flow_l_min: if coupling.shares() { nominal_flow_l_min() / total } else { 0.0 },
        joint_flow_l_min: if coupling.shares() {
            coupling.flow.map(|f| (f * nominal_flow_l_min() / total).max(1e-3))
        } else {
            first_order.actuator.joint_flow_l_min
        },
        boom_load_factor: if on[1] { coupling.boom_load } else { b.boom_load_factor },
        valve_table,
        angle_gain: angle_gain.clone(),
        // not read beside four lags and a table for every joint: the base's, not written
        deadband: b.deadband,
        swing_lag_s: b.swing_lag_s,
        ..first_order.actuator.clone()
    };
    Machine { excavator, actuator, ..first_order.clone() }
}

/// The class the file holds: the hydraulic one when every joint of the log has a channel fit
/// and the Bayesian information criterion Σ_j n ln(SSR/n) + p ln n over the fit rows prefers
/// it and its held-out free run is `MIN_CLASS_GAIN` better; each class's held-out replay
/// beside it.
#[allow(clippy::type_complexity)]
fn choose_class(
    first_order: FirstOrder,
    coupled: Option<(coupling::Coupling, Vec<hydraulic::ChannelFit>, AngleGains)>,
    periods: (f64, f64),
    (log, holdout_from): (&Log, usize),
    base: &Machine,
    notes: &mut Vec<String>,
) -> (&'static str, Vec<ClassReport>, Option<Vec<ChannelReport>>, Machine) {
    let summed =
        |fits: &mut dyn Iterator<Item = (f64, usize, usize)>| -> f64 { fits.map(|(s, n, p)| bic(s, n, p)).sum() };
    let score = |class: &'static str, m: &Machine, bic: f64| {
        let r = replay::replay_from(m, log, holdout_from);
        ClassReport { class, bic: Some(bic), held_out: r.joints }
    };
    let FirstOrder { machine: first_order, ssr } = first_order;
    let mut classes = vec![score("first-order", &first_order, summed(&mut ssr.iter().copied()))];
    let Some((coupling, ch, angle_gain)) = coupled else {
        notes.push("the hydraulic class was not fitted: a joint's commands do not move it both ways".into());
        return ("first-order", classes, None, first_order);
    };
    let on = |j: usize| log.joints[j];
    let hyd = hydraulic_machine(&first_order, (&ch, &coupling, &angle_gain), periods, log.joints, base);
    let in_log = || ch.iter().enumerate().filter(|&(j, _)| on(j));
    classes.push(score("hydraulic", &hyd, summed(&mut in_log().map(|(_, c)| (c.ssr, c.n, c.params)))));
    let mean_fit = |c: &ClassReport| {
        c.held_out.iter().map(|j| j.fit_percent.unwrap_or(100.0)).sum::<f64>() / c.held_out.len().max(1) as f64
    };
    let reports = in_log()
        .map(|(j, c)| ChannelReport {
            joint: JOINT_NAMES[j],
            dead_time_s: hyd.actuator.dead_time(j),
            lag_s: c.lag_s,
            speed_pos_rad_s: c.pos.limit(),
            speed_neg_rad_s: c.neg.limit(),
            valve_pos: c.pos.table().unwrap_or_default(),
            valve_neg: c.neg.table().unwrap_or_default(),
        })
        .collect();
    if classes[1].bic < classes[0].bic && mean_fit(&classes[1]) >= mean_fit(&classes[0]) + MIN_CLASS_GAIN {
        // the first-order notes say what its one-valued keys lose: not this file's
        notes.retain(|n| !n.contains("the file's one key"));
        let (sp, sn) = (ch[0].pos.limit(), ch[0].neg.limit());
        if on(0) && ((sp - sn) / (sp + sn)).abs() > 0.02 {
            notes.push(format!(
                "the swing's speeds differ by direction ({sp:.4} / {sn:.4} rad/s; the file's one key holds their mean)"
            ));
        }
        for j in (0..N_JOINTS).filter(|&j| on(j)) {
            if let Some(t) = angle_gain.joint(j) {
                let (lo, hi) = t.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| (lo.min(p[1]), hi.max(p[1])));
                notes.push(format!(
                    "{}: its speed changes along the stroke: angle gain {lo:.2}..{hi:.2} over {:.3}..{:.3} rad ({} \
                     points, [actuator.angle_gain])",
                    JOINT_NAMES[j],
                    t[0][0],
                    t[t.len() - 1][0],
                    t.len()
                ));
            }
        }
        if coupling.shares() && log.joints.contains(&false) {
            notes.push("the pump's draw of a joint not in the log is not in it: the file keeps the base's".into());
        }
        ("hydraulic", classes, Some(reports), hyd)
    } else {
        ("first-order", classes, Some(reports), first_order)
    }
}

/// The learned actuator model over `machine` (of class `class`, scored in `classes`) with the
/// networks of the joints whose held-out fit it betters by `MIN_CLASS_GAIN`, and that run
/// (each joint's correction reads only the class's state, so one joint's network leaves the
/// others' runs as they are).
fn learn(
    machine: &Machine,
    class: &str,
    classes: &[ClassReport],
    (log, holdout_from): (&Log, usize),
    notes: &mut Vec<String>,
) -> (LearnedActuator, ClassReport) {
    let mut model = learned::fit(machine, log, holdout_from, 0);
    let mut with = machine.clone();
    with.actuator.learned = Some(Learned { path: String::new(), model: Some(Arc::new(model.clone())) });
    let mut r = replay::replay_from(&with, log, holdout_from);
    let chosen = classes.iter().find(|c| c.class == class).expect("the chosen class is scored");
    for (jf, base) in r.joints.iter_mut().zip(&chosen.held_out) {
        let j = JOINT_NAMES.iter().position(|n| *n == jf.joint).expect("a joint's name");
        // a joint that does not move (no fit) keeps the class
        let gain = jf.fit_percent.zip(base.fit_percent).map_or(f64::NEG_INFINITY, |(l, c)| l - c);
        if model.nets[j].is_some() && gain < MIN_CLASS_GAIN {
            model.nets[j] = None;
            notes.push(format!(
                "{}: the learned model is not {MIN_CLASS_GAIN} point better than the {class} class on the held-out rows: \
                 the file keeps the class alone",
                jf.joint
            ));
            *jf = base.clone();
        }
    }
    (model, ClassReport { class: "learned", bic: None, held_out: r.joints })
}

/// The inverse-variance weighted mean of `value` over the fits of joints `js`, parameter `k`'s
/// standard errors `se` the weights.
fn weighted_mean(fits: &[Fit], se: &[StdErrors], js: &[usize], value: &dyn Fn(&Fit) -> f64, k: Param) -> f64 {
    let w: Vec<f64> = js.iter().map(|&j| 1.0 / se[j][k].powi(2).max(1e-30)).collect();
    js.iter().zip(&w).map(|(&j, w)| w * value(&fits[j])).sum::<f64>() / w.iter().sum::<f64>()
}

/// One-step and free-run rmse of the angle over the held-out rows, rad.
fn holdout_rmse(data: &JointData, fit: &Fit) -> (f64, f64) {
    let pred = data.predict(fit);
    let (mut one, mut free, mut n) = (0.0, 0.0, 0usize);
    for ((_, y, roles), p) in data.segments.iter().zip(&pred) {
        let mut drift = 0.0; // free-run angle minus reading, from the first held-out row
        for r in 0..y.len() {
            if roles[r] == Role::HoldOut {
                drift += p[r] - y[r];
                one += (p[r] - y[r]).powi(2);
                free += drift * drift;
                n += 1;
            }
        }
    }
    let n = n.max(1) as f64;
    ((one / n).sqrt(), (free / n).sqrt())
}

/// Fit the links on the fit rows and score them on the held-out rows; sets them in `exc`.
fn fit_links(file: &str, log: &Log, holdout_from: usize, exc: &mut ExcavatorParams) -> Result<LinksReport, Error> {
    let q: Vec<[f64; N_JOINTS]> = log.segments.iter().flat_map(|s| s.q.iter().copied()).collect();
    let tip: Vec<[f64; 3]> = log.segments.iter().flat_map(|s| s.tip.iter().copied()).collect();
    let cut = holdout_from.min(q.len());
    let (x, se, fit_rmse_m) = fit::links(&q[..cut], &tip[..cut])
        .ok_or_else(|| Error::Input(format!("{file}: the joint angles do not vary enough to tell the link lengths")))?;
    let names = ["boom_foot_x_m", "boom_foot_z_m", "boom_m", "arm_m", "bucket_m"];
    if let Some(i) = (0..5).find(|&i| !(x[i].is_finite() && (i < 2 || x[i] > 0.0))) {
        return Err(Error::Input(format!(
            "{file}: the log does not identify the links: {} fitted at {:.4e} m (do the tip columns hold the tip, in \
             m, in the frame of docs/architecture.md?)",
            names[i], x[i]
        )));
    }
    *exc = ExcavatorParams {
        boom_foot_x_m: x[0],
        boom_foot_z_m: x[1],
        boom_m: x[2],
        arm_m: x[3],
        bucket_m: x[4],
        ..exc.clone()
    };
    let sq: f64 = q[cut..]
        .iter()
        .zip(&tip[cut..])
        .map(|(q, p)| (exc.forward(q).tip - nalgebra::Vector3::from(*p)).norm_squared())
        .sum();
    let e = |i: usize| Estimate { value: x[i], se: se[i] };
    Ok(LinksReport {
        boom_foot_x_m: e(0),
        boom_foot_z_m: e(1),
        boom_m: e(2),
        arm_m: e(3),
        bucket_m: e(4),
        fit_rmse_m,
        holdout_rmse_m: (sq / (3 * (q.len() - cut)).max(1) as f64).sqrt(),
    })
}

#[cfg(test)]
mod tests;
