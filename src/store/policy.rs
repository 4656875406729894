//! Policy files. A policy file holds the actor: for layer l = 0, 1, ... the tensors
//! `actor.{l}.weight` (f32, shape [n_out, n_in], PyTorch's `nn.Linear` layout) and
//! `actor.{l}.bias` ([n_out]); hidden layers ReLU, output tanh:
//! `a = tanh(W_L·relu(...relu(W_0·x + b_0)...) + b_L)`. The metadata carries the resolved
//! config (`config`, TOML), `obs_dim`, `act_dim` and the observation layout (`obs_layout`,
//! JSON), so the policy can be deployed outside this tool.

use super::{CHECKPOINT, CHECKPOINT_V1, CHECKPOINT_V2, CHECKPOINT_V3, CHECKPOINT_V4, POLICY, POLICY_V1};
use crate::config::Config;
use crate::error::Error;
use crate::nn::{Mlp, OutAct};
use crate::sim::N_JOINTS;
use crate::tensors::{Loaded, State, TensorBag};
use std::collections::HashMap;
use std::path::Path;

/// Metadata every model file carries.
pub fn policy_meta(cfg: &Config, obs_dim: usize, act_dim: usize) -> HashMap<String, String> {
    let layout = serde_json::to_string(&cfg.env.obs.layout()).expect("layout serialises");
    let mut meta = HashMap::new();
    if let Some(at) = cfg.env.reference_offset() {
        // a residual policy: action = clamp(obs[at..at + 4] + scale·actor(obs), ±1)
        let r = serde_json::json!({ "reference_action_offset": at, "scale": cfg.env.residual_scale });
        meta.insert("residual".to_string(), r.to_string());
    }
    meta.extend([
        ("format".to_string(), POLICY.to_string()),
        ("config".to_string(), cfg.to_toml()),
        ("obs_dim".to_string(), obs_dim.to_string()),
        ("act_dim".to_string(), act_dim.to_string()),
        ("obs_layout".to_string(), layout),
        ("hidden_activation".to_string(), "relu".to_string()),
        ("output_activation".to_string(), "tanh".to_string()),
        (
            "action".to_string(),
            format!(
                "normalised velocity commands in [-1, 1]: swing, boom, arm, bucket; valve command = action x {:?}{}",
                cfg.env.action_scale,
                if cfg.env.deadband_compensation { ", through the inverse of the valve deadband" } else { "" }
            ),
        ),
    ]);
    meta
}

/// Save a policy file: the actor and its metadata.
pub fn save_policy(path: &Path, actor: &Mlp, cfg: &Config) -> std::io::Result<()> {
    let mut bag = TensorBag::with_meta(policy_meta(cfg, actor.sizes[0], *actor.sizes.last().expect("layers")));
    actor.save_state("actor", &mut bag);
    bag.write(path)
}

/// A policy loaded from a file, with the config it was trained with.
pub struct Policy {
    pub actor: Mlp,
    pub config: Config,
}

impl Policy {
    /// The action on one observation (`obs_dim` values laid out as the model's
    /// `obs_layout`), as `act` gives it: the actor's output in [-1, 1], a residual policy's
    /// added to its observation's `reference_action` (`EnvParams::action`); none when the
    /// network's output is not finite. `ws`: `actor.workspace(1)`.
    pub fn act(&self, ws: &mut crate::nn::Workspace, obs: &[f32]) -> Option<[f32; N_JOINTS]> {
        let a = self.actor.forward_row(ws, obs);
        a.iter().all(|a| a.is_finite()).then(|| self.config.env.action(obs, a))
    }
}

/// The config a policy or checkpoint file carries, checked against its other metadata.
pub fn file_config(f: &Loaded, formats: &[&str]) -> Result<Config, Error> {
    let format = f.meta("format")?;
    if !formats.contains(&format.as_str()) {
        let shown: String = format.chars().take(60).collect();
        return Err(f.content_err(format!("metadata `format` is `{shown}`, expected one of {formats:?}")));
    }
    let text = f.meta("config")?;
    let v1 = format == POLICY_V1 || format == CHECKPOINT_V1;
    let text = if v1 { migrate_v1(&text).map_err(|e| f.content_err(e))? } else { text };
    let config = Config::parse(&format!("{} (metadata `config`)", f.file), &text)?;
    let number = |key: &str| -> Result<usize, Error> {
        f.meta(key)?.parse().map_err(|_| f.content_err(format!("metadata `{key}` is not a number")))
    };
    let obs_dim = config.env.obs.obs_dim();
    if number("obs_dim")? != obs_dim {
        return Err(f.content_err(format!("metadata obs_dim disagrees with its config ({obs_dim})")));
    }
    if number("act_dim")? != N_JOINTS {
        return Err(f.content_err(format!("metadata act_dim must be {N_JOINTS} (swing, boom, arm, bucket)")));
    }
    if !v1 {
        // what a deployment reads: each entry's name, width and scale (the docs may be reworded)
        let key = |e: &serde_json::Value| (e["name"].clone(), e["width"].clone(), e["scale"].clone());
        let want: Vec<_> = config.env.obs.layout().iter().map(|l| key(&serde_json::json!(l))).collect();
        let got: Option<Vec<serde_json::Value>> = serde_json::from_str(&f.meta("obs_layout")?).ok();
        if got.map(|g| g.iter().map(key).collect::<Vec<_>>()) != Some(want) {
            return Err(f.content_err("metadata `obs_layout` disagrees with its config's [env.obs]"));
        }
    }
    for (key, want) in [("hidden_activation", "relu"), ("output_activation", "tanh")] {
        if f.meta(key)? != want {
            return Err(f.content_err(format!("metadata `{key}` must be `{want}`")));
        }
    }
    Ok(config)
}

/// The shipped models of `models/`, compiled in: `--model NAME` finds them when no such file
/// exists, so the binary works outside the repository. The first is the recommended policy.
pub const SHIPPED_MODELS: [(&str, &[u8]); 6] = [
    ("td3_independent", include_bytes!("../../models/td3_independent.safetensors")),
    ("td3_euclidean", include_bytes!("../../models/td3_euclidean.safetensors")),
    ("ddpg_independent", include_bytes!("../../models/ddpg_independent.safetensors")),
    ("td3_independent_randomized", include_bytes!("../../models/td3_independent_randomized.safetensors")),
    ("td3_independent_17", include_bytes!("../../models/td3_independent_17.safetensors")),
    ("td3_independent_adaptive", include_bytes!("../../models/td3_independent_adaptive.safetensors")),
];

/// The embedded model a `--model` argument names: `NAME`, `NAME.safetensors` or
/// `models/NAME.safetensors` with nothing on disk under it (`files::embedded`).
pub fn shipped_model(spec: &Path) -> Option<&'static [u8]> {
    crate::files::embedded(spec, &["models"], ".safetensors", &SHIPPED_MODELS).copied()
}

/// Load a policy (or the actor of a training checkpoint), from a file or a shipped name.
pub fn load_policy(path: &Path) -> Result<Policy, Error> {
    let f = match shipped_model(path) {
        Some(bytes) => Loaded::from_bytes(path.display().to_string(), bytes.to_vec())?,
        // a name that is neither a file nor shipped (a file path keeps the OS's error)
        None if crate::files::is_missing_name(path, &["models"]) => {
            let names: Vec<&str> = SHIPPED_MODELS.iter().map(|(n, _)| *n).collect();
            let hint = crate::files::no_such_name(path, ".safetensors", &names);
            return Err(Error::Input(format!("{}: no such file, and not a shipped model: {hint}", path.display())));
        }
        None => Loaded::read(path)?,
    };
    let config =
        file_config(&f, &[POLICY, POLICY_V1, CHECKPOINT, CHECKPOINT_V4, CHECKPOINT_V3, CHECKPOINT_V2, CHECKPOINT_V1])?;
    let sizes = config.agent.actor_sizes(config.env.obs.obs_dim(), N_JOINTS);
    if f.n_layers("actor") != sizes.len() - 1 {
        return Err(f.content_err(format!(
            "has {} actor layers, its config says {} (sizes {sizes:?})",
            f.n_layers("actor"),
            sizes.len() - 1
        )));
    }
    let mut actor = Mlp { params: vec![0.0; Mlp::<f32>::count(&sizes)], sizes, out_act: OutAct::Tanh };
    actor.load_state("actor", &f)?;
    Ok(Policy { actor, config })
}

/// The options a v1 config may hold only at their off values (their results are in
/// docs/results.md, with the commit that still has them).
const RETIRED: [(&str, &str, &str); 12] = [
    ("env", "far_jump_prob", "0.0"),
    ("env", "obs_polar_error", "false"),
    ("env", "obs_error_average_s", "0.0"),
    ("env", "obs_error_average_scale_m", ""),
    ("reward", "tip_precision_weight", "0.0"),
    ("reward", "action_rate_cost", "0.0"),
    ("agent", "actor_preact_l2", "0.0"),
    ("agent", "critic_huber_delta", "0.0"),
    ("agent.actor_adam", "max_grad_norm", "0.0"),
    ("agent.critic_adam", "max_grad_norm", "0.0"),
    ("train", "exploration_episode_scale_min", "1.0"),
    ("train", "exploration_sigma_end", "none"),
];

/// A v1 config in today's keys: the observation flags become `[env.obs]`, the target
/// generator's keys `[env.targets]`; a retired option set to anything but off is an error.
pub fn migrate_v1(text: &str) -> Result<String, String> {
    let mut root: toml::Table = toml::from_str(text).map_err(|e| format!("metadata `config`: {e}"))?;
    for (section, key, off) in RETIRED {
        let mut table = Some(&mut root);
        for part in section.split('.') {
            table = table.and_then(|t| t.get_mut(part)).and_then(|v| v.as_table_mut());
        }
        let Some(value) = table.and_then(|t| t.remove(key)) else { continue };
        if !off.is_empty() && value.to_string() != off {
            return Err(format!(
                "written with `{section}.{key} = {value}`, an option this version no longer has; \
                 use the version at tag `retired-options` (commit a5b3e8c) for this file"
            ));
        }
    }
    let env = root.entry("env").or_insert_with(|| toml::Table::new().into());
    let env = env.as_table_mut().ok_or("metadata `config`: [env] is not a table")?;
    let mut take = |k: &str| env.remove(k);
    let flag = |v: Option<toml::Value>| v.and_then(|v| v.as_bool()).unwrap_or(false);
    let positive = |v: &Option<toml::Value>| v.as_ref().and_then(|v| v.as_float()).filter(|&x| x > 0.0);
    let (vel, err) = (flag(take("obs_target_velocity")), flag(take("obs_tip_error")));
    let (fine, terms) = (take("obs_fine_error_scale_m"), flag(take("obs_fine_term_errors")));
    let (joint, speed) = (take("obs_joint_target_scale_rad"), flag(take("obs_joint_speed")));
    let past = take("obs_past_commands").and_then(|v| v.as_integer()).unwrap_or(0);
    let mut obs = toml::Table::new();
    let mut features = vec!["tip", "target", "commands", "joint_angles", "arm_tip"];
    let on = [
        (vel, "target_velocity"),
        (err, "tip_error"),
        (positive(&fine).is_some(), "fine_error"),
        (terms, "term_errors"),
        (positive(&joint).is_some(), "joint_target"),
        (speed, "joint_speeds"),
        (past > 0, "past_commands"),
    ];
    features.extend(on.iter().filter(|(on, _)| *on).map(|(_, name)| *name));
    obs.insert("features".into(), features.into_iter().map(toml::Value::from).collect::<Vec<_>>().into());
    if let Some(x) = positive(&fine) {
        obs.insert("fine_error_scale_m".into(), x.into());
    }
    if let Some(x) = positive(&joint) {
        obs.insert("joint_target_scale_rad".into(), x.into());
    }
    if past > 0 {
        obs.insert("past_commands".into(), past.into());
    }
    let mut targets = toml::Table::new();
    for (old, new) in [
        ("target_max_speed_m_s", "max_speed_m_s"),
        ("static_prob", "static_prob"),
        ("static_hold_min_s", "static_hold_min_s"),
        ("static_hold_max_s", "static_hold_max_s"),
        ("jump_max_m", "jump_max_m"),
        ("start_on_tip", "start_on_tip"),
    ] {
        if let Some(v) = env.remove(old) {
            targets.insert(new.into(), v);
        }
    }
    if env.remove("terminate_below_z_m").is_some() {
        return Err("written with `env.terminate_below_z_m`, an option this version no longer has; \
                    use the version at tag `retired-options` (commit a5b3e8c) for this file"
            .into());
    }
    env.insert("obs".into(), obs.into());
    env.insert("targets".into(), targets.into());
    Ok(toml::to_string(&root).expect("a table serialises"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use safetensors::SafeTensors;

    #[test]
    fn policy_round_trips_with_documented_layout() {
        let dir = std::env::temp_dir().join(format!("exrl-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = Config::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let actor = Mlp::new(&cfg.agent.actor_sizes(17, 4), OutAct::Tanh, &mut rng);
        let path = dir.join("p.safetensors");
        save_policy(&path, &actor, &cfg).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let mut names = st.names();
        names.sort();
        assert_eq!(names.len(), 8);
        let w0 = st.tensor("actor.0.weight").unwrap();
        assert_eq!(w0.shape(), &[180, 17]);
        assert_eq!(st.tensor("actor.3.weight").unwrap().shape(), &[4, 180]);
        assert_eq!(st.tensor("actor.3.bias").unwrap().shape(), &[4]);
        // row-major [out, in]: element (o=1, i=2) is W[i=2, o=1] of the column-major storage
        let w = f32::from_le_bytes(w0.data()[4 * (17 + 2)..4 * (17 + 3)].try_into().unwrap());
        assert_eq!(w, actor.params[17 + 2]);
        let back = load_policy(&path).unwrap();
        assert_eq!(back.actor, actor);
        assert_eq!(back.config, cfg);
        // the layout, machine-readable: one entry per feature, widths summing to obs_dim
        let f = Loaded::read(&path).unwrap();
        let layout: Vec<serde_json::Value> = serde_json::from_str(&f.meta("obs_layout").unwrap()).unwrap();
        let names: Vec<&str> = layout.iter().map(|e| e["name"].as_str().unwrap()).collect();
        assert_eq!(names, ["tip", "target", "commands", "joint_angles", "arm_tip"]);
        assert_eq!(layout.iter().map(|e| e["width"].as_u64().unwrap()).sum::<u64>(), 17);
        assert_eq!(layout[0]["scale"], 5.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn same_policy_gives_the_same_bytes() {
        // Each save builds its metadata `HashMap` anew (a new hash seed, a new iteration
        // order); the sorted header makes the files equal anyway.
        let dir = std::env::temp_dir().join(format!("exrl-model-bytes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = Config::default();
        let actor =
            Mlp::new(&cfg.agent.actor_sizes(17, 4), OutAct::Tanh, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let files: Vec<Vec<u8>> = (0..4)
            .map(|i| {
                let path = dir.join(format!("p{i}.safetensors"));
                save_policy(&path, &actor, &cfg).unwrap();
                std::fs::read(&path).unwrap()
            })
            .collect();
        assert!(files.iter().all(|f| *f == files[0]));
        let n = u64::from_le_bytes(files[0][..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&files[0][8..8 + n]).unwrap();
        let keys = ["act_dim", "config", "format", "obs_dim"].map(|k| header.find(&format!("\"{k}\"")).unwrap());
        assert!(keys.is_sorted(), "metadata keys in sorted order: {keys:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A file of the first format (observation flags, target keys in [env]) loads with its
    /// 55-input actor and the config of the recommended preset of its time: today's without
    /// the target preview, with episodes starting on the tip, the swing at 0.15 of its stroke,
    /// the lag state as its speeds and 500k steps.
    #[test]
    fn v1_files_load_through_the_migration() {
        let data = Path::new(env!("CARGO_MANIFEST_DIR"));
        let old = load_policy(&data.join("tests/data/policy_v1.safetensors")).unwrap();
        assert_eq!(old.actor.sizes, [55, 64, 64, 4]);
        let mut preset = Config::load(&data.join("configs/td3_independent.toml")).unwrap();
        preset.env.obs.features.retain(|f| f.feature().name != "target_preview");
        preset.env.targets.start_on_tip = true;
        preset.env.action_scale[0] = 0.15;
        preset.env.speeds = crate::task::reference::Speeds::State;
        (preset.train.total_steps, preset.train.buffer_size) = (500_000, 500_000);
        preset.train.seed = old.config.train.seed;
        assert_eq!(old.config, preset);
        let err = migrate_v1("[reward]\naction_rate_cost = 0.5\n").unwrap_err();
        assert!(err.contains("reward.action_rate_cost = 0.5") && err.contains("retired-options"), "{err}");
        let off = migrate_v1("[agent]\ncritic_huber_delta = 0.0\n[env]\nobs_past_commands = 2\n").unwrap();
        let cfg = Config::parse("m.toml", &off).unwrap();
        assert!(
            cfg.env.obs.has(crate::task::obs::FeatureId::PAST_COMMANDS)
                && cfg.env.obs.past_commands == 2
                && cfg.env.obs.obs_dim() == 25
        );
    }

    #[test]
    fn metadata_that_disagrees_is_named() {
        let dir = std::env::temp_dir().join(format!("exrl-model-meta-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = Config::default();
        let actor =
            Mlp::new(&cfg.agent.actor_sizes(17, 4), OutAct::Tanh, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        for (key, value, want) in [
            ("act_dim", "3", "act_dim must be 4"),
            ("output_activation", "linear", "`output_activation` must be `tanh`"),
            ("format", "excavator-rl/policy-v9", "metadata `format` is `excavator-rl/policy-v9`"),
            ("obs_dim", "x", "metadata `obs_dim` is not a number"),
        ] {
            let mut bag = TensorBag::with_meta(policy_meta(&cfg, 17, 4));
            bag.meta.insert(key.into(), value.into());
            actor.save_state("actor", &mut bag);
            let path = dir.join(format!("{key}.safetensors"));
            bag.write(&path).unwrap();
            let e = load_policy(&path).err().expect("rejected").to_string();
            assert!(e.contains(&format!("{key}.safetensors")) && e.contains(want), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
