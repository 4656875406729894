//! A training run: the run directory, its progress log and bar, periodic evaluation and model
//! selection, checkpoints, interruption and numeric faults.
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

use crate::config::Config;
use crate::error::Error;
use crate::eval::{self, Metrics, PolicyController};
use crate::rl::Trainer;
use crate::rl::trainer::{EpisodeStats, StepOutcome};
use crate::setup;
use crate::store::checkpoint::{self, RunState};
use crate::store::policy;
use crate::task::env::{COMPONENTS, ExcavatorEnv};
use crate::task::traj::{self, Trajectory};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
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
    /// Show no progress (no bar, no log lines).
    pub quiet: bool,
    /// When stderr is not a terminal: a plain progress line every this many seconds (0: none).
    pub log_every_s: f64,
    /// Threads of the run's pool (`rl::with_threads`); results do not depend on it.
    pub threads: usize,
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

/// Train as `opts` says; a stop request (`stop`) checkpoints and ends in `Error::Interrupted`.
pub fn train(opts: &TrainOptions, stop: &AtomicBool) -> Result<Finished, Error> {
    crate::rl::with_threads(opts.threads, || train_here(opts, stop)).map_err(Error::Input)?
}

/// Columns of progress.csv: the episode, the env's reward components, the losses, the
/// evaluations and the speed.
fn progress_header() -> String {
    let mut cols = vec!["step", "episode", "return"];
    cols.extend(COMPONENTS);
    cols.extend(["critic_loss", "actor_loss", "eval_linear_rmse_cm", "eval_slope_rmse_cm", "eval_val_rmse_cm"]);
    cols.extend(["wall_s", "steps_per_s"]);
    cols.join(",") + "\n"
}

/// Keep the progress rows up to `step` (after a resume from a checkpoint taken at `step`).
fn truncate_progress(path: &Path, step: u64) -> Result<(), Error> {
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
        keep = progress_header();
    }
    std::fs::write(path, keep).map_err(|e| Error::io("write", path, e))
}

/// The files a run writes into its directory.
const RUN_FILES: [&str; 7] = [
    "config.toml",
    "progress.csv",
    "checkpoint.safetensors",
    "best.safetensors",
    "final.safetensors",
    "eval.json",
    "learning_curve.svg",
];

/// Take the run directory for this process: create it, check it can be written, lock it for
/// the run's life (a second process on it is refused), and remove temporary files an
/// interrupted write left behind. The returned file holds the lock.
fn claim(dir: &Path) -> Result<std::fs::File, Error> {
    let d = dir.display();
    std::fs::create_dir_all(dir).map_err(|e| Error::Input(format!("{d}: cannot create output directory: {e}")))?;
    let lock_path = dir.join(".lock");
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| Error::Input(format!("{d}: output directory not writable: {e}")))?;
    lock.try_lock().map_err(|e| match e {
        std::fs::TryLockError::WouldBlock => {
            Error::Input(format!("{d}: another excavator-rl process is training in this run directory"))
        }
        std::fs::TryLockError::Error(e) => Error::Input(format!("{d}: cannot lock the run directory: {e}")),
    })?;
    let entries = std::fs::read_dir(dir).map_err(|e| Error::Input(format!("{d}: cannot read: {e}")))?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(".tmp") {
            let p = entry.path();
            std::fs::remove_file(&p).map_err(|e| Error::io("remove the stale temporary file", &p, e))?;
        }
    }
    Ok(lock)
}

/// A new run directory for `opts.config` (config.toml and the progress header written).
fn start(opts: &TrainOptions) -> Result<Opened, Error> {
    let path = opts.config.as_ref().ok_or_else(|| Error::Input("train needs --config FILE or --resume DIR".into()))?;
    if opts.total_steps.is_some() {
        return Err(Error::Input(
            "--total-steps changes the budget of a run resumed with --resume DIR; a new run \
                                 takes it from [train] total_steps"
                .into(),
        ));
    }
    let mut cfg = Config::load(path)?.with_overrides(&opts.sets)?;
    if let Some(s) = opts.seed {
        cfg.train.seed = s;
    }
    setup::check_memory(&cfg, 1, &path.display().to_string())?;
    let stem = path.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned());
    let dir = opts.out.clone().unwrap_or_else(|| PathBuf::from(format!("runs/{stem}-s{}", cfg.train.seed)));
    let lock = claim(&dir)?;
    let existing: Vec<&str> = RUN_FILES.into_iter().filter(|f| dir.join(f).exists()).collect();
    if !existing.is_empty() && !opts.force {
        let d = dir.display();
        return Err(Error::Input(format!(
            "{d}: already holds a run ({}); continue it with `excavator-rl train --resume {d}`, or start \
             over in it with --force",
            existing.join(", ")
        )));
    }
    for f in existing {
        let p = dir.join(f);
        std::fs::remove_file(&p).map_err(|e| Error::io("remove", &p, e))?;
    }
    let cfg_path = dir.join("config.toml");
    crate::tensors::write_atomic(&cfg_path, cfg.to_toml().as_bytes()).map_err(|e| Error::io("write", &cfg_path, e))?;
    let prog = dir.join("progress.csv");
    std::fs::write(&prog, progress_header()).map_err(|e| Error::io("write", &prog, e))?;
    let run = RunState {
        best_val_rmse_cm: None,
        wall_s: 0.0,
        next_eval_step: cfg.train.eval_every_steps,
        next_checkpoint_step: cfg.train.checkpoint_every_steps,
    };
    let t = setup::trainer(&cfg);
    Ok((cfg, t, run, dir, lock))
}

/// The interrupted run in `dir`, from its checkpoint. Its config.toml must still be the
/// config the checkpoint was trained with; `total_steps` extends (or shortens) the run.
fn resume(dir: &Path, total_steps: Option<u64>) -> Result<Opened, Error> {
    let lock = claim(dir)?;
    let (mut cfg, mut t, run) = checkpoint::load(&dir.join("checkpoint.safetensors"))?;
    let cfg_path = dir.join("config.toml");
    if cfg_path.exists() {
        let edited = Config::load(&cfg_path)?;
        let changed = config_changes(&cfg, &edited);
        if !changed.is_empty() {
            let d = dir.display();
            return Err(Error::Input(format!(
                "{}: differs from the config the checkpoint was trained with ({}); restore it, or start \
                 a new run (`train --resume {d} --total-steps N` changes the budget)",
                cfg_path.display(),
                changed.join(", ")
            )));
        }
    }
    if let Some(n) = total_steps {
        if n < t.step {
            return Err(Error::Input(format!("--total-steps {n}: the run is already at step {}", t.step)));
        }
        cfg.train.total_steps = n;
        Config::parse("--total-steps", &cfg.to_toml())?;
        t.params.total_steps = n;
        crate::tensors::write_atomic(&cfg_path, cfg.to_toml().as_bytes())
            .map_err(|e| Error::io("write", &cfg_path, e))?;
    }
    truncate_progress(&dir.join("progress.csv"), t.step)?;
    Ok((cfg, t, run, dir.to_path_buf(), lock))
}

/// What `start` and `resume` hand on: the config, trainer, bookkeeping, directory and lock.
type Opened = (Config, Trainer<ExcavatorEnv>, RunState, PathBuf, std::fs::File);

/// The dotted keys whose values differ between two configs.
fn config_changes(a: &Config, b: &Config) -> Vec<String> {
    fn walk(a: &toml::Table, b: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, va) in a {
            match (va, b.get(k)) {
                (toml::Value::Table(ta), Some(toml::Value::Table(tb))) => walk(ta, tb, &format!("{prefix}{k}."), out),
                (va, vb) if vb != Some(va) => out.push(format!("{prefix}{k}")),
                _ => {}
            }
        }
        out.extend(b.keys().filter(|k| !a.contains_key(*k)).map(|k| format!("{prefix}{k}")));
    }
    let table = |c: &Config| toml::from_str::<toml::Table>(&c.to_toml()).expect("a config is a table");
    let mut out = Vec::new();
    walk(&table(a), &table(b), "", &mut out);
    out
}

/// A run in progress: its directory, config, trainer and bookkeeping.
struct Run {
    dir: PathBuf,
    cfg: Config,
    t: Trainer<ExcavatorEnv>,
    state: RunState,
    /// The shipped linear and slope paths, and the validation lines (model selection).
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

/// The (step, value) points of each of `columns` of a run's progress.csv (its evaluation
/// rows), the file read once.
pub fn eval_curves(dir: &Path, columns: &[&str]) -> Vec<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(dir.join("progress.csv")).unwrap_or_default();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let cols: Vec<Option<usize>> = columns.iter().map(|c| header.iter().position(|h| h == c)).collect();
    let mut curves = vec![Vec::new(); columns.len()];
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let Some(step) = f[0].parse::<f64>().ok() else { continue };
        for (curve, col) in curves.iter_mut().zip(&cols) {
            if let Some(v) = col.and_then(|c| f.get(c)?.parse().ok()) {
                curve.push((step, v));
            }
        }
    }
    curves
}

/// The run's learning_curve.svg: the evaluation rmse so far (linear, slope, validation).
fn learning_curve(dir: &Path) -> Result<(), Error> {
    let curves = eval_curves(dir, &["eval_linear_rmse_cm", "eval_slope_rmse_cm", "eval_val_rmse_cm"]);
    let labels = ["linear paths", "slope paths", "validation lines"];
    let series: Vec<eval::plot::Series> = labels.into_iter().zip(curves).map(|(l, c)| (l, c, None)).collect();
    let svg = dir.join("learning_curve.svg");
    eval::plot::curves(&svg, "evaluation rmse during training", "step", "rmse [cm]", &series).map_err(Error::Io)
}

/// One progress.csv row.
fn progress_row(step: u64, ep: &EpisodeStats, losses: (f64, f64), evals: &[String; 3], wall: f64, sps: f64) -> String {
    let mut row = vec![step.to_string(), ep.episode.to_string(), format!("{:.3}", ep.ret)];
    row.extend(ep.components.iter().map(|c| format!("{c:.5}")));
    row.extend([format!("{:.5}", losses.0), format!("{:.5}", losses.1)]);
    row.extend(evals.iter().cloned());
    row.extend([format!("{wall:.2}"), format!("{sps:.1}")]);
    row.join(",")
}

/// What the user sees while a run trains: a bar on a terminal (it fits 80 columns), else a
/// plain line every `log_every_s` (for nohup and batch schedulers); nothing when quiet.
struct Monitor {
    bar: ProgressBar,
    /// Seconds between plain lines; none on a terminal or when quiet.
    plain_every_s: Option<f64>,
    total: u64,
    started: (Instant, u64),
    last_line: Instant,
    /// The last episode's return and evaluation, for the lines.
    status: String,
}

impl Monitor {
    fn new(opts: &TrainOptions, total: u64, step: u64) -> Self {
        let terminal = !opts.quiet && std::io::stderr().is_terminal();
        let bar = if terminal {
            ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(ProgressStyle::with_template("{bar:20} {pos}/{len} {msg}").expect("valid template"));
        bar.set_position(step);
        let plain_every_s = (!opts.quiet && !terminal && opts.log_every_s > 0.0).then_some(opts.log_every_s);
        let now = Instant::now();
        Self { bar, plain_every_s, total, started: (now, step), last_line: now, status: String::new() }
    }

    /// Steps per second since this process started (or resumed) the run and the time left, as text.
    fn rate_eta(&self, step: u64) -> String {
        let rate = (step - self.started.1) as f64 / self.started.0.elapsed().as_secs_f64().max(1e-9);
        let left = (self.total - step.min(self.total)) as f64 / rate.max(1e-9);
        let (m, s) = ((left / 60.0) as u64, (left % 60.0) as u64);
        format!("{rate:.0} steps/s ETA {m}m{s:02}s")
    }

    fn tick(&mut self, step: u64) -> Result<(), Error> {
        self.bar.set_position(step);
        self.bar.set_message(format!("{} {}", self.rate_eta(step), self.status));
        if self.plain_every_s.is_some_and(|every| self.last_line.elapsed().as_secs_f64() >= every) {
            self.last_line = Instant::now();
            let line = format!("step {step}/{} {} {}", self.total, self.rate_eta(step), self.status);
            crate::cmd::note(line.trim_end())?;
        }
        Ok(())
    }
}

/// `train` on the calling thread (inside the run's pool).
fn train_here(opts: &TrainOptions, stop: &AtomicBool) -> Result<Finished, Error> {
    let (cfg, t, state, dir, _lock) = match &opts.resume {
        Some(dir) => resume(dir, opts.total_steps)?,
        None => start(opts)?,
    };
    let sets = [
        Trajectory::resolve("linear", &cfg.excavator)?,
        Trajectory::resolve("slope", &cfg.excavator)?,
        traj::validation_set(&cfg.env.region),
    ];
    let eval_env = setup::env(&cfg);
    let mut run = Run { dir, cfg, t, state, sets, eval_env };
    let prog_path = run.dir.join("progress.csv");
    let mut progress =
        std::fs::OpenOptions::new().append(true).open(&prog_path).map_err(|e| Error::io("open", &prog_path, e))?;

    let total = run.cfg.train.total_steps;
    let mut monitor = Monitor::new(opts, total, run.t.step);
    let (start, wall0) = (Instant::now(), run.state.wall_s);
    let (mut seg_start, mut seg_step) = (Instant::now(), run.t.step);
    let mut losses = (f64::NAN, f64::NAN);
    let mut last_eval = String::new();
    let mut phases = Phases::default();
    while run.t.step < total {
        if stop.load(Ordering::SeqCst) {
            run.state.wall_s = wall0 + start.elapsed().as_secs_f64();
            run.save_checkpoint()?;
            monitor.bar.finish_and_clear();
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
            monitor.tick(run.t.step)?;
        }
        let Some(ep) = episode else { continue };
        if !run.t.agent.is_finite() {
            return Err(run.numeric("non-finite weight".into()));
        }
        let wall = wall0 + start.elapsed().as_secs_f64();
        let sps = (run.t.step - seg_step) as f64 / seg_start.elapsed().as_secs_f64().max(1e-9);
        (seg_start, seg_step) = (Instant::now(), run.t.step);
        let mut evals = [String::new(), String::new(), String::new()];
        if run.t.step >= run.state.next_eval_step || run.t.step >= total {
            run.state.next_eval_step = run.t.step + run.cfg.train.eval_every_steps;
            let [lin, slo, val] = timed(&mut phases.eval_s, || run.evaluate())?;
            evals = [format!("{lin:.3}"), format!("{slo:.3}"), format!("{val:.3}")];
            last_eval = format!("rmse lin {lin:.1} slope {slo:.1} val {val:.1} cm");
        }
        let row = progress_row(run.t.step, &ep, losses, &evals, wall, sps);
        writeln!(progress, "{row}").map_err(|e| Error::io("write", &prog_path, e))?;
        if !evals[0].is_empty() {
            timed(&mut phases.curve_s, || {
                progress.flush().map_err(|e| Error::io("write", &prog_path, e))?;
                learning_curve(&run.dir)
            })?;
        }
        monitor.status = format!("return {:.0} {last_eval}", ep.ret);
        if run.t.step >= run.state.next_checkpoint_step {
            run.state.next_checkpoint_step = run.t.step + run.cfg.train.checkpoint_every_steps;
            run.state.wall_s = wall;
            timed(&mut phases.checkpoint_s, || run.save_checkpoint())?;
        }
    }
    monitor.bar.finish_and_clear();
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
    crate::tensors::write_atomic(&ej, text.as_bytes()).map_err(|e| Error::io("write", &ej, e))?;
    Ok(Finished { dir: run.dir, metrics, steps: run.t.step, wall_s: run.state.wall_s, phases })
}
