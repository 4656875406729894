//! Resumable training checkpoints: every network (online and target), the Adam moments, the
//! replay buffer, every RNG state, the exploration noise, the environment mid-episode and the
//! counters — so `train --resume` continues bit for bit. One safetensors file, written
//! atomically (temp file + rename). Its `actor.*` tensors (the online actor) make it a valid policy file too.

use crate::config::Config;
use crate::env::excavator::ExcavatorEnv;
use crate::model::{self, Loaded, ModelError, TensorBag};
use crate::rl::Trainer;
use crate::rl::agent::Net;
use crate::rl::noise::Noise;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const FORMAT: &str = "excavator-rl/checkpoint-v1";

/// Product-level bookkeeping of a run, saved with the learner's state.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Best validation rmse so far, cm (model selection); none before the first evaluation.
    pub best_val_rmse_cm: Option<f64>,
    /// Training wall time accumulated over all sessions of the run, s.
    pub wall_s: f64,
    pub next_eval_step: u64,
    pub next_checkpoint_step: u64,
}

/// Scalars and small vectors of the learner state (JSON in the metadata).
#[derive(Serialize, Deserialize)]
struct State {
    step: u64,
    episode: u64,
    ep_return: f64,
    ep_len: u64,
    ep_components: Vec<f64>,
    obs: Vec<f32>,
    trainer_rng: ChaCha8Rng,
    noise: Noise,
    agent_rng: ChaCha8Rng,
    agent_updates: u64,
    adam_t: Vec<u64>,
    replay_head: usize,
    replay_len: usize,
    env: ExcavatorEnv,
    run: RunState,
}

/// Shape of the stored rewards: [len] with one value per transition (as before decomposed
/// rewards existed, so older checkpoints load), else [len, k].
fn rew_shape(len: usize, k: usize) -> Vec<usize> {
    if k == 1 { vec![len] } else { vec![len, k] }
}

fn net_names(k: usize) -> String {
    if k == 0 { "actor".to_string() } else { format!("critic{}", k - 1) }
}

/// Write the full training state to `path` atomically.
pub fn save(path: &Path, t: &Trainer<ExcavatorEnv>, cfg: &Config, run: &RunState) -> std::io::Result<()> {
    let mut bag = TensorBag::with_meta(model::policy_meta(cfg, t.agent.obs_dim, t.agent.act_dim));
    bag.meta.insert("format".into(), FORMAT.into());
    let all: Vec<&Net> = t.agent.nets().collect();
    for (k, n) in all.iter().enumerate() {
        let name = net_names(k);
        bag.put_mlp(&name, &n.online);
        bag.put_mlp(&format!("{name}_target"), &n.target);
        bag.put_f32(&format!("adam.{name}.m"), vec![n.adam.m.len()], &n.adam.m);
        bag.put_f32(&format!("adam.{name}.v"), vec![n.adam.v.len()], &n.adam.v);
    }
    if let Some(avg) = &t.agent.actor_avg {
        bag.put_mlp("actor_avg", avg);
    }
    let r = &t.replay;
    let (len, o, a) = (r.len, r.obs_dim, r.act_dim);
    bag.put_f32("replay.obs", vec![len, o], &r.obs[..len * o]);
    bag.put_f32("replay.act", vec![len, a], &r.act[..len * a]);
    bag.put_f32("replay.rew", rew_shape(len, r.rew_dim), &r.rew[..len * r.rew_dim]);
    bag.put_f32("replay.next_obs", vec![len, o], &r.next_obs[..len * o]);
    bag.put_u8("replay.terminated", r.terminated[..len].iter().map(|&b| b as u8).collect());
    bag.put_u8("replay.truncated", r.truncated[..len].iter().map(|&b| b as u8).collect());
    let state = State {
        step: t.step,
        episode: t.episode,
        ep_return: t.ep_return,
        ep_len: t.ep_len,
        ep_components: t.ep_components.clone(),
        obs: t.obs.clone(),
        trainer_rng: t.rng.clone(),
        noise: t.noise.clone(),
        agent_rng: t.agent.rng.clone(),
        agent_updates: t.agent.updates,
        adam_t: all.iter().map(|n| n.adam.t).collect(),
        replay_head: r.head,
        replay_len: len,
        env: t.env.clone(),
        run: run.clone(),
    };
    bag.meta.insert("state".into(), serde_json::to_string(&state).map_err(std::io::Error::other)?);
    bag.write(path)
}

/// Restore a trainer saved by `save`, with the config stored in it and the run's bookkeeping.
pub fn load(path: &Path) -> Result<(Config, Trainer<ExcavatorEnv>, RunState), ModelError> {
    let f = Loaded::read(path)?;
    if f.meta("format")? != FORMAT {
        return Err(f.content_err("not a training checkpoint (format metadata)"));
    }
    let cfg = Config::parse(&format!("{} (metadata `config`)", f.file), &f.meta("config")?)
        .map_err(|e| f.content_err(e.to_string()))?;
    let state: State = serde_json::from_str(&f.meta("state")?).map_err(|e| f.content_err(format!("state: {e}")))?;
    let mut t = crate::run::make_trainer(&cfg);
    let all: Vec<&mut Net> = t.agent.nets_mut().collect();
    if state.adam_t.len() != all.len() {
        return Err(f.content_err("network count differs from the config"));
    }
    for (k, n) in all.into_iter().enumerate() {
        let name = net_names(k);
        let (sizes, act) = (n.online.sizes.clone(), n.online.out_act);
        n.online = f.mlp(&name, &sizes, act)?;
        n.target = f.mlp(&format!("{name}_target"), &sizes, act)?;
        n.adam.m = f.f32s(&format!("adam.{name}.m"), &[n.adam.m.len()])?;
        n.adam.v = f.f32s(&format!("adam.{name}.v"), &[n.adam.v.len()])?;
        n.adam.t = state.adam_t[k];
    }
    if let Some(avg) = &mut t.agent.actor_avg {
        let (sizes, act) = (avg.sizes.clone(), avg.out_act);
        *avg = f.mlp("actor_avg", &sizes, act)?;
    }
    let r = &mut t.replay;
    let (len, o, a) = (state.replay_len, r.obs_dim, r.act_dim);
    if len > r.capacity || state.replay_head >= r.capacity.max(1) {
        return Err(f.content_err("replay buffer larger than the configured capacity"));
    }
    r.obs[..len * o].copy_from_slice(&f.f32s("replay.obs", &[len, o])?);
    r.act[..len * a].copy_from_slice(&f.f32s("replay.act", &[len, a])?);
    r.rew[..len * r.rew_dim].copy_from_slice(&f.f32s("replay.rew", &rew_shape(len, r.rew_dim))?);
    r.next_obs[..len * o].copy_from_slice(&f.f32s("replay.next_obs", &[len, o])?);
    for (dst, src) in [("replay.terminated", &mut r.terminated), ("replay.truncated", &mut r.truncated)] {
        let bytes = f.u8s(dst, len)?;
        src[..len].iter_mut().zip(bytes).for_each(|(d, b)| *d = b != 0);
    }
    r.len = len;
    r.head = state.replay_head;
    t.step = state.step;
    t.episode = state.episode;
    t.ep_return = state.ep_return;
    t.ep_len = state.ep_len;
    t.ep_components = state.ep_components;
    t.obs = state.obs;
    t.rng = state.trainer_rng;
    t.noise = state.noise;
    t.agent.rng = state.agent_rng;
    t.agent.updates = state.agent_updates;
    t.env = state.env;
    Ok((cfg, t, state.run))
}
