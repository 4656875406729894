//! What `identify` found, as the report it prints (`table`, JSON through serde) and as the
//! machine file it writes (`machine_toml`).

use super::{HOLDOUT, replay};
use crate::sim::learned::LearnedActuator;
use crate::sim::{ActuatorParams, ExcavatorParams, Machine, N_JOINTS, PerJoint, SensorParams};
use serde::Serialize;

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

/// One model class's score.
#[derive(Clone, Debug, Serialize)]
pub struct ClassReport {
    pub class: &'static str,
    /// Σ_j n ln(SSR/n) + p ln n over the fit rows' increments: lower is better (none for
    /// the learned model, fitted on the free run).
    pub bic: Option<f64>,
    /// The free run from the first held-out reading (the rows before driving the channels'
    /// state), per joint.
    pub held_out: Vec<replay::JointFit>,
}

/// One joint of the hydraulic class: its own dead time and lag, and its valve curve each way,
/// (|u|, fraction of the speed limit) from where motion starts to where it saturates.
#[derive(Clone, Debug, Serialize)]
pub struct ChannelReport {
    pub joint: &'static str,
    pub dead_time_s: f64,
    pub lag_s: f64,
    pub speed_pos_rad_s: f64,
    pub speed_neg_rad_s: f64,
    pub valve_pos: Vec<[f64; 2]>,
    pub valve_neg: Vec<[f64; 2]>,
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
    /// The model class the file holds (`first-order` or `hydraulic`), and each class fitted
    /// with its information criterion and its held-out free run (as `replay` scores it).
    pub class: &'static str,
    pub classes: Vec<ClassReport>,
    /// The hydraulic class's fit per joint, when fitted.
    pub channels: Option<Vec<ChannelReport>>,
    /// Where the machine file cannot say what the fit found (a joint that differs from the
    /// others where the file has one key for them).
    pub notes: Vec<String>,
    /// The learned actuator model (`--learned`), the joints whose network does not beat the
    /// class on the held-out rows left out.
    #[serde(skip)]
    pub learned: Option<LearnedActuator>,
    #[serde(skip)]
    pub excavator: ExcavatorParams,
    #[serde(skip)]
    pub actuator: ActuatorParams,
    #[serde(skip)]
    pub sensor: SensorParams,
}

/// `x` to four significant digits, in a form TOML reads as a float.
fn sig4(x: f64) -> String {
    let r: f64 = format!("{x:.3e}").parse().unwrap_or(x);
    format!("{r:?}")
}

/// A float or nested arrays of floats, each to four significant digits.
fn toml_sig4(v: &toml::Value) -> String {
    match v {
        toml::Value::Array(a) => format!("[{}]", a.iter().map(toml_sig4).collect::<Vec<_>>().join(", ")),
        v => sig4(v.as_float().expect("a float key of the section")),
    }
}

impl Report {
    /// The machine file: a config with only machine sections, its provenance in comments.
    pub fn machine_toml(&self, log_name: &str) -> String {
        let mut s = format!(
            "# Identified by `excavator-rl identify` from {log_name}: {} rows, {:.1} s, control period {} s.\n\
             # Model class: {}. Held-out rows {} (the last {:.0} %), free-run NRMSE fit per joint, %: {}.\n",
            self.rows,
            self.duration_s,
            self.control_dt_s,
            self.class,
            self.holdout_rows,
            HOLDOUT * 100.0,
            self.classes
                .iter()
                .find(|c| c.class == self.class)
                .map(|c| c.held_out.iter().map(|j| format!(
                    "{} {}",
                    j.joint,
                    j.fit_percent.map_or("-".into(), |f| format!("{f:.1}"))
                )))
                .into_iter()
                .flatten()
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
        let a = &self.actuator;
        let mut act_keys = vec!["dead_time_s", "lag_s"];
        if matches!(a.lag_s, PerJoint::One(_)) {
            act_keys.push("swing_lag_s");
        }
        if (0..N_JOINTS).any(|j| a.valve_table.joint(j).is_none()) {
            act_keys.push("deadband");
        }
        if a.valve_exponent != 1.0 {
            act_keys.push("valve_exponent");
        }
        if a.pump_flow_l_min > 0.0 {
            act_keys.extend(["pump_flow_l_min", "joint_flow_l_min"]);
        }
        if a.boom_load_factor > 0.0 {
            act_keys.push("boom_load_factor");
        }
        let section = |name: &str, table: &toml::Table, keys: &[&str], s: &mut String| {
            *s += &format!("[{name}]\n");
            for k in keys {
                *s += &format!("{k} = {}\n", toml_sig4(&table[*k]));
            }
        };
        // the fitted keys to four digits, then every other key where the machine is not the
        // nominal one (the base's, exactly)
        let rest = |table: &toml::Table, nominal: toml::Table, keys: &[&str], s: &mut String| {
            for (k, v) in table.iter().filter(|(k, v)| !keys.contains(&k.as_str()) && !v.is_table()) {
                if nominal.get(k) != Some(v) {
                    *s += &format!("{k} = {v}\n");
                }
            }
        };
        let exc = toml::Table::try_from(&self.excavator).expect("serialisable");
        let act = toml::Table::try_from(a).expect("serialisable");
        let sensor = toml::Table::try_from(&self.sensor).expect("serialisable");
        let nominal = Machine::default();
        fn nominal_of<T: Serialize>(v: &T) -> toml::Table {
            toml::Table::try_from(v).expect("serialisable")
        }
        section("excavator", &exc, &exc_keys, &mut s);
        rest(&exc, nominal_of(&nominal.excavator), &exc_keys, &mut s);
        s += "\n";
        section("actuator", &act, &act_keys, &mut s);
        // beside four lags the swing's is the first (a config holding both is refused)
        let mut written = act_keys.clone();
        written.push("swing_lag_s");
        rest(
            &act,
            nominal_of(&nominal.actuator),
            if act_keys.contains(&"swing_lag_s") { &act_keys } else { &written },
            &mut s,
        );
        if let Some(toml::Value::Table(tables)) = act.get("valve_table") {
            for (joint, t) in tables {
                let t = t.as_table().expect("a joint's tables");
                s += "\n";
                section(&format!("actuator.valve_table.{joint}"), t, &["pos", "neg"], &mut s);
            }
        }
        if let Some(toml::Value::Table(t)) = act.get("angle_gain") {
            let joints: Vec<&str> = t.keys().map(String::as_str).collect();
            s += "\n";
            section("actuator.angle_gain", t, &joints, &mut s);
        }
        let mut sensor_text = String::new();
        rest(&sensor, nominal_of(&nominal.sensor), &[], &mut sensor_text);
        if !sensor_text.is_empty() {
            s += &format!("\n[sensor]\n{sensor_text}");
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
        if let Some(ch) = &self.channels {
            s += &format!(
                "hydraulic class (each joint its own dead time, lag and valve table):\n{:<7} {:>11} {:>8} {:>15} {:>15}  {}\n",
                "joint",
                "dead_time_s",
                "lag_s",
                "speed_pos_rad_s",
                "speed_neg_rad_s",
                "valve + / - from |u| where motion starts to saturation"
            );
            let span = |t: &[[f64; 2]]| {
                t.first().zip(t.last()).map_or("-".into(), |(a, b)| format!("{:.2}..{:.2}", a[0], b[0]))
            };
            for c in ch {
                s += &format!(
                    "{:<7} {:>11.3} {:>8.4} {:>15.4} {:>15.4}  {} / {}\n",
                    c.joint,
                    c.dead_time_s,
                    c.lag_s,
                    c.speed_pos_rad_s,
                    c.speed_neg_rad_s,
                    span(&c.valve_pos),
                    span(&c.valve_neg)
                );
            }
        }
        let a = &self.actuator;
        if self.class == "hydraulic" && (a.pump_flow_l_min > 0.0 || a.boom_load_factor > 0.0) {
            let q = a.joint_flow_l_min.map(|q| format!("{q:.0}")).join(" / ");
            s += &format!(
                "coupling: pump {:.0} L/min against draws {q} L/min (only the ratios are identified), boom load factor {:.3}\n",
                a.pump_flow_l_min, a.boom_load_factor
            );
        }
        s += "held-out free run, NRMSE fit % per joint (as replay scores it):\n";
        for c in &self.classes {
            let fits: Vec<String> = c
                .held_out
                .iter()
                .map(|j| format!("{} {}", j.joint, j.fit_percent.map_or("-".into(), |f| format!("{f:.1}"))))
                .collect();
            let chosen = if c.class == self.class { " <- written" } else { "" };
            let bic = c.bic.map_or(String::new(), |b| format!("  (BIC {b:.0})"));
            s += &format!("  {:<12} {}{bic}{chosen}\n", c.class, fits.join(", "));
        }
        self.notes.iter().for_each(|n| s += &format!("note: {n}\n"));
        s
    }
}
