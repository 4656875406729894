//! The experiment configuration: one TOML file with the sections
//! `[excavator] [actuator] [sensor] [env] [reward] [agent] [train] [eval] [randomize]` (and
//! `[controller.*]`, the machine the controller assumes, read from `controller_machine`). Every key has a
//! default, documented on its struct and in docs/config.md (a test keeps the two in step);
//! unknown keys are errors; `validate` names the key.
//! A file may start with `base = "other.toml"` (relative to itself): the other file's keys
//! become its defaults, so a preset states only what it changes.

use crate::error::Error;
use crate::eval::EvalParams;
use crate::limits::{self, Bad, check};
use crate::rl::{agent::AgentParams, trainer::TrainParams};
use crate::sim::{ActuatorParams, ExcavatorParams, Machine, RandomizeParams, SensorParams};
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
    /// `controller_machine = "m.toml"` (relative to this file, or a preset name): the machine
    /// the controller side assumes, read from that file's machine sections into `controller`
    /// by `load`, so never set in a loaded or saved config.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller_machine: Option<String>,
    /// The machine the controller side assumes when it is not the plant (an `identify`
    /// output): the residual's reference is designed on it, the IK view and the action map
    /// take its geometry and deadband, in training and in every evaluation of the model.
    /// None: the plant's own.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller: Option<Machine>,
}

impl Config {
    /// The plant: the machine sections `[excavator]`, `[actuator]`, `[sensor]`.
    pub fn machine(&self) -> Machine {
        Machine { excavator: self.excavator.clone(), actuator: self.actuator.clone(), sensor: self.sensor.clone() }
    }

    /// Make `m` the plant.
    pub fn set_machine(&mut self, m: Machine) {
        (self.excavator, self.actuator, self.sensor) = (m.excavator, m.actuator, m.sensor);
    }

    /// The machine the controller side assumes: `controller`, else the plant.
    pub fn assumed_machine(&self) -> Machine {
        self.controller.clone().unwrap_or_else(|| self.machine())
    }
}

/// A config problem as an input error: the file and what is wrong (the parser's message
/// with its line, or the key and the reason).
fn parse_err(file: &str, message: impl std::fmt::Display) -> Error {
    Error::Input(format!("{file}: {message}"))
}

fn invalid(file: &str, limits::Bad(key, reason): limits::Bad) -> Error {
    Error::Input(format!("{file}: [{key}] {reason}"))
}

/// The presets of `configs/`, compiled in: `--config NAME` (or `base = "NAME.toml"`) finds
/// them when no such file exists, so the binary works outside the repository.
pub const PRESETS: [(&str, &str); 20] = [
    ("td3_independent", include_str!("../configs/td3_independent.toml")),
    ("td3_euclidean", include_str!("../configs/td3_euclidean.toml")),
    ("ddpg_independent", include_str!("../configs/ddpg_independent.toml")),
    ("td3_independent_17", include_str!("../configs/td3_independent_17.toml")),
    ("td3_independent_randomized", include_str!("../configs/td3_independent_randomized.toml")),
    ("td3_independent_finetune", include_str!("../configs/td3_independent_finetune.toml")),
    ("td3_independent_adaptive", include_str!("../configs/td3_independent_adaptive.toml")),
    ("paper", include_str!("../configs/paper.toml")),
    ("paper_protocol", include_str!("../configs/paper_protocol.toml")),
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
    ("bench_peers_recommended", include_str!("../configs/bench_peers_recommended.toml")),
];

/// What a machine file may hold: its sections, and a base to extend.
const MACHINE_SECTIONS: [&str; 4] = ["base", "excavator", "actuator", "sensor"];

/// The machine presets of configs/machines/, found as `NAME` or `machines/NAME`.
pub const MACHINES: [(&str, &str); 6] = [
    ("nominal", include_str!("../configs/machines/nominal.toml")),
    ("worn", include_str!("../configs/machines/worn.toml")),
    ("lively", include_str!("../configs/machines/lively.toml")),
    ("long_arm", include_str!("../configs/machines/long_arm.toml")),
    ("heavy_hydraulic", include_str!("../configs/machines/heavy_hydraulic.toml")),
    ("logged_like", include_str!("../configs/machines/logged_like.toml")),
];

/// The embedded preset a config argument names: a bare name (`quick`, `quick.toml`) with
/// nothing on disk under it (`files::embedded`).
fn preset(spec: &Path) -> Option<&'static str> {
    let preset = crate::files::embedded(spec, &[], ".toml", &PRESETS);
    preset.or_else(|| crate::files::embedded(spec, &["machines"], ".toml", &MACHINES)).copied()
}

impl Config {
    /// Read, resolve its `base` chain, parse and validate a config file, or an embedded
    /// preset by name (`PRESETS`).
    pub fn load(path: &Path) -> Result<Self, Error> {
        Self::load_with(path, &mut Vec::new())
    }

    /// `load` below the files `chain` holds (one depth bound and one loop check for `base`
    /// and `controller_machine` together).
    fn load_with(path: &Path, chain: &mut Vec<std::path::PathBuf>) -> Result<Self, Error> {
        let file = path.display().to_string();
        let table = Self::load_table(path, chain)?;
        let mut cfg: Config = toml::Value::Table(table).try_into().map_err(|e| parse_err(&file, e))?;
        cfg.validate().map_err(|b| invalid(&file, b))?;
        cfg.load_learned(&file)?;
        Ok(cfg)
    }

    /// Read the plant's learned actuator file (`actuator.learned`, its path resolved).
    fn load_learned(&mut self, file: &str) -> Result<(), Error> {
        let Some(l) = &mut self.actuator.learned else { return Ok(()) };
        l.load().map_err(|e| match e {
            Error::Input(why) => Error::Input(format!("{file}: [actuator.learned] {why}")),
            e => e,
        })
    }

    /// A config file's text, or an embedded preset's; a name that is neither is refused
    /// with the list of the presets.
    fn read(path: &Path) -> Result<String, Error> {
        let file = path.display().to_string();
        Ok(match preset(path) {
            Some(text) => text.to_string(),
            // a name that is neither a file nor a preset (a file path keeps the OS's error)
            None if crate::files::is_missing_name(path, &["machines", "configs"]) => {
                let names: Vec<String> = PRESETS
                    .iter()
                    .map(|(n, _)| n.to_string())
                    .chain(MACHINES.iter().map(|(n, _)| format!("machines/{n}")))
                    .collect();
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                let hint = crate::files::no_such_name(path, ".toml", &names);
                return Err(Error::Input(format!("{file}: no such file, and not a preset: {hint}")));
            }
            None => limits::read_text_bounded(path, limits::MAX_CONFIG_BYTES, "config")?,
        })
    }

    /// The machine of a machine file (`controller_machine`, `--controller-machine`,
    /// `identify --base`, `replay --machine`): the file holds machine sections only, so a
    /// training config given there is refused, not read for its machine with the rest ignored.
    pub fn load_machine(path: &Path) -> Result<Machine, Error> {
        Self::load_machine_with(path, &mut Vec::new())
    }

    fn load_machine_with(path: &Path, chain: &mut Vec<std::path::PathBuf>) -> Result<Machine, Error> {
        let file = path.display().to_string();
        let table: toml::Table = toml::from_str(&Self::read(path)?).map_err(|e| parse_err(&file, e))?;
        if let Some(k) = table.keys().find(|k| !MACHINE_SECTIONS.contains(&k.as_str())) {
            return Err(Error::Input(format!(
                "{file}: [{k}] is not a machine's: a machine file holds [excavator], [actuator] and [sensor] \
                 (a whole config goes to --config)"
            )));
        }
        Ok(Self::load_with(path, chain)?.machine())
    }

    /// A file's keys merged over its base's. Each file is first parsed on its own as a
    /// `Config`, so an unknown key or a wrong type is reported with its file and line.
    fn load_table(path: &Path, chain: &mut Vec<std::path::PathBuf>) -> Result<toml::Table, Error> {
        let file = path.display().to_string();
        let text = Self::read(path)?;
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
        let act = table.get("actuator").and_then(toml::Value::as_table);
        let four_lags = act.and_then(|a| a.get("lag_s")).is_some_and(toml::Value::is_array);
        check(
            !(four_lags && act.is_some_and(|a| a.contains_key("swing_lag_s"))),
            "actuator.swing_lag_s",
            "lag_s gives four lags, the swing's first: give the swing's lag there or here, not in both",
        )
        .map_err(|b| invalid(&file, b))?;
        if let Some(m) = &layer.controller_machine {
            check(layer.controller.is_none(), "controller", "is given by `controller_machine` in this file already")
                .map_err(|b| invalid(&file, b))?;
            let target = Self::beside(path, m);
            let machine = match Self::load_machine_with(&target, &mut chain.clone()) {
                Ok(m) => m,
                Err(Error::Input(e)) => {
                    return Err(Error::Input(format!("{file}: controller_machine = {:?}: {e}", limits::quote(m))));
                }
                Err(e) => return Err(e),
            };
            table.remove("controller_machine");
            // the controller assumes the parametric model, never a learned plant's networks
            let machine = machine.parametric();
            table.insert("controller".into(), toml::Value::try_from(machine).expect("a machine is a table"));
        }
        if let Some(l) = &layer.actuator.learned {
            // the learned actuator file is beside the file that names it
            // (absolute: a model file's config names it from wherever it is read)
            let at = path.parent().unwrap_or(Path::new(".")).join(&l.path);
            let at = std::path::absolute(&at).unwrap_or(at);
            let act = table.get_mut("actuator").and_then(toml::Value::as_table_mut).expect("parsed above");
            act.insert("learned".into(), toml::Value::String(at.display().to_string()));
        }
        let Some(base) = layer.base else { return Ok(table) };
        table.remove("base");
        let mut merged = Self::load_table(&Self::beside(path, &base), chain)?;
        // a controller machine replaces the base's whole, never key by key
        if table.contains_key("controller") {
            merged.remove("controller");
        }
        merge(&mut merged, table);
        Ok(merged)
    }

    /// A file `name` refers to (`base`, `controller_machine`): beside `path`, or an embedded
    /// preset when a bare name is no file there.
    fn beside(path: &Path, name: &str) -> std::path::PathBuf {
        let near = path.parent().unwrap_or(Path::new(".")).join(name);
        if !crate::files::on_disk(&near) && preset(Path::new(name)).is_some() { name.into() } else { near }
    }

    /// Parse and validate a config given as text (a model file's resolved config).
    pub fn parse(file: &str, text: &str) -> Result<Self, Error> {
        let mut cfg: Config = toml::from_str(text).map_err(|e| parse_err(file, e))?;
        check(cfg.base.is_none(), "base", "is resolved by reading a config file, not here")
            .map_err(|b| invalid(file, b))?;
        check(cfg.controller_machine.is_none(), "controller_machine", "is resolved by reading a config file, not here")
            .map_err(|b| invalid(file, b))?;
        cfg.validate().map_err(|b| invalid(file, b))?;
        cfg.load_learned(file)?;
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
        let mut cfg: Config = toml::Value::Table(table).try_into().map_err(|e| parse_err("--set", e))?;
        cfg.validate().map_err(|b| invalid("--set", b))?;
        cfg.load_learned("--set")?;
        Ok(cfg)
    }

    /// The resolved config as TOML (every key, defaults filled in).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// Each section's own checks (beside its fields), then what spans sections.
    fn validate(&self) -> Result<(), Bad> {
        self.machine().check()?;
        self.env.check()?;
        self.reward.check()?;
        self.eval.check()?;
        self.agent.check()?;
        self.train.check()?;
        self.randomize.check()?;
        if let Some(m) = &self.controller {
            m.check().map_err(|Bad(k, why)| Bad(format!("controller.{k}"), why))?;
        }
        self.validate_across()
    }

    /// Checks of keys of several sections.
    fn validate_across(&self) -> Result<(), Bad> {
        let (a, e) = (&self.actuator, &self.env);
        let episode = e.residual && e.residual_model == crate::task::env::ResidualModel::Episode;
        check(
            self.controller.is_none() || !episode || self.randomize.is_off(),
            "controller",
            "fixes the machine the reference is designed on, and env.residual_model = \"episode\" redesigns it \
             on each episode's draw of [randomize]: keep one",
        )?;
        // the dead-time line holds one slot per sub-step of the dead time
        let h = e.control_dt_s / a.substeps as f64;
        let slots = a.max_dead_time_s() / h;
        check(
            slots <= limits::MAX_DELAY_SLOTS,
            "actuator.dead_time_s",
            format!(
                "{} s is {slots:.3e} sub-steps of {h:.3e} s to hold in the dead-time line, at most {:.0e}",
                a.max_dead_time_s(),
                limits::MAX_DELAY_SLOTS
            ),
        )?;
        let widest = a.deadband.values().fold(0.0, f64::max) * self.randomize.deadband_factor[1];
        check(
            widest < 1.0,
            "randomize.deadband_factor",
            format!("gives a deadband of {}, not below 1", limits::num(widest)),
        )?;
        // every corner of the region must be reachable with the bucket vertical, by the
        // nominal machine and by the smallest and largest randomised ones
        let r = &e.region;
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
        let v = &self.eval;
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
        let home = Vector3::from(v.home_tip_m);
        self.excavator
            .inverse_vertical(&home)
            .map_err(|err| Bad("eval.home_tip_m".into(), format!("{:?} unreachable: {err}", v.home_tip_m)))?;
        let (ag, t) = (&self.agent, &self.train);
        check(
            t.buffer_size >= ag.batch_size,
            "train.buffer_size",
            format!("must be >= agent.batch_size = {}, got {}", ag.batch_size, t.buffer_size),
        )?;
        check(
            t.learning_starts >= ag.batch_size as u64,
            "train.learning_starts",
            format!("must be >= agent.batch_size = {} (a batch needs that many transitions)", ag.batch_size),
        )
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
