//! The experiment configuration: one TOML file with the sections
//! `[excavator] [actuator] [sensor] [env] [reward] [agent] [train] [eval] [randomize]`. Every key has a
//! default, documented on its struct and in docs/config.md (a test keeps the two in step);
//! unknown keys are errors; `validate` names the key.
//! A file may start with `base = "other.toml"` (relative to itself): the other file's keys
//! become its defaults, so a preset states only what it changes.

use crate::error::Error;
use crate::eval::EvalParams;
use crate::limits;
use crate::nn::AdamParams;
use crate::rl::{agent::AgentParams, trainer::TrainParams};
use crate::sim::{ActuatorParams, ExcavatorParams, RandomizeParams, SensorParams};
use crate::task::env::EnvParams;
use crate::task::reward::RewardParams;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Another config file this one extends, relative to this file's directory; its keys are
    /// this file's defaults (tables merge key by key, any other value is replaced). Resolved
    /// by `load`, so never set in a loaded or saved config.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    pub excavator: ExcavatorParams,
    pub actuator: ActuatorParams,
    pub sensor: SensorParams,
    pub env: EnvParams,
    pub reward: RewardParams,
    pub agent: AgentParams,
    pub train: TrainParams,
    pub eval: EvalParams,
    pub randomize: RandomizeParams,
}

/// A config problem as an input error: the file and what is wrong (the parser's message
/// with its line, or the key and the reason).
fn parse_err(file: &str, message: impl std::fmt::Display) -> Error {
    Error::Input(format!("{file}: {message}"))
}

fn invalid(file: &str, Bad(key, reason): Bad) -> Error {
    Error::Input(format!("{file}: [{key}] {reason}"))
}

/// A failed check: the dotted key inside its section and why.
struct Bad(String, String);

fn check(ok: bool, key: &str, reason: impl Into<String>) -> Result<(), Bad> {
    if ok { Ok(()) } else { Err(Bad(key.to_string(), reason.into())) }
}

fn positive(x: f64, key: &str) -> Result<(), Bad> {
    check(x > 0.0 && x.is_finite(), key, format!("must be > 0, got {}", limits::num(x)))
}

fn non_negative(x: f64, key: &str) -> Result<(), Bad> {
    check(x >= 0.0 && x.is_finite(), key, format!("must be >= 0, got {}", limits::num(x)))
}

fn probability(x: f64, key: &str) -> Result<(), Bad> {
    check((0.0..=1.0).contains(&x), key, format!("must be in [0, 1], got {}", limits::num(x)))
}

fn range(lo: f64, hi: f64, key_lo: &str, key_hi: &str) -> Result<(), Bad> {
    let (a, b) = (limits::num(lo), limits::num(hi));
    check(lo < hi, key_lo, format!("{key_lo} = {a} must be below {key_hi} = {b} (empty range)"))
}

fn hidden(h: &[usize], key: &str) -> Result<(), Bad> {
    check(!h.is_empty(), key, "needs at least one hidden layer")?;
    let n = h.len();
    check(n <= limits::MAX_HIDDEN_LAYERS, key, format!("{n} layers, at most {} allowed", limits::MAX_HIDDEN_LAYERS))?;
    let widths = (1..=limits::MAX_WIDTH).contains(&h.iter().copied().max().unwrap_or(1)) && h.iter().all(|&w| w > 0);
    check(
        widths,
        key,
        format!("layer sizes must be in 1..={}, got {}", limits::MAX_WIDTH, limits::quote(&format!("{h:?}"))),
    )
}

/// An integer key in 1..=max.
fn count(n: usize, max: usize, key: &str) -> Result<(), Bad> {
    check((1..=max).contains(&n), key, format!("must be in 1..={max}, got {n}"))
}

fn adam(a: &AdamParams, key: &str) -> Result<(), Bad> {
    positive(a.lr, &format!("{key}.lr"))?;
    check(
        (0.0..1.0).contains(&a.beta1),
        &format!("{key}.beta1"),
        format!("must be in [0, 1), got {}", limits::num(a.beta1)),
    )?;
    check(
        (0.0..1.0).contains(&a.beta2),
        &format!("{key}.beta2"),
        format!("must be in [0, 1), got {}", limits::num(a.beta2)),
    )?;
    positive(a.eps, &format!("{key}.eps"))
}

/// The presets of `configs/`, compiled in: `--config NAME` (or `base = "NAME.toml"`) finds
/// them when no such file exists, so the binary works outside the repository.
pub const PRESETS: [(&str, &str); 16] = [
    ("td3_independent", include_str!("../configs/td3_independent.toml")),
    ("td3_euclidean", include_str!("../configs/td3_euclidean.toml")),
    ("ddpg_independent", include_str!("../configs/ddpg_independent.toml")),
    ("td3_independent_17", include_str!("../configs/td3_independent_17.toml")),
    ("td3_independent_randomize", include_str!("../configs/td3_independent_randomize.toml")),
    ("paper", include_str!("../configs/paper.toml")),
    ("quick", include_str!("../configs/quick.toml")),
    ("robust_links_plus10", include_str!("../configs/robust_links_plus10.toml")),
    ("robust_lag_x2", include_str!("../configs/robust_lag_x2.toml")),
    ("robust_dead_time_x2", include_str!("../configs/robust_dead_time_x2.toml")),
    ("robust_deadband_x2", include_str!("../configs/robust_deadband_x2.toml")),
    ("robust_speeds_plus20", include_str!("../configs/robust_speeds_plus20.toml")),
    ("robust_speeds_minus20", include_str!("../configs/robust_speeds_minus20.toml")),
    ("robust_combined", include_str!("../configs/robust_combined.toml")),
    ("robust_sensors", include_str!("../configs/robust_sensors.toml")),
    ("bench_peers", include_str!("../configs/bench_peers.toml")),
];

/// The embedded preset a config argument names: a bare name (`quick`, `quick.toml`) with
/// nothing on disk under it (`files::embedded`).
fn preset(spec: &Path) -> Option<&'static str> {
    crate::files::embedded(spec, &[], ".toml", &PRESETS).copied()
}

impl Config {
    /// Read, resolve its `base` chain, parse and validate a config file, or an embedded
    /// preset by name (`PRESETS`).
    pub fn load(path: &Path) -> Result<Self, Error> {
        let file = path.display().to_string();
        let table = Self::load_table(path, &mut Vec::new())?;
        let cfg: Config = toml::Value::Table(table).try_into().map_err(|e| parse_err(&file, e))?;
        cfg.validate().map_err(|b| invalid(&file, b))?;
        Ok(cfg)
    }

    /// A file's keys merged over its base's. Each file is first parsed on its own as a
    /// `Config`, so an unknown key or a wrong type is reported with its file and line.
    fn load_table(path: &Path, chain: &mut Vec<std::path::PathBuf>) -> Result<toml::Table, Error> {
        let file = path.display().to_string();
        let text = match preset(path) {
            Some(text) => text.to_string(),
            None => limits::read_text_bounded(path, limits::MAX_CONFIG_BYTES, "config")?,
        };
        // the file as it resolves, to find loops; as given where it cannot be resolved (a
        // working directory longer than PATH_MAX): the depth bound ends any chain then
        let canonical = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        if chain.contains(&canonical) {
            return Err(parse_err(&chain[0].display().to_string(), format!("`base` chain loops back to {file}")));
        }
        if chain.len() == limits::MAX_BASE_DEPTH {
            let why = format!("`base` chain longer than {} files (at {file})", limits::MAX_BASE_DEPTH);
            return Err(parse_err(&chain[0].display().to_string(), why));
        }
        chain.push(canonical);
        let parse = |e: toml::de::Error| parse_err(&file, e);
        let layer: Config = toml::from_str(&text).map_err(parse)?;
        let mut table: toml::Table = toml::from_str(&text).map_err(parse)?;
        let Some(base) = layer.base else { return Ok(table) };
        table.remove("base");
        let base_path = path.parent().unwrap_or(Path::new(".")).join(&base);
        // a bare base name that is no file beside this one is an embedded preset
        let base_path = if !crate::files::on_disk(&base_path) && preset(Path::new(&base)).is_some() {
            base.into()
        } else {
            base_path
        };
        let mut merged = Self::load_table(&base_path, chain)?;
        merge(&mut merged, table);
        Ok(merged)
    }

    /// Parse and validate a config given as text (a model file's resolved config).
    pub fn parse(file: &str, text: &str) -> Result<Self, Error> {
        let cfg: Config = toml::from_str(text).map_err(|e| parse_err(file, e))?;
        check(cfg.base.is_none(), "base", "is resolved by reading a config file, not here")
            .map_err(|b| invalid(file, b))?;
        cfg.validate().map_err(|b| invalid(file, b))?;
        Ok(cfg)
    }

    /// This config with `--set section.key=value` overrides applied (the value is TOML: a
    /// number, `true`, `[1, 2]`, `"text"`; a bare word is a string), validated like a file.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self, Error> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut table: toml::Table = toml::from_str(&self.to_toml()).expect("a config is a table");
        for set in sets {
            let what = format!("--set {}", limits::quote(set));
            let (key, value) =
                set.split_once('=').ok_or_else(|| Error::Input(format!("{what}: expected section.key=value")))?;
            if set.chars().any(char::is_control) {
                // `1\nother = 2` would set a second key, or be cut at the line's end
                return Err(Error::Input(format!("{what}: a line break or control character in the value")));
            }
            let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
                Ok(mut t) if t.len() == 1 => t.remove("v").expect("the key v"),
                Ok(_) => return Err(Error::Input(format!("{what}: one value, not several keys"))),
                Err(_) => toml::Value::String(value.to_string()),
            };
            let parts: Vec<&str> = key.trim().split('.').collect();
            if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
                return Err(Error::Input(format!("{what}: the key must be section.key, as in docs/config.md")));
            }
            let mut layer = toml::Table::new();
            let mut t = &mut layer;
            for p in &parts[..parts.len() - 1] {
                t = t
                    .entry(p.to_string())
                    .or_insert_with(|| toml::Table::new().into())
                    .as_table_mut()
                    .expect("a table");
            }
            t.insert(parts[parts.len() - 1].to_string(), value);
            // the override alone first, so an unknown key or a wrong type is named as such
            toml::Value::Table(layer.clone())
                .try_into::<Config>()
                .map_err(|e| Error::Input(format!("{what}: {}", e.message())))?;
            merge(&mut table, layer);
        }
        let cfg: Config = toml::Value::Table(table).try_into().map_err(|e| parse_err("--set", e))?;
        cfg.validate().map_err(|b| invalid("--set", b))?;
        Ok(cfg)
    }

    /// The resolved config as TOML (every key, defaults filled in).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    fn validate(&self) -> Result<(), Bad> {
        self.validate_machine()?;
        self.validate_env()?;
        self.validate_learning()
    }

    fn validate_machine(&self) -> Result<(), Bad> {
        let x = &self.excavator;
        for (v, k) in [(x.boom_m, "boom_m"), (x.arm_m, "arm_m"), (x.bucket_m, "bucket_m")] {
            positive(v, &format!("excavator.{k}"))?;
        }
        range(x.boom_min_rad, x.boom_max_rad, "excavator.boom_min_rad", "excavator.boom_max_rad")?;
        range(x.arm_min_rad, x.arm_max_rad, "excavator.arm_min_rad", "excavator.arm_max_rad")?;
        range(x.bucket_min_rad, x.bucket_max_rad, "excavator.bucket_min_rad", "excavator.bucket_max_rad")?;
        for (v, k) in [
            (x.swing_speed_rad_s, "swing_speed_rad_s"),
            (x.boom_raise_speed_rad_s, "boom_raise_speed_rad_s"),
            (x.boom_lower_speed_rad_s, "boom_lower_speed_rad_s"),
            (x.arm_speed_rad_s, "arm_speed_rad_s"),
            (x.bucket_speed_rad_s, "bucket_speed_rad_s"),
        ] {
            positive(v, &format!("excavator.{k}"))?;
        }
        let a = &self.actuator;
        check(
            (0.0..1.0).contains(&a.deadband),
            "actuator.deadband",
            format!("must be in [0, 1), got {}", limits::num(a.deadband)),
        )?;
        non_negative(a.dead_time_s, "actuator.dead_time_s")?;
        non_negative(a.lag_s, "actuator.lag_s")?;
        non_negative(a.swing_lag_s, "actuator.swing_lag_s")?;
        count(a.substeps, limits::MAX_SUBSTEPS, "actuator.substeps")?;
        let (lo, hi) = limits::CONTROL_DT_S;
        let dt = self.env.control_dt_s;
        check(
            (lo..=hi).contains(&dt),
            "env.control_dt_s",
            format!("must be in [{lo}, {hi}] s, got {}", limits::num(dt)),
        )?;
        // the dead-time line holds one slot per sub-step of the dead time
        let slots = a.dead_time_s / (dt / a.substeps as f64);
        check(
            slots <= limits::MAX_DELAY_SLOTS,
            "actuator.dead_time_s",
            format!(
                "{} s is {slots:.3e} sub-steps of {:.3e} s to hold in the dead-time line, at most {:.0e}",
                a.dead_time_s,
                dt / a.substeps as f64,
                limits::MAX_DELAY_SLOTS
            ),
        )?;
        let s = &self.sensor;
        non_negative(s.joint_noise_rad, "sensor.joint_noise_rad")?;
        non_negative(s.tip_noise_m, "sensor.tip_noise_m")?;
        non_negative(s.delay_s, "sensor.delay_s")?;
        // the line holds one reading per control step of the delay
        let max = limits::MAX_SENSOR_DELAY_S;
        check(s.delay_s <= max, "sensor.delay_s", format!("must be at most {max} s, got {}", limits::num(s.delay_s)))
    }

    fn validate_env(&self) -> Result<(), Bad> {
        let e = &self.env; // env.control_dt_s: with the machine's, the dead-time line depends on it
        check(e.episode_steps >= 1, "env.episode_steps", "must be >= 1")?;
        let r = &e.region;
        range(r.reach_min_m, r.reach_max_m, "env.region.reach_min_m", "env.region.reach_max_m")?;
        range(r.azimuth_min_rad, r.azimuth_max_rad, "env.region.azimuth_min_rad", "env.region.azimuth_max_rad")?;
        range(r.z_min_m, r.z_max_m, "env.region.z_min_m", "env.region.z_max_m")?;
        if let Some((k, why)) = self.randomize.invalid() {
            return Err(Bad(format!("randomize.{k}"), why));
        }
        let widest = self.actuator.deadband * self.randomize.deadband_factor[1];
        check(
            widest < 1.0,
            "randomize.deadband_factor",
            format!("gives a deadband of {}, not below 1", limits::num(widest)),
        )?;
        // every corner of the region must be reachable with the bucket vertical, by the
        // nominal machine and by the smallest and largest randomised ones
        let [lo, hi] = self.randomize.link_factor;
        for (f, who) in [(1.0, "env.region"), (lo, "randomize.link_factor"), (hi, "randomize.link_factor")] {
            let exc = RandomizeParams::scaled_links(&self.excavator, f);
            for reach in [r.reach_min_m, r.reach_max_m] {
                for az in [r.azimuth_min_rad, r.azimuth_max_rad] {
                    for z in [r.z_min_m, r.z_max_m] {
                        let p = Vector3::new(reach * az.cos(), reach * az.sin(), z);
                        if let Err(err) = exc.inverse_vertical(&p) {
                            let why =
                                format!("region corner ({reach}, {az:.3} rad, {z}) unreachable with links x{f}: {err}");
                            return Err(Bad(who.into(), why));
                        }
                    }
                }
            }
        }
        let g = &e.targets;
        non_negative(g.max_speed_m_s, "env.targets.max_speed_m_s")?;
        probability(g.static_prob, "env.targets.static_prob")?;
        positive(g.static_hold_min_s, "env.targets.static_hold_min_s")?;
        let (lo, hi) = (g.static_hold_min_s, g.static_hold_max_s + 1e-12);
        range(lo, hi, "env.targets.static_hold_min_s", "env.targets.static_hold_max_s")?;
        positive(g.jump_max_m, "env.targets.jump_max_m")?;
        for (j, &a) in e.action_scale.iter().enumerate() {
            check(
                a > 0.0 && a <= 1.0,
                "env.action_scale",
                format!("entry {j} must be in (0, 1], got {}", limits::num(a)),
            )?;
        }
        if let Some((k, why)) = e.obs.invalid() {
            return Err(Bad(k.into(), why));
        }
        non_negative(self.reward.c1, "reward.c1")?;
        non_negative(self.reward.c2, "reward.c2")?;
        non_negative(self.reward.action_cost, "reward.action_cost")?;
        non_negative(self.reward.precision_weight, "reward.precision_weight")?;
        positive(self.reward.precision_scale_m, "reward.precision_scale_m")?;
        let v = &self.eval;
        non_negative(v.settle_s, "eval.settle_s")?;
        let settle = v.settle_s / e.control_dt_s;
        check(
            settle <= limits::MAX_EVAL_STEPS,
            "eval.settle_s",
            format!(
                "{} s is {settle:.3e} control steps, at most {:.0e} per rollout",
                v.settle_s,
                limits::MAX_EVAL_STEPS
            ),
        )?;
        positive(v.ik_gain_per_s, "eval.ik_gain_per_s")?;
        let home = Vector3::from(v.home_tip_m);
        self.excavator
            .inverse_vertical(&home)
            .map_err(|err| Bad("eval.home_tip_m".into(), format!("{:?} unreachable: {err}", v.home_tip_m)))?;
        Ok(())
    }

    fn validate_learning(&self) -> Result<(), Bad> {
        let a = &self.agent;
        hidden(&a.actor_hidden, "agent.actor_hidden")?;
        hidden(&a.critic1_hidden, "agent.critic1_hidden")?;
        hidden(&a.critic2_hidden, "agent.critic2_hidden")?;
        adam(&a.actor_adam, "agent.actor_adam")?;
        adam(&a.critic_adam, "agent.critic_adam")?;
        check(
            (0.0..=1.0).contains(&a.gamma),
            "agent.gamma",
            format!("must be in [0, 1], got {}", limits::num(a.gamma)),
        )?;
        check(a.tau > 0.0 && a.tau <= 1.0, "agent.tau", format!("must be in (0, 1], got {}", limits::num(a.tau)))?;
        count(a.batch_size, limits::MAX_BATCH, "agent.batch_size")?;
        non_negative(a.policy_noise, "agent.policy_noise")?;
        non_negative(a.noise_clip, "agent.noise_clip")?;
        check(a.policy_delay >= 1, "agent.policy_delay", "must be >= 1")?;
        count(a.n_step, limits::MAX_N_STEP, "agent.n_step")?;
        probability(a.actor_average_tau, "agent.actor_average_tau")?;
        non_negative(a.actor_smooth_temporal, "agent.actor_smooth_temporal")?;
        let t = &self.train;
        let max = limits::MAX_TOTAL_STEPS;
        check(
            (1..=max).contains(&t.total_steps),
            "train.total_steps",
            format!("must be in 1..={max}, got {}", t.total_steps),
        )?;
        check(
            t.buffer_size >= a.batch_size,
            "train.buffer_size",
            format!("must be >= agent.batch_size = {}, got {}", a.batch_size, t.buffer_size),
        )?;
        check(
            t.learning_starts >= a.batch_size as u64,
            "train.learning_starts",
            format!("must be >= agent.batch_size = {} (a batch needs that many transitions)", a.batch_size),
        )?;
        count(t.updates_per_step, limits::MAX_UPDATES_PER_STEP, "train.updates_per_step")?;
        non_negative(t.exploration_sigma, "train.exploration_sigma")?;
        if let Some(f) = t.lr_end_factor {
            check(f > 0.0 && f <= 1.0, "train.lr_end_factor", format!("must be in (0, 1], got {}", limits::num(f)))?;
        }
        positive(t.reward_scale, "train.reward_scale")?;
        probability(t.ou_theta, "train.ou_theta")?;
        check(t.eval_every_steps >= 1, "train.eval_every_steps", "must be >= 1")?;
        check(t.checkpoint_every_steps >= 1, "train.checkpoint_every_steps", "must be >= 1")
    }
}

/// `over`'s keys into `into`: tables merge key by key, any other value replaces.
fn merge(into: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (into.get_mut(&key), value) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, value) => {
                into.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests;
