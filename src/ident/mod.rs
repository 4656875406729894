//! System identification: a machine file (`[excavator]` speeds and links, `[actuator]` dead
//! time, lags, deadband) from a log of commands and joint angles, and the excitation that makes
//! such a log. Uses the simulator's model class (sim/actuator.rs) and nothing of learning.

pub mod excite;
pub mod fit;
pub mod log;
pub mod replay;

use crate::error::Error;
use crate::sim::{ActuatorParams, ExcavatorParams, N_JOINTS, SensorParams, kinematics::JOINT_NAMES};
use fit::{Fit, JointData, Role};
use log::Log;
use serde::Serialize;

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

/// A value and its standard error (`se`: an approximation, see `fit::standard_errors`).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub se: f64,
}

/// One joint's fit.
#[derive(Clone, Debug, Serialize)]
pub struct JointReport {
    pub joint: &'static str,
    /// This joint's own best delay from command to reading and the grid's 95 % interval (a
    /// profile-likelihood bound), s.
    pub dead_time_s: f64,
    pub dead_time_interval_s: [f64; 2],
    /// At the machine's one dead time:
    pub lag_s: Estimate,
    pub deadband: Estimate,
    /// This joint's valve exponent k fitted beside its lag and deadband (the file holds one
    /// only when the machine's fit needs it, and then the lags and deadbands above are those
    /// fitted with it).
    pub valve_exponent: Estimate,
    /// Toward larger and smaller angles, at the machine file's shared lag and deadband.
    pub speed_pos_rad_s: Estimate,
    pub speed_neg_rad_s: Estimate,
    /// Angle predicted one control period ahead from the reading before, and in free run from
    /// the first held-out reading, over the held-out rows, rad.
    pub one_step_rmse_rad: f64,
    pub free_run_rmse_rad: f64,
}

/// The link fit, when the log has the tip.
#[derive(Clone, Debug, Serialize)]
pub struct LinksReport {
    pub boom_foot_x_m: Estimate,
    pub boom_foot_z_m: Estimate,
    pub boom_m: Estimate,
    pub arm_m: Estimate,
    pub bucket_m: Estimate,
    /// Tip residual per coordinate over the fit rows and the held-out rows, m.
    pub fit_rmse_m: f64,
    pub holdout_rmse_m: f64,
}

/// What `identify` found: the machine and how well it predicts the held-out rows.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub rows: usize,
    pub segments: usize,
    pub duration_s: f64,
    pub control_dt_s: f64,
    pub holdout_rows: usize,
    /// The delay from command to reading that fits all joints best and its 95 % interval, s:
    /// the actuator's dead time plus the readings' latency, which a log cannot tell apart.
    pub loop_delay_s: f64,
    pub loop_delay_interval_s: [f64; 2],
    /// The latency given (`sensor.delay_s` of the file) and the dead time left, s.
    pub sensor_delay_s: f64,
    pub dead_time_s: f64,
    pub joints: Vec<JointReport>,
    pub links: Option<LinksReport>,
    /// Where the machine file cannot say what the fit found (a joint that differs from the
    /// others where the file has one key for them).
    pub notes: Vec<String>,
    #[serde(skip)]
    pub excavator: ExcavatorParams,
    #[serde(skip)]
    pub actuator: ActuatorParams,
    #[serde(skip)]
    pub sensor: SensorParams,
}

/// Fit the machine of `log`; `file` names it in errors. `sensor_delay_s` is the latency of
/// the readings if known (the rest of the fitted delay is the actuator's dead time).
pub fn identify(file: &str, log: &Log, sensor_delay_s: f64) -> Result<Report, Error> {
    let act0 = ActuatorParams::default();
    let dt = log.dt_s;
    let rows = log.rows();
    let duration_s = (rows - log.segments.len()) as f64 * dt;
    if duration_s < MIN_LOG_S {
        return Err(Error::Input(format!(
            "{file}: the log holds {duration_s:.1} s; identify needs at least {MIN_LOG_S} s with every joint \
             moving both ways (excite writes such a sequence)"
        )));
    }
    let holdout_from = ((1.0 - HOLDOUT) * rows as f64).round() as usize;
    let burn = (BURN_S / dt).round() as usize;
    let data: Vec<JointData> =
        (0..N_JOINTS).map(|j| JointData::new(log, j, holdout_from, burn, act0.substeps)).collect();
    for (j, d) in data.iter().enumerate() {
        let (up, down) = d.travel();
        if up < MIN_TRAVEL_RAD || down < MIN_TRAVEL_RAD {
            return Err(Error::Input(format!(
                "{file}: {name}: the joint moves {up:.3} rad toward larger and {down:.3} rad toward smaller angles in the \
                 fitted part of the log (the first {:.0} %); identify needs at least {MIN_TRAVEL_RAD} rad each way \
                 (excite writes commands that move every joint)",
                100.0 * (1.0 - HOLDOUT),
                name = JOINT_NAMES[j]
            )));
        }
    }
    let h = data[0].h;
    let profiles: Vec<Vec<Option<Fit>>> = std::thread::scope(|s| {
        let hs: Vec<_> = data.iter().map(|d| s.spawn(|| d.profile())).collect();
        hs.into_iter().map(|h| h.join().expect("a profile does not panic")).collect()
    });
    let no_fit = |j: usize| {
        Error::Input(format!(
            "{file}: {}: no command in the fitted part of the log opens the valve in both directions",
            JOINT_NAMES[j]
        ))
    };
    // each joint's best, and the one dead time best for all: the sum of each joint's residual
    // relative to its own best
    let mut best = Vec::new();
    for (j, p) in profiles.iter().enumerate() {
        let b = p.iter().flatten().min_by(|a, b| a.ssr.total_cmp(&b.ssr)).ok_or_else(|| no_fit(j))?;
        best.push(*b);
    }
    let joint_cost = |d: usize| -> f64 {
        profiles.iter().zip(&best).map(|(p, b)| p[d].map_or(f64::INFINITY, |f| f.ssr / b.ssr.max(1e-300))).sum()
    };
    let shared = (0..profiles[0].len()).min_by(|&a, &b| joint_cost(a).total_cmp(&joint_cost(b))).unwrap_or(0);
    let interval = |p: &[Option<Fit>], cost: &dyn Fn(usize) -> f64, min: f64, n: usize| -> [f64; 2] {
        // the dead times whose residual is within the 95 % likelihood-ratio bound, χ²₁ = 3.84
        let bound = min * (1.0 + 3.84 / n.max(1) as f64);
        let inside: Vec<usize> = (0..p.len()).filter(|&d| cost(d) <= bound).collect();
        [inside.first().copied().unwrap_or(0) as f64 * h, inside.last().copied().unwrap_or(0) as f64 * h]
    };
    let linear: Vec<Fit> =
        profiles.iter().enumerate().map(|(j, p)| p[shared].ok_or_else(|| no_fit(j))).collect::<Result<_, _>>()?;
    // the valve curve's exponent k, freed at that dead time: kept when it fits better than one
    // extra parameter per joint explains (likelihood ratio Σ n ln(SSR_1/SSR_k) > χ²₄ = 9.49)
    // and differs from the linear valve by more than VALVE_TOL
    let curved: Vec<Fit> = data.iter().zip(&linear).map(|(d, f)| d.fit_valve(f).unwrap_or(*f)).collect();
    let k_se: Vec<[f64; 5]> = data.iter().zip(&curved).map(|(d, f)| d.standard_errors(f, true)).collect();
    let lr: f64 = linear.iter().zip(&curved).map(|(a, b)| a.n as f64 * (a.ssr / b.ssr.max(1e-300)).ln()).sum();
    let valve = |f: &Fit| f.shape.valve_exponent;
    let k_mean = weighted_mean(&curved, &k_se, &[0, 1, 2, 3], &valve, 4);
    let valve_curved = lr > 9.49 && (k_mean - 1.0).abs() > VALVE_TOL;
    let (at_shared, se) = if valve_curved {
        (curved.clone(), k_se.clone())
    } else {
        let se: Vec<[f64; 5]> = data.iter().zip(&linear).map(|(d, f)| d.standard_errors(f, false)).collect();
        (linear, se)
    };

    // the machine file's keys: one lag for boom, arm and bucket, one deadband for all
    let mut notes = Vec::new();
    let combine =
        |what: &str, js: &[usize], value: &dyn Fn(&Fit) -> f64, k: usize, tol: f64, notes: &mut Vec<String>| {
            let mean = weighted_mean(&at_shared, &se, js, value, k);
            let off: Vec<String> = js
                .iter()
                .filter(|&&j| {
                    let x = value(&at_shared[j]);
                    (x - mean).abs() > 3.0 * se[j][k] && (x - mean).abs() > tol
                })
                .map(|&j| format!("{} {:.4}", JOINT_NAMES[j], value(&at_shared[j])))
                .collect();
            if !off.is_empty() {
                notes.push(format!(
                    "{what} differs per joint ({}; the file's one key holds the weighted mean {mean:.4})",
                    off.join(", ")
                ));
            }
            mean
        };
    let lag = |f: &Fit| f.shape.lag_s;
    let deadband = |f: &Fit| f.shape.deadband;
    let lag_s =
        combine("the lag of boom, arm and bucket", &[1, 2, 3], &lag, 0, 0.15 * at_shared[2].shape.lag_s, &mut notes);
    let deadband = combine("the deadband", &[0, 1, 2, 3], &deadband, 1, 0.01, &mut notes);
    let swing_lag_s = at_shared[0].shape.lag_s;
    let valve_exponent =
        if valve_curved { combine("the valve exponent", &[0, 1, 2, 3], &valve, 4, 0.1, &mut notes) } else { 1.0 };

    // the speeds at the file's shared shape
    let mut finals = Vec::new();
    for (j, d) in data.iter().enumerate() {
        let lag_s = if j == 0 { swing_lag_s } else { lag_s };
        let shape = fit::Shape { delay: shared, lag_s, deadband, valve_exponent };
        finals.push(d.solve(&shape).ok_or_else(|| no_fit(j))?);
    }
    let f_se: Vec<[f64; 5]> = data.iter().zip(&finals).map(|(d, f)| d.standard_errors(f, valve_curved)).collect();
    let (sp, sn) = (finals[0].v_pos, finals[0].v_neg);
    if ((sp - sn) / (sp + sn)).abs() > 0.015 + 3.0 * (f_se[0][2] + f_se[0][3]) / (sp + sn) {
        notes.push(format!(
            "the swing's speeds differ by direction ({sp:.4} / {sn:.4} rad/s; the file's one key holds their mean)"
        ));
    }
    let mut exc = ExcavatorParams {
        swing_speed_rad_s: 0.5 * (sp + sn),
        boom_raise_speed_rad_s: finals[1].v_pos,
        boom_lower_speed_rad_s: finals[1].v_neg,
        arm_speed_rad_s: finals[2].v_pos,
        arm_speed_ratio_negative: finals[2].v_neg / finals[2].v_pos,
        bucket_speed_rad_s: finals[3].v_pos,
        bucket_speed_ratio_negative: finals[3].v_neg / finals[3].v_pos,
        ..ExcavatorParams::default()
    };
    let loop_delay_s = shared as f64 * h;
    if sensor_delay_s > loop_delay_s + 0.5 * h {
        return Err(Error::Input(format!(
            "{file}: the fitted delay from command to reading is {loop_delay_s:.3} s, shorter than the sensor delay \
             given, {sensor_delay_s} s"
        )));
    }
    let dead_time_s = (loop_delay_s - sensor_delay_s).max(0.0);
    let act = ActuatorParams {
        dead_time_s: dead_time_s.into(),
        lag_s: lag_s.into(),
        swing_lag_s,
        deadband: deadband.into(),
        valve_exponent,
        ..act0
    };
    let sensor = SensorParams { delay_s: sensor_delay_s, ..SensorParams::default() };

    let joints = (0..N_JOINTS)
        .map(|j| {
            let own = best[j].shape.delay;
            let p = &profiles[j];
            let cost = |d: usize| p[d].map_or(f64::INFINITY, |f| f.ssr);
            let (one, free) = holdout_rmse(&data[j], &finals[j]);
            JointReport {
                joint: JOINT_NAMES[j],
                dead_time_s: own as f64 * h,
                dead_time_interval_s: interval(p, &cost, best[j].ssr, best[j].n),
                lag_s: Estimate { value: at_shared[j].shape.lag_s, se: se[j][0] },
                deadband: Estimate { value: at_shared[j].shape.deadband, se: se[j][1] },
                valve_exponent: Estimate { value: curved[j].shape.valve_exponent, se: k_se[j][4] },
                speed_pos_rad_s: Estimate { value: finals[j].v_pos, se: f_se[j][2] },
                speed_neg_rad_s: Estimate { value: finals[j].v_neg, se: f_se[j][3] },
                one_step_rmse_rad: one,
                free_run_rmse_rad: free,
            }
        })
        .collect();
    let n_min = best.iter().map(|b| b.n).min().unwrap_or(1);
    let shared_interval = interval(&profiles[0], &joint_cost, joint_cost(shared), n_min);

    let links = if log.has_tip() { Some(fit_links(file, log, holdout_from, &mut exc)?) } else { None };
    Ok(Report {
        rows,
        segments: log.segments.len(),
        duration_s,
        control_dt_s: dt,
        holdout_rows: rows - holdout_from.min(rows),
        loop_delay_s,
        loop_delay_interval_s: shared_interval,
        sensor_delay_s,
        dead_time_s,
        joints,
        links,
        notes,
        excavator: exc,
        actuator: act,
        sensor,
    })
}

/// The inverse-variance weighted mean of `value` over the fits of joints `js`, parameter `k`'s
/// standard errors `se` the weights.
fn weighted_mean(fits: &[Fit], se: &[[f64; 5]], js: &[usize], value: &dyn Fn(&Fit) -> f64, k: usize) -> f64 {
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

/// `x` to four significant digits, in a form TOML reads as a float.
fn sig4(x: f64) -> String {
    let r: f64 = format!("{x:.3e}").parse().unwrap_or(x);
    format!("{r:?}")
}

impl Report {
    /// The machine file: a config with only machine sections, its provenance in comments.
    pub fn machine_toml(&self, log_name: &str) -> String {
        let mut s = format!(
            "# Identified by `excavator-rl identify` from {log_name}: {} rows, {:.1} s, control period {} s.\n\
             # Held-out rows {} (the last {:.0} %), free-run angle rmse per joint, rad: {}.\n",
            self.rows,
            self.duration_s,
            self.control_dt_s,
            self.holdout_rows,
            HOLDOUT * 100.0,
            self.joints
                .iter()
                .map(|j| format!("{} {:.4}", j.joint, j.free_run_rmse_rad))
                .collect::<Vec<_>>()
                .join(", ")
        );
        for n in &self.notes {
            s += &format!("# Note: {n}.\n");
        }
        // the fitted keys, their values read through the sections' own serde names
        let speeds = ["swing_speed_rad_s", "boom_raise_speed_rad_s", "boom_lower_speed_rad_s", "arm_speed_rad_s"];
        let ratios = ["arm_speed_ratio_negative", "bucket_speed_rad_s", "bucket_speed_ratio_negative"];
        let links = ["boom_foot_x_m", "boom_foot_z_m", "boom_m", "arm_m", "bucket_m"];
        let mut exc_keys: Vec<&str> = if self.links.is_some() { links.to_vec() } else { Vec::new() };
        exc_keys.extend(speeds.iter().chain(&ratios));
        let mut act_keys = vec!["dead_time_s", "lag_s", "swing_lag_s", "deadband"];
        if self.actuator.valve_exponent != 1.0 {
            act_keys.push("valve_exponent");
        }
        let section = |name: &str, table: toml::Table, keys: &[&str], s: &mut String| {
            *s += &format!("[{name}]\n");
            for k in keys {
                let v = table.get(*k).and_then(toml::Value::as_float).expect("a float key of the section");
                *s += &format!("{k} = {}\n", sig4(v));
            }
        };
        let exc = toml::Table::try_from(&self.excavator).expect("serialisable");
        let act = toml::Table::try_from(&self.actuator).expect("serialisable");
        section("excavator", exc, &exc_keys, &mut s);
        s += "\n";
        section("actuator", act, &act_keys, &mut s);
        if self.sensor.delay_s > 0.0 {
            s += &format!("\n[sensor]\ndelay_s = {}\n", sig4(self.sensor.delay_s));
        }
        s
    }

    /// The fit report as aligned text.
    pub fn table(&self) -> String {
        let mut s = format!(
            "log: {} rows in {} segment(s), {:.1} s at {} s; {} rows held out\n\
             delay from command to reading {:.3} s (95 %: {:.3}..{:.3} s): dead time {:.3} s + sensor {:.3} s\n",
            self.rows,
            self.segments,
            self.duration_s,
            self.control_dt_s,
            self.holdout_rows,
            self.loop_delay_s,
            self.loop_delay_interval_s[0],
            self.loop_delay_interval_s[1],
            self.dead_time_s,
            self.sensor_delay_s
        );
        s += &format!(
            "{:<7} {:>13} {:>15} {:>15} {:>15} {:>17} {:>17} {:>10} {:>10}\n",
            "joint",
            "delay_s",
            "lag_s",
            "deadband",
            "valve_k",
            "speed_pos_rad_s",
            "speed_neg_rad_s",
            "1step_rad",
            "free_rad"
        );
        let pm = |e: &Estimate| format!("{:.4}±{:.4}", e.value, e.se);
        for j in &self.joints {
            s += &format!(
                "{:<7} {:>13} {:>15} {:>15} {:>15} {:>17} {:>17} {:>10.5} {:>10.4}\n",
                j.joint,
                format!("{:.3}", j.dead_time_s),
                pm(&j.lag_s),
                pm(&j.deadband),
                pm(&j.valve_exponent),
                pm(&j.speed_pos_rad_s),
                pm(&j.speed_neg_rad_s),
                j.one_step_rmse_rad,
                j.free_run_rmse_rad
            );
        }
        if let Some(l) = &self.links {
            s += &format!(
                "links, m: boom {} arm {} bucket {} foot x {} z {}; tip rmse fit {:.4}, held out {:.4}\n",
                pm(&l.boom_m),
                pm(&l.arm_m),
                pm(&l.bucket_m),
                pm(&l.boom_foot_x_m),
                pm(&l.boom_foot_z_m),
                l.fit_rmse_m,
                l.holdout_rmse_m
            );
        }
        self.notes.iter().for_each(|n| s += &format!("note: {n}\n"));
        s
    }
}

#[cfg(test)]
mod tests;
