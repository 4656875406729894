//! Command-line interface (names fixed by design.md). Exit codes: 0 success, 1 a threshold of
//! `eval` exceeded, 2 bad input (config, trajectory, model, output directory), 3 training
//! stopped on a numeric fault, 130 interrupted (checkpoint written, resumable).

use crate::config::Config;
use crate::eval::{self, Controller, IkController, Metrics, PolicyController};
use crate::run::{self, RunError, TrainOptions, TrainOutcome};
use crate::traj::{self, Trajectory};
use crate::{bench, compare, model};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(name = "excavator-rl", version, about = "RL controllers (TD3/DDPG) for a 4-DOF hydraulic excavator")]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Table,
    Json,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ControllerKind {
    /// The trained actor of --model.
    Policy,
    /// Model-based reference: analytic IK + feed-forward + feedback.
    Ik,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Train a policy; writes a run directory.
    Train {
        /// Experiment config (TOML; see configs/).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Master seed (overrides [train] seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Run directory (default runs/<config stem>-s<seed>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the interrupted run in DIR.
        #[arg(long, conflicts_with_all = ["config", "seed", "out"])]
        resume: Option<PathBuf>,
        /// Threads per update: 2 runs its independent tasks side by side (same results;
        /// default 2 when the machine has two cores or more, else 1).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=64))]
        threads: Option<u16>,
    },
    /// Evaluate a policy (or the IK reference) along trajectories.
    Eval {
        /// Policy file (safetensors) written by train (final/best/checkpoint).
        #[arg(long, required_unless_present = "controller")]
        model: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "policy")]
        controller: ControllerKind,
        /// linear | slope | all | unseen | a shipped name (linear_lv0) | FILE.csv
        #[arg(long, default_value = "all")]
        traj: String,
        /// Machine/actuator/eval sections to evaluate on (another excavator).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "table")]
        format: Format,
        /// Write per-step CSVs and SVG plots here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Exit 1 when any trajectory's rmse exceeds this, cm.
        #[arg(long)]
        max_rmse_cm: Option<f64>,
        /// Exit 1 when any trajectory's max error exceeds this, cm.
        #[arg(long)]
        max_err_cm: Option<f64>,
    },
    /// Train DDPG, TD3-Euclidean and TD3-independent on one budget and seeds; Table I.
    Compare {
        /// Base config; compare sets agent.algo and reward.kind per method.
        #[arg(long)]
        config: PathBuf,
        /// Seeds per method ([train] seed, seed + 1, ...).
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Output directory (default runs/compare-<config stem>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Runs trained at the same time (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Throughput: env steps/s, TD3 updates/s, training-loop steps/s, GFLOP/s.
    Bench {
        #[arg(long, value_enum, default_value = "table")]
        format: Format,
        /// Timed repetitions per figure (the median is reported).
        #[arg(long, default_value_t = 5)]
        reps: usize,
        /// Threads for the update and training-loop figures (2: the update split in two).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
        threads: u16,
        /// Measure this config's env, observation, nets and batch (default: Table I nets).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Write random straight paths in the working region as CSV files (seeded).
    Paths {
        #[arg(long, default_value_t = traj::UNSEEN_SEED)]
        seed: u64,
        #[arg(long, default_value_t = 20)]
        n: usize,
        #[arg(long, default_value_t = 0.1)]
        min_speed_m_s: f64,
        #[arg(long, default_value_t = 0.4)]
        max_speed_m_s: f64,
        #[arg(long)]
        out: PathBuf,
    },
}

/// An error with its exit code.
#[derive(Debug)]
pub struct Failure {
    pub code: i32,
    pub msg: String,
}

fn input(msg: impl std::fmt::Display) -> Failure {
    Failure { code: 2, msg: msg.to_string() }
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        let code = match e {
            RunError::Input(_) => 2,
            RunError::Numeric { .. } => 3,
            RunError::Io(_) => 2,
        };
        Failure { code, msg: e.to_string() }
    }
}

/// Gives SIGPIPE back its default action, which Rust's runtime sets to "ignore": a write to
/// a closed pipe (`excavator-rl eval | head -1`) then ends the process quietly, as it ends
/// other Unix tools, instead of failing in `println!` with a panic. A stop then, e.g. during
/// training, cannot leave a half-written model or checkpoint: those are written to a
/// temporary file and renamed.
pub fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in `main`, before any other thread exists; SIG_DFL is a
    // valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<(), Failure> {
    match cli.cmd {
        Cmd::Train { config, seed, out, resume, threads } => {
            // the update splits into two independent halves: a third thread has nothing to do
            let threads = threads.map_or(crate::rl::cores().min(2), usize::from);
            train(TrainOptions { config, seed, out, resume, progress: true, threads })
        }
        Cmd::Eval { model, controller, traj, config, format, out, max_rmse_cm, max_err_cm } => {
            eval_cmd(EvalArgs { model, controller, traj, config, format, out, max_rmse_cm, max_err_cm })
        }
        Cmd::Compare { config, seeds, out, jobs } => compare::compare(&config, seeds, out, jobs),
        Cmd::Bench { format, reps, threads, config } => {
            bench::bench(format == Format::Json, reps, threads.into(), config.as_deref())
        }
        Cmd::Paths { seed, n, min_speed_m_s, max_speed_m_s, out } => paths(seed, n, min_speed_m_s, max_speed_m_s, &out),
    }
}

/// Ctrl-C / SIGTERM set this flag; the training loop checkpoints and stops at the next step.
fn stop_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    // a second handler cannot be installed (e.g. by compare's runs): share one flag then
    let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
    flag
}

fn print_metrics_table(title: &str, ms: &[Metrics]) {
    println!("{title}");
    println!("{:<16} {:>9} {:>9} {:>9} {:>7}", "trajectory", "rmse_cm", "max_cm", "mean_cm", "steps");
    for m in ms {
        println!("{:<16} {:>9.2} {:>9.2} {:>9.2} {:>7}", m.trajectory, m.rmse_cm, m.max_err_cm, m.mean_err_cm, m.steps);
    }
    for group in ["linear", "slope"] {
        let g = eval::group(ms, group);
        if g.len() > 1 {
            let (rmse, max) = eval::summarize(&g);
            println!("{:<16} {:>9.2} {:>9.2}", format!("{group} (mean)"), rmse, max);
        }
    }
}

fn train(opts: TrainOptions) -> Result<(), Failure> {
    let stop = stop_flag();
    match run::train(&opts, &stop)? {
        TrainOutcome::Finished { dir, metrics, steps, wall_s } => {
            eprintln!("trained {steps} steps in {wall_s:.0} s; run directory {}", dir.display());
            print_metrics_table(&format!("final model: {}", dir.join("final.safetensors").display()), &metrics);
            Ok(())
        }
        TrainOutcome::Interrupted { dir, step } => Err(Failure {
            code: 130,
            msg: format!(
                "interrupted at step {step}; checkpoint written to {}; continue with: excavator-rl train --resume {}",
                dir.join("checkpoint.safetensors").display(),
                dir.display()
            ),
        }),
    }
}

struct EvalArgs {
    model: Option<PathBuf>,
    controller: ControllerKind,
    traj: String,
    config: Option<PathBuf>,
    format: Format,
    out: Option<PathBuf>,
    max_rmse_cm: Option<f64>,
    max_err_cm: Option<f64>,
}

fn eval_cmd(a: EvalArgs) -> Result<(), Failure> {
    let over = a.config.as_deref().map(Config::load).transpose().map_err(input)?;
    let (mut cfg, mut ctl, who): (Config, Box<dyn Controller>, String) = match (a.controller, &a.model) {
        (ControllerKind::Policy, Some(path)) => {
            let p = model::load_policy(path).map_err(input)?;
            (p.config, Box::new(PolicyController::new(p.actor)), path.display().to_string())
        }
        (ControllerKind::Policy, None) => return Err(input("eval needs --model FILE or --controller ik")),
        (ControllerKind::Ik, Some(_)) => return Err(input("give either --model FILE or --controller ik, not both")),
        (ControllerKind::Ik, None) => {
            let c = over.clone().unwrap_or_default();
            let g = c.eval.ik_gain_per_s;
            (c, Box::new(IkController::new(g)), "ik".to_string())
        }
    };
    // the geometry the policy was trained on: its IK view keeps it on another machine
    let trained_geometry = cfg.excavator.clone();
    if let Some(o) = over {
        // another machine: geometry, hydraulics and evaluation protocol; the policy's own
        // observation and reward settings stay those it was trained with
        cfg.excavator = o.excavator;
        cfg.actuator = o.actuator;
        cfg.eval = o.eval;
        cfg.env.control_dt_s = o.env.control_dt_s;
    }
    let trajs = match a.traj.as_str() {
        // the default working region, whatever region the policy trained in: one fixed set
        "unseen" => traj::unseen_set(&traj::WorkRegion::default()),
        spec => Trajectory::resolve(spec, &cfg.excavator).map_err(input)?,
    };
    let home = nalgebra::Vector3::from(cfg.eval.home_tip_m);
    cfg.excavator
        .inverse_vertical(&home)
        .map_err(|e| input(format!("eval.home_tip_m unreachable on this machine: {e}")))?;
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).map_err(|e| input(format!("{}: cannot create: {e}", dir.display())))?;
    }
    let mut env = run::env_from(&cfg);
    env.set_ik_geometry(trained_geometry);
    let results = eval::evaluate(ctl.as_mut(), &trajs, &mut env, &cfg.eval);
    let metrics: Vec<Metrics> = results.iter().map(|r| r.0.clone()).collect();
    if let Some(dir) = &a.out {
        for (m, rec) in &results {
            let p = dir.join(format!("{}.csv", m.trajectory));
            let mut w = csv::Writer::from_path(&p).map_err(|e| input(format!("{}: {e}", p.display())))?;
            for r in rec {
                w.serialize(r).map_err(|e| input(format!("{}: {e}", p.display())))?;
            }
            w.flush().map_err(|e| input(format!("{}: {e}", p.display())))?;
            crate::plot::tracking(dir, &m.trajectory, rec).map_err(input)?;
        }
        eprintln!("per-step CSV and SVG plots written to {}", dir.display());
    }
    match a.format {
        Format::Table => print_metrics_table(&format!("controller: {who}"), &metrics),
        Format::Json => {
            let json = serde_json::json!({ "controller": who, "results": metrics });
            println!("{}", serde_json::to_string_pretty(&json).expect("json"));
        }
    }
    check_thresholds(&metrics, a.max_rmse_cm, a.max_err_cm)
}

fn check_thresholds(ms: &[Metrics], max_rmse: Option<f64>, max_err: Option<f64>) -> Result<(), Failure> {
    let mut failed = Vec::new();
    for m in ms {
        if let Some(x) = max_rmse.filter(|&x| m.rmse_cm > x) {
            failed.push(format!("{}: rmse {:.2} cm > {x} cm", m.trajectory, m.rmse_cm));
        }
        if let Some(y) = max_err.filter(|&y| m.max_err_cm > y) {
            failed.push(format!("{}: max error {:.2} cm > {y} cm", m.trajectory, m.max_err_cm));
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure { code: 1, msg: format!("threshold exceeded: {}", failed.join("; ")) })
    }
}

fn paths(seed: u64, n: usize, vmin: f64, vmax: f64, out: &Path) -> Result<(), Failure> {
    if !(vmin > 0.0 && vmin <= vmax) {
        return Err(input(format!("--min-speed-m-s {vmin} must be > 0 and <= --max-speed-m-s {vmax}")));
    }
    std::fs::create_dir_all(out).map_err(|e| input(format!("{}: cannot create: {e}", out.display())))?;
    let region = traj::WorkRegion::default();
    for (i, tr) in traj::random_lines(&region, seed, n, vmin, vmax, 1.5).iter().enumerate() {
        let p = out.join(format!("random_{i:02}.csv"));
        let comment =
            format!("random straight path {i} (seed {seed}, {vmin}-{vmax} m/s) in the default working region");
        std::fs::write(&p, tr.to_csv(&comment)).map_err(|e| input(format!("{}: {e}", p.display())))?;
    }
    eprintln!("{n} paths written to {}", out.display());
    Ok(())
}
