//! Resumable training checkpoints: the trainer's whole state (every network online and
//! target, the Adam moments, the replay buffer, every RNG, the exploration noise, the
//! environment mid-episode, the counters; each component saves its own) plus the run's
//! bookkeeping, so `train --resume` continues bit for bit. One safetensors file, written
//! atomically. Its `actor.*` tensors (the online actor) make it a valid policy file too.

use super::policy::{self, policy_meta};
use super::{CHECKPOINT, EARLIER_CHECKPOINTS};
use crate::config::Config;
use crate::error::Error;
use crate::rl::Trainer;
use crate::setup;
use crate::task::env::ExcavatorEnv;
use crate::tensors::{Loaded, State, TensorBag};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Product-level bookkeeping of a run, saved with the learner's state.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Best validation rmse so far, cm (model selection); none before the first evaluation.
    pub best_val_rmse_cm: Option<f64>,
    /// Training wall time accumulated over the run and its resumes, s.
    pub wall_s: f64,
    pub next_eval_step: u64,
    pub next_checkpoint_step: u64,
}

/// Write the full training state to `path` atomically.
pub fn save(path: &Path, t: &Trainer<ExcavatorEnv>, cfg: &Config, run: &RunState) -> std::io::Result<()> {
    let mut bag = TensorBag::with_meta(policy_meta(cfg, t.agent.obs_dim, t.agent.act_dim));
    bag.meta.insert("format".into(), CHECKPOINT.into());
    t.save_state("", &mut bag);
    bag.put_json("run", run);
    bag.put_checksum();
    bag.write(path)
}

/// Restore a trainer saved by `save`, with the config stored in it and the run's bookkeeping.
pub fn load(path: &Path) -> Result<(Config, Trainer<ExcavatorEnv>, RunState), Error> {
    let f = Loaded::read(path)?;
    let format = f.meta("format")?;
    if EARLIER_CHECKPOINTS.contains(&format.as_str()) {
        return Err(f.content_err(format!(
            "a checkpoint of an earlier version ({format}): it cannot be resumed here; its actor \
             still evaluates (eval --model)"
        )));
    }
    if !f.checksum_matches()? {
        return Err(f.content_err(
            "its checksum does not match its content (a byte changed since it was written): it cannot be resumed",
        ));
    }
    let cfg = policy::file_config(&f, &[CHECKPOINT])?;
    setup::check_memory(&cfg, 1, &f.file)?;
    let mut t = setup::trainer(&cfg);
    t.load_state("", &f)?;
    Ok((cfg, t, f.json("run")?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint of today's format resumes to the same state; one of the format before
    /// (the env a dump of its structs) is refused by name, not misread.
    #[test]
    fn todays_checkpoints_load_and_earlier_ones_are_refused() {
        let mut cfg = Config::load(Path::new("quick")).expect("preset");
        cfg.train.learning_starts = 200;
        let mut t = setup::trainer(&cfg);
        for _ in 0..300 {
            t.step();
        }
        let dir = std::env::temp_dir().join(format!("excavator-rl-ck-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint.safetensors");
        save(&path, &t, &cfg, &RunState::default()).unwrap();
        let (_, mut back, _) = load(&path).unwrap();
        for _ in 0..50 {
            let loss = |u: Option<crate::rl::UpdateStats>| u.map(|u| u.critic_loss.to_bits()).expect("an update");
            assert_eq!(loss(t.step().update), loss(back.step().update));
        }
        let mut bag = TensorBag::with_meta(policy_meta(&cfg, t.agent.obs_dim, t.agent.act_dim));
        bag.meta.insert("format".into(), super::super::CHECKPOINT_V4.into());
        t.save_state("", &mut bag);
        bag.write(&path).unwrap();
        let err = load(&path).err().expect("refused").to_string();
        assert!(err.contains("earlier version (excavator-rl/checkpoint-v4)"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
