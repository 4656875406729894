//! A training run: the loop with its periodic evaluation and model selection, checkpoints,
//! interruption and numeric faults; the run directory (`dir`) and its progress log
//! (`progress`). What the run reports as it goes reaches the caller through a callback: the
//! library writes nothing to the terminal.
//!
//! Run directory:
//! ```text
//! config.toml              resolved config (every key)
//! progress.csv             one row per episode (and evaluation results when evaluated)
//! checkpoint.safetensors   full training state, every `checkpoint_every_steps` and on Ctrl-C
//! best.safetensors         actor with the lowest validation rmse (paths drawn like training's, never the shipped)
//! final.safetensors        actor at the end of training
//! eval.json                final evaluation of final.safetensors on the shipped paths
//! learning_curve.svg, .png evaluation rmse so far
//! events.out.tfevents.excavator-rl   progress.csv's rows for TensorBoard
//! ```

mod dir;
pub mod progress;
pub mod tensorboard;

use crate::config::Config;
use crate::error::Error;
use crate::eval::{self, Metrics, PolicyController};
use crate::rl::Trainer;
use crate::rl::trainer::StepOutcome;
use crate::setup;
use crate::store::checkpoint::{self, RunState};
use crate::store::policy;
use crate::task::env::ExcavatorEnv;
use crate::task::targets::PathSource;
use crate::task::traj::{self, Trajectory};
pub use dir::RUN_FILES;
use progress::{EvalSet, Row};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

pub struct TrainOptions {
    pub config: Option<PathBuf>,
    pub seed: Option<u64>,
    pub out: Option<PathBuf>,
    pub resume: Option<PathBuf>,
    /// Start over in an `out` that already holds a run (its files are replaced).
    pub force: bool,
    /// On resume: train to this many steps instead of the checkpoint's `train.total_steps`.
    pub total_steps: Option<u64>,
    /// `--set section.key=value` overrides of the config (a new run only).
    pub sets: Vec<String>,
    /// Threads of the run's pool (`rl::with_threads`); results do not depend on it.
    pub threads: usize,
    /// A new run's warm start: a run directory (its checkpoint's networks and Adam moments)
    /// or a policy file or shipped model name (its actor).
    pub init: Option<PathBuf>,
}

/// Where a run is, reported to the caller's callback every 64 steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Status {
    pub step: u64,
    pub total_steps: u64,
    /// The last finished episode's return.
    pub last_return: Option<f64>,
    /// The last evaluation's mean rmse per set (`EvalSet::ALL`), cm.
    pub last_eval_cm: Option<[f64; 3]>,
}

/// A run that trained to the end.
pub struct Finished {
    pub dir: PathBuf,
    /// The final model on the shipped paths.
    pub metrics: Vec<Metrics>,
    pub steps: u64,
    pub wall_s: f64,
    /// Where this process's share of `wall_s` went besides the training steps.
    pub phases: Phases,
}

/// Wall time of a run's periodic work, s (what is left of the wall time is the steps).
#[derive(Clone, Copy, Debug, Default)]
pub struct Phases {
    pub eval_s: f64,
    pub checkpoint_s: f64,
    /// progress.csv flushes and learning_curve.svg.
    pub curve_s: f64,
}

/// `f`, its time added to `acc`.
fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    *acc += t.elapsed().as_secs_f64();
    out
}

/// Train as `opts` says, reporting to `report`; a stop request (`stop`) checkpoints and
/// ends in `Error::Interrupted`.
pub fn train(
    opts: &TrainOptions,
    stop: &AtomicBool,
    report: &mut (dyn FnMut(&Status) -> Result<(), Error> + Send),
) -> Result<Finished, Error> {
    crate::rl::with_threads(opts.threads, || train_here(opts, stop, report)).map_err(Error::Input)?
}

/// The new run or the resumed one that `opts` asks for.
fn open(opts: &TrainOptions) -> Result<dir::Opened, Error> {
    if let Some(d) = &opts.resume {
        return dir::resume(d, opts.total_steps);
    }
    let path = opts.config.as_ref().ok_or_else(|| Error::Input("train needs --config FILE or --resume DIR".into()))?;
    if opts.total_steps.is_some() {
        return Err(Error::Input(
            "--total-steps changes the budget of a run resumed with --resume DIR; a new run takes it from \
             [train] total_steps"
                .into(),
        ));
    }
    let mut cfg = Config::load(path)?.with_overrides(&opts.sets)?;
    if let Some(s) = opts.seed {
        cfg.train.seed = s;
    }
    // the warm start is read and checked before the run directory is touched
    let init = opts.init.as_deref().map(|p| warm_start(p, &cfg)).transpose()?;
    dir::start(cfg, path, opts.out.clone(), opts.force, init)
}

/// What `init` (`TrainOptions::init`) starts a run of `cfg` from: a run directory's agent or
/// a policy's actor, with the same observation as `cfg`.
fn warm_start(init: &Path, cfg: &Config) -> Result<dir::Init, Error> {
    use crate::rl::agent::WarmStart;
    let (from, env) = if init.is_dir() {
        let ck = init.join("checkpoint.safetensors");
        if !ck.exists() {
            return Err(Error::Input(format!("--init {}: a directory without checkpoint.safetensors", init.display())));
        }
        let (cfg, t, _) = checkpoint::load(&ck)?;
        (WarmStart::Agent(Box::new(t.agent)), cfg.env)
    } else {
        let p = policy::load_policy(init)?;
        (WarmStart::Policy(p.actor), p.config.env)
    };
    if env.obs != cfg.env.obs {
        return Err(Error::Input(format!(
            "--init {}: its [env.obs] differs from this config's: a warm start needs the same observation",
            init.display()
        )));
    }
    // the actor's output means a valve command through these: another meaning is another policy
    let (a, b) = (&env, &cfg.env);
    let differ = [
        ("env.action_scale", a.action_scale != b.action_scale),
        ("env.residual", a.residual != b.residual),
        ("env.residual_scale", a.residual && a.residual_scale != b.residual_scale),
    ];
    if let Some((key, _)) = differ.iter().find(|(_, d)| *d) {
        return Err(Error::Input(format!(
            "--init {}: its {key} differs from this config's: the actor's output would mean other commands",
            init.display()
        )));
    }
    Ok(dir::Init { from, source: init.to_path_buf() })
}

/// A run in progress: its directory, config, trainer and bookkeeping.
struct Run {
    dir: PathBuf,
    cfg: Config,
    t: Trainer<ExcavatorEnv>,
    state: RunState,
    /// The evaluation sets (`EvalSet::ALL`).
    sets: [Vec<Trajectory>; 3],
    eval_env: ExcavatorEnv,
}

impl Run {
    fn save_checkpoint(&self) -> Result<(), Error> {
        let ck = self.dir.join("checkpoint.safetensors");
        checkpoint::save(&ck, &self.t, &self.cfg, &self.state).map_err(|e| Error::io("write", &ck, e))
    }

    fn save_actor(&self, name: &str) -> Result<(), Error> {
        let path = self.dir.join(name);
        policy::save_policy(&path, self.t.agent.policy(), &self.cfg).map_err(|e| Error::io("write", &path, e))
    }

    fn numeric(&self, what: String) -> Error {
        let checkpoint = self.dir.join("checkpoint.safetensors").exists().then(|| self.dir.clone());
        Error::Numeric { step: self.t.step, what, checkpoint }
    }

    /// Mean rmse of the policy on each evaluation set, cm; a new best on validation is saved.
    fn evaluate(&mut self) -> Result<[f64; 3], Error> {
        let mut ctl = PolicyController::new(self.t.agent.policy().clone());
        let (env, p) = (&mut self.eval_env, &self.cfg.eval);
        let rmse = self.sets.each_ref().map(|set| eval::summarize(&eval::scores(&mut ctl, set, env, p)).0);
        if self.state.best_val_rmse_cm.is_none_or(|best| rmse[2] < best) {
            self.state.best_val_rmse_cm = Some(rmse[2]);
            self.save_actor("best.safetensors")?;
        }
        Ok(rmse)
    }
}

/// The run's learning_curve.svg: the evaluation rmse so far, a line per set.
fn learning_curve(dir: &Path) -> Result<(), Error> {
    let curves = progress::eval_curves(dir, &EvalSet::ALL);
    let series: Vec<eval::plot::Series> =
        EvalSet::ALL.into_iter().zip(curves).map(|(s, c)| (s.label(), c, None)).collect();
    let svg = dir.join("learning_curve.svg");
    eval::plot::curves(&svg, "evaluation rmse during training", "step", "rmse [cm]", &series).map_err(Error::Io)
}

/// `train` on the calling thread (inside the run's pool).
fn train_here(
    opts: &TrainOptions,
    stop: &AtomicBool,
    report: &mut dyn FnMut(&Status) -> Result<(), Error>,
) -> Result<Finished, Error> {
    let dir::Opened { cfg, trainer: t, state, dir, lock: _lock } = open(opts)?;
    let sets = [
        Trajectory::resolve("linear", &cfg.excavator)?,
        Trajectory::resolve("slope", &cfg.excavator)?,
        traj::validation_set(&cfg.env.region, cfg.env.targets.paths == PathSource::Task),
    ];
    let eval_env = setup::env(&cfg);
    let mut run = Run { dir, cfg, t, state, sets, eval_env };
    let prog_path = run.dir.join("progress.csv");
    let mut progress =
        std::fs::OpenOptions::new().append(true).open(&prog_path).map_err(|e| Error::io("open", &prog_path, e))?;
    let mut events = tensorboard::Writer::open(&run.dir)?;

    let total = run.cfg.train.total_steps;
    let mut status = Status { step: run.t.step, total_steps: total, last_return: None, last_eval_cm: None };
    let (start, wall0) = (Instant::now(), run.state.wall_s);
    let (mut seg_start, mut seg_step) = (Instant::now(), run.t.step);
    let mut losses = (f64::NAN, f64::NAN);
    let mut phases = Phases::default();
    while run.t.step < total {
        if stop.load(Ordering::SeqCst) {
            run.state.wall_s = wall0 + start.elapsed().as_secs_f64();
            run.save_checkpoint()?;
            return Err(Error::Interrupted { step: run.t.step, dir: run.dir });
        }
        let StepOutcome { episode, update } = run.t.step();
        if let Some(u) = update {
            losses = (u.critic_loss, u.actor_loss.unwrap_or(losses.1));
            if !u.critic_loss.is_finite() || u.actor_loss.is_some_and(|a| !a.is_finite()) {
                let actor = u.actor_loss.map_or("not updated".into(), |a| a.to_string());
                return Err(run.numeric(format!("non-finite loss (critic {}, actor {actor})", u.critic_loss)));
            }
        }
        if run.t.step.is_multiple_of(64) {
            status.step = run.t.step;
            report(&status)?;
        }
        let Some(ep) = episode else { continue };
        if !run.t.agent.is_finite() {
            return Err(run.numeric("non-finite weight".into()));
        }
        let wall_s = wall0 + start.elapsed().as_secs_f64();
        let steps_per_s = (run.t.step - seg_step) as f64 / seg_start.elapsed().as_secs_f64().max(1e-9);
        (seg_start, seg_step) = (Instant::now(), run.t.step);
        let mut evals = None;
        if run.t.step >= run.state.next_eval_step || run.t.step >= total {
            run.state.next_eval_step = run.t.step + run.cfg.train.eval_every_steps;
            evals = Some(timed(&mut phases.eval_s, || run.evaluate())?);
        }
        let row = Row { step: run.t.step, ep: &ep, losses, evals, wall_s, steps_per_s };
        writeln!(progress, "{}", row.to_csv()).map_err(|e| Error::io("write", &prog_path, e))?;
        events.write(&row)?;
        if evals.is_some() {
            timed(&mut phases.curve_s, || {
                progress.flush().map_err(|e| Error::io("write", &prog_path, e))?;
                learning_curve(&run.dir)
            })?;
        }
        status.last_return = Some(ep.ret);
        status.last_eval_cm = evals.or(status.last_eval_cm);
        if run.t.step >= run.state.next_checkpoint_step {
            run.state.next_checkpoint_step = run.t.step + run.cfg.train.checkpoint_every_steps;
            run.state.wall_s = wall_s;
            timed(&mut phases.checkpoint_s, || run.save_checkpoint())?;
        }
    }
    run.state.wall_s = wall0 + start.elapsed().as_secs_f64();
    finish(run, phases)
}

/// The final and (if no evaluation chose one) best models, the last checkpoint and eval.json.
fn finish(mut run: Run, phases: Phases) -> Result<Finished, Error> {
    run.save_actor("final.safetensors")?;
    if !run.dir.join("best.safetensors").exists() {
        run.save_actor("best.safetensors")?;
    }
    run.save_checkpoint()?;
    let mut ctl = PolicyController::new(run.t.agent.policy().clone());
    let [linear, slope, _] = std::mem::take(&mut run.sets);
    let all: Vec<Trajectory> = linear.into_iter().chain(slope).collect();
    let metrics = eval::scores(&mut ctl, &all, &mut run.eval_env, &run.cfg.eval);
    let fin = run.dir.join("final.safetensors");
    let json = serde_json::json!({ "model": fin.display().to_string(), "results": metrics });
    let ej = run.dir.join("eval.json");
    let text = serde_json::to_string_pretty(&json).expect("json") + "\n";
    crate::files::write_atomic(&ej, text.as_bytes()).map_err(|e| Error::io("write", &ej, e))?;
    Ok(Finished { dir: run.dir, metrics, steps: run.t.step, wall_s: run.state.wall_s, phases })
}
