//! A training run: the run directory, progress log and bar, periodic evaluation, checkpoints,
//! model selection, interruption and numeric-fault handling.
//!
//! Run directory:
//! ```text
//! config.toml              resolved config (every key)
//! progress.csv             one row per episode (and evaluation results when evaluated)
//! checkpoint.safetensors   full training state, every `checkpoint_every_steps` and on Ctrl-C
//! best.safetensors         actor with the lowest validation rmse (random lines, not the shipped paths)
//! final.safetensors        actor at the end of training
//! eval.json                final evaluation of final.safetensors on the shipped paths
//! ```

use crate::checkpoint::{self, RunState};
use crate::config::Config;
use crate::env::excavator::{COMPONENTS, ExcavatorEnv};
use crate::eval::{self, Metrics, PolicyController};
use crate::model;
use crate::rl::Trainer;
use crate::rl::trainer::StepOutcome;
use crate::traj::{self, Trajectory};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Why a run stopped without finishing.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0}")]
    Input(String),
    #[error("training stopped at step {step}: {what}; the last good checkpoint is kept in {dir}")]
    Numeric { step: u64, what: String, dir: String },
    #[error("{0}")]
    Io(String),
}

/// The env of a config; training episodes draw machines per `[randomize]`, evaluation
/// (`reset_to`) always uses the nominal one.
pub fn env_from(cfg: &Config) -> ExcavatorEnv {
    ExcavatorEnv::new(cfg.excavator.clone(), cfg.actuator.clone(), cfg.env.clone(), cfg.reward.clone())
        .with_randomize(cfg.randomize.clone())
}

/// A fresh trainer for a config (seed from `cfg.train.seed`).
pub fn make_trainer(cfg: &Config) -> Trainer<ExcavatorEnv> {
    Trainer::new(env_from(cfg), cfg.agent.clone(), cfg.train.clone(), cfg.train.seed)
}

pub struct TrainOptions {
    pub config: Option<PathBuf>,
    pub seed: Option<u64>,
    pub out: Option<PathBuf>,
    pub resume: Option<PathBuf>,
    /// Draw a progress bar (only when stderr is a terminal).
    pub progress: bool,
    /// Threads of the run's pool (`rl::with_threads`); results do not depend on it.
    pub threads: usize,
}

pub enum TrainOutcome {
    Finished { dir: PathBuf, metrics: Vec<Metrics>, steps: u64, wall_s: f64 },
    Interrupted { dir: PathBuf, step: u64 },
}

/// Evaluation sets used during training.
struct EvalSets {
    linear: Vec<Trajectory>,
    slope: Vec<Trajectory>,
    validation: Vec<Trajectory>,
}

fn io_err(what: &str, path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Io(format!("{}: cannot {what}: {e}", path.display()))
}

fn save_checkpoint(dir: &Path, t: &Trainer<ExcavatorEnv>, cfg: &Config, run: &RunState) -> Result<(), RunError> {
    let ck = dir.join("checkpoint.safetensors");
    checkpoint::save(&ck, t, cfg, run).map_err(|e| io_err("write", &ck, e))
}

fn save_actor(path: &Path, t: &Trainer<ExcavatorEnv>, cfg: &Config) -> Result<(), RunError> {
    model::save_policy(path, t.agent.policy(), cfg).map_err(|e| io_err("write", path, e))
}

/// Fail before training if the run directory cannot be written.
fn ensure_writable(dir: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| RunError::Input(format!("{}: cannot create output directory: {e}", dir.display())))?;
    let probe = dir.join(".write-test");
    std::fs::write(&probe, b"ok")
        .map_err(|e| RunError::Input(format!("{}: output directory not writable: {e}", dir.display())))?;
    std::fs::remove_file(&probe).map_err(|e| io_err("clean up", &probe, e))
}

const PROGRESS_HEADER: [&str; 15] = [
    "step",
    "episode",
    "return",
    "r_swg",
    "r_bmarm",
    "r_bkt",
    "r_act",
    "d_tip_m",
    "critic_loss",
    "actor_loss",
    "eval_linear_rmse_cm",
    "eval_slope_rmse_cm",
    "eval_val_rmse_cm",
    "wall_s",
    "steps_per_s",
];

/// Keep the progress rows up to `step` (after a resume from a checkpoint taken at `step`).
fn truncate_progress(path: &Path, step: u64) -> Result<(), RunError> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut keep = String::new();
    for (i, line) in text.lines().enumerate() {
        let row_step = line.split(',').next().and_then(|s| s.parse::<u64>().ok());
        if i == 0 || row_step.is_some_and(|s| s <= step) {
            keep += line;
            keep += "\n";
        }
    }
    if keep.is_empty() {
        keep = PROGRESS_HEADER.join(",") + "\n";
    }
    std::fs::write(path, keep).map_err(|e| io_err("write", path, e))
}

pub fn train(opts: &TrainOptions, stop: &AtomicBool) -> Result<TrainOutcome, RunError> {
    crate::rl::with_threads(opts.threads, || train_here(opts, stop)).map_err(RunError::Input)?
}

/// `train` on the calling thread (inside the run's pool).
fn train_here(opts: &TrainOptions, stop: &AtomicBool) -> Result<TrainOutcome, RunError> {
    let (cfg, mut t, mut run, dir) = match &opts.resume {
        Some(dir) => {
            let ck = dir.join("checkpoint.safetensors");
            let (cfg, t, run) = checkpoint::load(&ck).map_err(|e| RunError::Input(e.to_string()))?;
            ensure_writable(dir)?;
            truncate_progress(&dir.join("progress.csv"), t.step)?;
            (cfg, t, run, dir.clone())
        }
        None => {
            let path = opts
                .config
                .as_ref()
                .ok_or_else(|| RunError::Input("train needs --config FILE or --resume DIR".into()))?;
            let mut cfg = Config::load(path).map_err(|e| RunError::Input(e.to_string()))?;
            if let Some(s) = opts.seed {
                cfg.train.seed = s;
            }
            let stem = path.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned());
            let dir = opts.out.clone().unwrap_or_else(|| PathBuf::from(format!("runs/{stem}-s{}", cfg.train.seed)));
            ensure_writable(&dir)?;
            let cfg_path = dir.join("config.toml");
            std::fs::write(&cfg_path, cfg.to_toml()).map_err(|e| io_err("write", &cfg_path, e))?;
            let prog = dir.join("progress.csv");
            std::fs::write(&prog, PROGRESS_HEADER.join(",") + "\n").map_err(|e| io_err("write", &prog, e))?;
            let run = RunState {
                best_val_rmse_cm: None,
                wall_s: 0.0,
                next_eval_step: cfg.train.eval_every_steps,
                next_checkpoint_step: cfg.train.checkpoint_every_steps,
            };
            let t = make_trainer(&cfg);
            (cfg, t, run, dir)
        }
    };
    let exc = &cfg.excavator;
    let shipped = |s| Trajectory::resolve(s, exc).map_err(|e| RunError::Input(e.to_string()));
    let sets = EvalSets {
        linear: shipped("linear")?,
        slope: shipped("slope")?,
        validation: traj::validation_set(&cfg.env.region),
    };
    let mut eval_env = env_from(&cfg);
    let prog_path = dir.join("progress.csv");
    let mut progress =
        std::fs::OpenOptions::new().append(true).open(&prog_path).map_err(|e| io_err("open", &prog_path, e))?;

    let total = cfg.train.total_steps;
    let bar = if opts.progress && std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}")
            .expect("valid template"),
    );
    bar.set_position(t.step);
    let start = Instant::now();
    let wall0 = run.wall_s;
    let (mut seg_start, mut seg_step) = (Instant::now(), t.step);
    let (mut last_critic, mut last_actor) = (f64::NAN, f64::NAN);
    let mut last_eval = String::new();

    while t.step < total {
        if stop.load(Ordering::SeqCst) {
            run.wall_s = wall0 + start.elapsed().as_secs_f64();
            save_checkpoint(&dir, &t, &cfg, &run)?;
            bar.finish_and_clear();
            return Ok(TrainOutcome::Interrupted { dir, step: t.step });
        }
        let StepOutcome { episode, update } = t.step();
        if let Some(u) = update {
            last_critic = u.critic_loss;
            if let Some(a) = u.actor_loss {
                last_actor = a;
            }
            if !u.critic_loss.is_finite() || u.actor_loss.is_some_and(|a| !a.is_finite()) {
                return Err(RunError::Numeric {
                    step: t.step,
                    what: format!("non-finite loss (critic {}, actor {:?})", u.critic_loss, u.actor_loss),
                    dir: dir.display().to_string(),
                });
            }
        }
        if t.step % 64 == 0 {
            bar.set_position(t.step);
        }
        let Some(ep) = episode else { continue };
        if !t.agent.is_finite() {
            return Err(RunError::Numeric {
                step: t.step,
                what: "non-finite weight".into(),
                dir: dir.display().to_string(),
            });
        }
        let wall = wall0 + start.elapsed().as_secs_f64();
        let sps = (t.step - seg_step) as f64 / seg_start.elapsed().as_secs_f64().max(1e-9);
        (seg_start, seg_step) = (Instant::now(), t.step);
        let mut evals = [String::new(), String::new(), String::new()];
        if t.step >= run.next_eval_step || t.step >= total {
            run.next_eval_step = t.step + cfg.train.eval_every_steps;
            let mut ctl = PolicyController::new(t.agent.policy().clone());
            let mut score =
                |set: &[Trajectory]| eval::summarize(&eval::scores(&mut ctl, set, &mut eval_env, &cfg.eval)).0;
            let (lin, slo, val) = (score(&sets.linear), score(&sets.slope), score(&sets.validation));
            evals = [format!("{lin:.3}"), format!("{slo:.3}"), format!("{val:.3}")];
            last_eval = format!("rmse lin {lin:.1} slope {slo:.1} val {val:.1} cm");
            if run.best_val_rmse_cm.is_none_or(|best| val < best) {
                run.best_val_rmse_cm = Some(val);
                save_actor(&dir.join("best.safetensors"), &t, &cfg)?;
            }
        }
        let mut row = vec![t.step.to_string(), ep.episode.to_string(), format!("{:.3}", ep.ret)];
        row.extend(ep.components.iter().map(|c| format!("{c:.5}")));
        row.extend([format!("{last_critic:.5}"), format!("{last_actor:.5}")]);
        row.extend(evals);
        row.extend([format!("{wall:.2}"), format!("{sps:.1}")]);
        debug_assert_eq!(row.len(), PROGRESS_HEADER.len());
        debug_assert_eq!(ep.components.len(), COMPONENTS.len());
        use std::io::Write;
        writeln!(progress, "{}", row.join(",")).map_err(|e| io_err("write", &prog_path, e))?;
        bar.set_message(format!("return {:.0}  {last_eval}", ep.ret));
        if t.step >= run.next_checkpoint_step {
            run.next_checkpoint_step = t.step + cfg.train.checkpoint_every_steps;
            run.wall_s = wall;
            save_checkpoint(&dir, &t, &cfg, &run)?;
        }
    }
    bar.finish_and_clear();
    run.wall_s = wall0 + start.elapsed().as_secs_f64();
    let fin = dir.join("final.safetensors");
    save_actor(&fin, &t, &cfg)?;
    let best = dir.join("best.safetensors");
    if !best.exists() {
        save_actor(&best, &t, &cfg)?;
    }
    save_checkpoint(&dir, &t, &cfg, &run)?;
    let mut ctl = PolicyController::new(t.agent.policy().clone());
    let all: Vec<Trajectory> = sets.linear.into_iter().chain(sets.slope).collect();
    let metrics = eval::scores(&mut ctl, &all, &mut eval_env, &cfg.eval);
    let json = serde_json::json!({ "model": fin.display().to_string(), "results": metrics });
    let ej = dir.join("eval.json");
    std::fs::write(&ej, serde_json::to_string_pretty(&json).expect("json") + "\n")
        .map_err(|e| io_err("write", &ej, e))?;
    Ok(TrainOutcome::Finished { dir, metrics, steps: t.step, wall_s: run.wall_s })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `agent.critic_per_term` on the excavator: critics with Table I's 4 outputs, a replay of
    /// the 4 terms summing to the logged reward, finite updates.
    #[test]
    fn per_term_critic_learns_the_four_independent_terms() {
        let mut cfg = Config::default();
        cfg.agent.critic_per_term = true;
        (cfg.agent.actor_hidden, cfg.agent.critic1_hidden, cfg.agent.critic2_hidden) = (vec![16], vec![16], vec![16]);
        cfg.agent.batch_size = 32;
        (cfg.train.learning_starts, cfg.train.buffer_size) = (100, 1_000);
        let mut t = make_trainer(&cfg);
        assert!(t.agent.critics.iter().all(|c| *c.online.sizes.last().unwrap() == 4));
        assert_eq!(t.replay.rew_dim, 4);
        let mut last = None;
        for _ in 0..300 {
            let ret_before = t.ep_return;
            last = t.step().update.or(last);
            let stored: f32 =
                t.replay.rew[(t.replay.head + t.replay.capacity - 1) % t.replay.capacity * 4..][..4].iter().sum();
            assert!((stored as f64 - (t.ep_return - ret_before)).abs() < 1e-4);
        }
        assert!(last.is_some_and(|u| u.critic_loss.is_finite()) && t.agent.is_finite());
    }
}
