//! `excavator-rl compare`: DDPG, TD3-Euclidean and TD3-independent trained from one base
//! config on the same budget and seeds (independent runs in parallel), then Table I with
//! mean ± std over seeds beside the paper's values and the IK reference.

use super::line;
use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::eval::{self, IkController, Metrics};
use excavator_rl::evaluate::{ControllerKind, EvalOptions, evaluate};
use excavator_rl::rl::Algo;
use excavator_rl::run::progress::EvalSet;
use excavator_rl::run::{self, Finished, TrainOptions};
use excavator_rl::setup;
use excavator_rl::task::reward::RewardKind;
use excavator_rl::task::traj::Trajectory;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// A compared method: name, algorithm, reward, and the paper's Table I (mean, max) cm for
/// linear and slope.
pub type Method = (&'static str, Algo, RewardKind, [(f64, f64); 2]);

/// Outcome of one run: method index, seed, run directory, final metrics.
type RunResult = (usize, u64, PathBuf, Result<Vec<Metrics>, Error>);
/// A finished run: (method index, seed, run directory, its metrics on the shipped paths).
type RunMetrics = (usize, u64, PathBuf, Vec<Metrics>);

pub const METHODS: [Method; 3] = [
    ("DDPG", Algo::Ddpg, RewardKind::Independent, [(9.12, 16.22), (10.76, 22.55)]),
    ("TD3-Euclidean", Algo::Td3, RewardKind::Euclidean, [(3.89, 17.18), (6.21, 17.32)]),
    ("TD3-independent", Algo::Td3, RewardKind::Independent, [(2.27, 6.77), (1.79, 9.67)]),
];

struct Job {
    method: usize,
    seed: u64,
    config: PathBuf,
    out: PathBuf,
}

/// Runs `f` on every job, `n` at a time on scoped threads, in queue order; results in
/// completion order.
fn in_parallel<J: Send, R: Send>(jobs: Vec<J>, n: usize, f: impl Fn(J) -> R + Sync) -> Vec<R> {
    let queue = Mutex::new(jobs.into_iter().rev().collect::<Vec<_>>());
    let results = Mutex::new(Vec::new());
    std::thread::scope(|sc| {
        for _ in 0..n {
            sc.spawn(|| {
                loop {
                    // the guard must drop before the job runs, or the runs go one at a time
                    let Some(job) = queue.lock().expect("queue").pop() else { break };
                    let r = f(job);
                    results.lock().expect("results").push(r);
                }
            });
        }
    });
    results.into_inner().expect("results")
}

/// Mean and sample standard deviation.
fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = if x.len() > 1 { x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (m, v.sqrt())
}

/// (mean rmse over the group's levels, max of their max errors).
fn group(ms: &[Metrics], prefix: &str) -> (f64, f64) {
    eval::summarize(&eval::group(ms, prefix))
}

/// What `compare` does with its runs.
pub enum Mode {
    /// Train every run here, `jobs` at a time (default: the cores), then report.
    Run { jobs: Option<usize> },
    /// Print each run's `train` command, one per line, for another engine to run.
    Plan,
}

pub fn compare(config: &Path, sets: &[String], seeds: u64, out: Option<PathBuf>, mode: Mode) -> Result<(), Error> {
    let base = Config::load(config)?.with_overrides(sets)?;
    if seeds == 0 {
        return Err(Error::Input("--seeds must be >= 1".into()));
    }
    let stem = config.file_stem().map_or("compare".into(), |s| s.to_string_lossy().into_owned());
    let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/compare-{stem}")));
    let queue = jobs(&base, config, seeds, &out)?;
    let jobs = match mode {
        Mode::Plan => return super::out(&plan(&queue)),
        Mode::Run { jobs } => jobs,
    };
    let n_jobs = jobs.unwrap_or_else(excavator_rl::rl::cores).clamp(1, queue.len());
    setup::check_memory(&base, n_jobs, &config.display().to_string())?;
    super::note(&format!(
        "compare: {} runs ({} methods x {seeds} seeds), {n_jobs} at a time, in {}",
        queue.len(),
        METHODS.len(),
        out.display()
    ))?;
    let stop = super::interrupt::stop_flag();
    let mut results: Vec<RunResult> = in_parallel(queue, n_jobs, |job| {
        let r = run_job(&job, stop);
        (job.method, job.seed, job.out, r)
    });
    results.sort_by_key(|r| (r.0, r.1));
    let done = all_finished(results)?;
    report(&base, done, &out)
}

/// The runs of `seeds` seeds of each method, their derived configs written to `out` (only
/// `agent.algo` and `reward.kind` differ from `base`, read from `config`).
fn jobs(base: &Config, config: &Path, seeds: u64, out: &Path) -> Result<Vec<Job>, Error> {
    std::fs::create_dir_all(out).map_err(|e| Error::Input(format!("{}: cannot create: {e}", out.display())))?;
    let mut queue = Vec::new();
    for (k, (name, algo, reward, _)) in METHODS.iter().enumerate() {
        let mut cfg = base.clone();
        cfg.agent.algo = *algo;
        cfg.reward.kind = *reward;
        let path = out.join(format!("{name}.toml"));
        let header =
            format!("# compare: {name}, derived from {} (only agent.algo and reward.kind differ)\n", config.display());
        std::fs::write(&path, header + &cfg.to_toml()).map_err(|e| Error::io("write", &path, e))?;
        for s in 0..seeds {
            let seed = base.train.seed + s;
            queue.push(Job { method: k, seed, config: path.clone(), out: out.join(format!("{name}-s{seed}")) });
        }
    }
    Ok(queue)
}

/// Each run as an independent, deterministic `train` command, one per line.
fn plan(queue: &[Job]) -> String {
    let mut plan = String::new();
    for j in queue {
        let (c, o) = (j.config.display(), j.out.display());
        line!(plan, "excavator-rl train --config {c} --seed {} --out {o} --quiet --threads 1", j.seed);
    }
    plan
}

/// One run's metrics: trained, resumed from its checkpoint, or read back when a re-run of the
/// same command finds it finished.
fn run_job(job: &Job, stop: &'static std::sync::atomic::AtomicBool) -> Result<Vec<Metrics>, Error> {
    same_config(job)?;
    if stop.load(std::sync::atomic::Ordering::SeqCst) {
        return Err(Error::Stopped("not started".into()));
    }
    if job.out.join("eval.json").exists() && job.out.join("final.safetensors").exists() {
        return finished_metrics(&job.out);
    }
    let resume = job.out.join("checkpoint.safetensors").exists();
    let opts = TrainOptions {
        config: (!resume).then(|| job.config.clone()),
        seed: (!resume).then_some(job.seed),
        out: Some(job.out.clone()),
        resume: resume.then(|| job.out.clone()),
        // a start that wrote no checkpoint left nothing to keep
        force: !resume,
        total_steps: None,
        sets: Vec::new(),
        threads: 1, // the cores are used by `jobs` runs side by side
        init: None,
    };
    run::train(&opts, stop, &mut |_| Ok(())).map(|Finished { metrics, wall_s, .. }| {
        let (l, s) = (group(&metrics, "linear"), group(&metrics, "slope"));
        let _ = super::note(&format!(
            "  {} seed {}: linear {:.2}/{:.2} cm, slope {:.2}/{:.2} cm ({wall_s:.0} s)",
            METHODS[job.method].0, job.seed, l.0, l.1, s.0, s.1
        ));
        metrics
    })
}

/// The runs' metrics when every run finished; else the first failure, or the interruption
/// naming the runs checkpointed and not started (the same command continues them).
fn all_finished(mut results: Vec<RunResult>) -> Result<Vec<RunMetrics>, Error> {
    let stopped: Vec<String> = results
        .iter()
        .filter_map(|(_, _, dir, r)| match r {
            Err(Error::Interrupted { step, .. }) => Some(format!("  {}: checkpointed at step {step}", dir.display())),
            Err(Error::Stopped(_)) => Some(format!("  {}: not started", dir.display())),
            _ => None,
        })
        .collect();
    if let Some(k) = results
        .iter()
        .position(|r| matches!(r.3, Err(ref e) if !matches!(e, Error::Interrupted { .. } | Error::Stopped(_))))
    {
        return Err(results.swap_remove(k).3.expect_err("an error"));
    }
    if !stopped.is_empty() {
        let kept = results.len() - stopped.len();
        return Err(Error::Stopped(format!(
            "compare interrupted: {kept} runs finished and kept; run the same command again to continue\n{}",
            stopped.join("\n")
        )));
    }
    Ok(results.into_iter().map(|(k, seed, dir, r)| (k, seed, dir, r.expect("checked"))).collect())
}

/// A run directory left by an earlier compare must hold a run of this job's config.
fn same_config(job: &Job) -> Result<(), Error> {
    let path = job.out.join("config.toml");
    if !path.exists() {
        return Ok(());
    }
    let mut want = Config::load(&job.config)?;
    want.train.seed = job.seed;
    if Config::load(&path)? != want {
        return Err(Error::Input(format!(
            "{}: holds a run of another config than {}: give compare another --out, or remove it",
            job.out.display(),
            job.config.display()
        )));
    }
    Ok(())
}

/// The final model's scores of a finished run (its eval.json), checked for Table I.
fn finished_metrics(dir: &Path) -> Result<Vec<Metrics>, Error> {
    let ej = dir.join("eval.json");
    let text = excavator_rl::limits::read_text_bounded(&ej, 1 << 20, "eval.json")
        .map_err(|e| Error::Input(format!("{e} (has the run finished?)")))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", ej.display())))?;
    let metrics: Vec<Metrics> = serde_json::from_value(v["results"].clone())
        .map_err(|e| Error::Input(format!("{}: `results`: {e}", ej.display())))?;
    // Table I needs both tasks' scores, each a number
    for task in ["linear", "slope"] {
        let rows: Vec<&Metrics> = metrics.iter().filter(|m| m.trajectory.starts_with(task)).collect();
        if rows.is_empty() {
            return Err(Error::Input(format!("{}: no {task} path in `results`", ej.display())));
        }
        if let Some(m) = rows.iter().find(|m| !(m.rmse_cm.is_finite() && m.max_err_cm.is_finite())) {
            return Err(Error::Input(format!("{}: {}: its score is not a number", ej.display(), m.trajectory)));
        }
    }
    Ok(metrics)
}

/// Table I from finished run directories, wherever they ran: each one's config.toml names
/// its method and seed, its eval.json holds the final model's scores.
pub fn merge(dirs: &[PathBuf], out: Option<PathBuf>) -> Result<(), Error> {
    let mut done: Vec<(usize, u64, PathBuf, Vec<Metrics>)> = Vec::new();
    let mut base: Option<Config> = None;
    for dir in dirs {
        let cfg = Config::load(&dir.join("config.toml"))?;
        let d = dir.display();
        let k = METHODS.iter().position(|m| m.1 == cfg.agent.algo && m.2 == cfg.reward.kind).ok_or_else(|| {
            Error::Input(format!("{d}: its agent.algo and reward.kind are none of the compared methods"))
        })?;
        let metrics = finished_metrics(dir)?;
        // one run counts once: the same directory, or the same method and seed, given twice
        let real = std::fs::canonicalize(dir).map_err(|e| Error::Input(format!("{d}: {e}")))?;
        for (k2, seed2, other, _) in &done {
            if std::fs::canonicalize(other).is_ok_and(|o| o == real) {
                return Err(Error::Input(format!("{d}: given twice to --from ({})", other.display())));
            }
            if (*k2, *seed2) == (k, cfg.train.seed) {
                return Err(Error::Input(format!(
                    "{d}: {} seed {} again (also {}): each method and seed once",
                    METHODS[k].0,
                    cfg.train.seed,
                    other.display()
                )));
            }
        }
        // one budget and machine: the runs may differ only in method and seed
        let mut same = cfg.clone();
        if let Some(b) = &base {
            (same.agent.algo, same.reward.kind, same.train.seed) = (b.agent.algo, b.reward.kind, b.train.seed);
            if &same != b {
                return Err(Error::Input(format!(
                    "{d}: its config differs from the first run's beyond method and seed"
                )));
            }
        }
        base.get_or_insert(cfg.clone());
        done.push((k, cfg.train.seed, dir.clone(), metrics));
    }
    let base = base.ok_or_else(|| Error::Input("compare --from needs at least one run directory".into()))?;
    done.sort_by_key(|r| (r.0, r.1));
    let out = out.unwrap_or_else(|| PathBuf::from("runs/compare-merged"));
    std::fs::create_dir_all(&out).map_err(|e| Error::Input(format!("{}: cannot create: {e}", out.display())))?;
    report(&base, done, &out)
}

/// Table I, compare.csv and the learning curves of finished runs (method, seed, directory,
/// final metrics), sorted by method and seed; then Table I of each run's best.safetensors.
fn report(base: &Config, results: Vec<RunMetrics>, out: &Path) -> Result<(), Error> {
    let seeds = (0..METHODS.len()).map(|k| results.iter().filter(|r| r.0 == k).count()).max().unwrap_or(0);
    // the model-based reference on the same paths and machine
    let trajs = Trajectory::resolve("all", &base.excavator)?;
    let mut env = setup::env(base);
    let ik = eval::scores(&mut IkController::new(base.eval.ik_gain_per_s), &trajs, &mut env, &base.eval);
    // the policy each run chose on its validation paths, scored as `eval --model` scores it
    let best = results.iter().map(|(.., dir, _)| best_metrics(dir)).collect::<Result<Vec<_>, Error>>()?;
    let mut csv = String::from("method,model,seed,trajectory,rmse_cm,max_err_cm,mean_err_cm,steps\n");
    let mut row = |name: &str, model: &str, seed: &str, m: &Metrics| {
        csv += &format!(
            "{name},{model},{seed},{},{:.4},{:.4},{:.4},{}\n",
            m.trajectory, m.rmse_cm, m.max_err_cm, m.mean_err_cm, m.steps
        )
    };
    for ((k, seed, _, r), b) in results.iter().zip(&best) {
        r.iter().for_each(|m| row(METHODS[*k].0, "final", &seed.to_string(), m));
        b.iter().for_each(|m| row(METHODS[*k].0, "best", &seed.to_string(), m));
    }
    for m in &ik {
        row("IK-reference", "-", "-", m);
    }
    let csv_path = out.join("compare.csv");
    std::fs::write(&csv_path, csv).map_err(|e| Error::io("write", &csv_path, e))?;

    let finals: Vec<(usize, &[Metrics])> = results.iter().map(|r| (r.0, &r.3[..])).collect();
    let bests: Vec<(usize, &[Metrics])> = results.iter().zip(&best).map(|(r, b)| (r.0, &b[..])).collect();
    let title = format!("mean (rmse over levels) / max error, cm; mean ± std over {seeds} seed(s)");
    let mut text = table_i(&format!("Table I — {title}"), &finals, &ik);
    text += &table_i(&format!("\nbest.safetensors (lowest validation rmse during training) — {title}"), &bests, &ik);
    super::out(&text)?;
    // learning curves: validation rmse, mean and min-max over seeds, aligned by evaluation index
    let mut series = Vec::new();
    for (k, (name, ..)) in METHODS.iter().enumerate() {
        let curves: Vec<Vec<(f64, f64)>> = results
            .iter()
            .filter(|r| r.0 == k)
            .map(|r| run::progress::eval_curves(&r.2, &[EvalSet::Validation]).remove(0))
            .collect();
        let n = curves.iter().map(|c| c.len()).min().unwrap_or(0);
        let line: Vec<(f64, f64)> = (0..n)
            .map(|i| {
                let xs: Vec<f64> = curves.iter().map(|c| c[i].0).collect();
                let ys: Vec<f64> = curves.iter().map(|c| c[i].1).collect();
                (mean_std(&xs).0, mean_std(&ys).0)
            })
            .collect();
        let band = (0..n)
            .map(|i| {
                let ys = curves.iter().map(|c| c[i].1);
                (line[i].0, ys.clone().fold(f64::INFINITY, f64::min), ys.fold(f64::NEG_INFINITY, f64::max))
            })
            .collect();
        series.push((*name, line, Some(band)));
    }
    let svg = out.join("learning_curve.svg");
    if series.iter().all(|s| !s.1.is_empty()) {
        eval::plot::curves(
            &svg,
            "validation rmse during training (mean, min-max over seeds)",
            "step",
            "rmse [cm]",
            &series,
        )
        .map_err(Error::Io)?;
        return super::note(&format!("wrote {}, {} and its PNG", csv_path.display(), svg.display()));
    }
    super::note(&format!(
        "wrote {} (no learning curve: a run has no evaluation within its budget, train.eval_every_steps)",
        csv_path.display()
    ))
}

/// The scores of a run's best.safetensors on the shipped paths, on the machine it trained on.
fn best_metrics(dir: &Path) -> Result<Vec<Metrics>, Error> {
    let opts = EvalOptions {
        model: Some(dir.join("best.safetensors")),
        controller: ControllerKind::Policy,
        traj: vec!["all".into()],
        config: None,
        out: None,
        log_obs: false,
        sets: Vec::new(),
        controller_machine: None,
    };
    Ok(evaluate(&opts, &mut || Ok(()))?.metrics)
}

/// Table I of the runs' metrics (method index, metrics), each method's mean ± std over its
/// seeds beside the paper's values, and the IK reference; each column as wide as its widest
/// cell, so figures of any size stay aligned.
fn table_i(title: &str, runs: &[(usize, &[Metrics])], ik: &[Metrics]) -> String {
    let header = ["task", "method", "rmse_cm", "max_cm", "paper mean/max"].map(String::from);
    let mut rows = vec![header];
    for (t, task) in ["linear", "slope"].iter().enumerate() {
        for (k, (name, _, _, paper)) in METHODS.iter().enumerate() {
            let per_seed: Vec<(f64, f64)> = runs.iter().filter(|r| r.0 == k).map(|r| group(r.1, task)).collect();
            let paper = format!("{:.2} / {:.2}", paper[t].0, paper[t].1);
            let (rmse, max) = if per_seed.is_empty() {
                ("no runs".to_string(), "-".to_string()) // `--from` runs of some methods only
            } else {
                let (rm, rs) = mean_std(&per_seed.iter().map(|p| p.0).collect::<Vec<_>>());
                let (mm, ms) = mean_std(&per_seed.iter().map(|p| p.1).collect::<Vec<_>>());
                (format!("{rm:.2} ± {rs:.2}"), format!("{mm:.2} ± {ms:.2}"))
            };
            rows.push([task.to_string(), name.to_string(), rmse, max, paper]);
        }
        let (ir, im) = group(ik, task);
        rows.push([task.to_string(), "IK reference".into(), format!("{ir:.2}"), format!("{im:.2}"), "-".into()]);
    }
    // at least the widths of the usual figures, so that tables of runs line up with each other
    let least = [8, 16, 16, 16, 15];
    let width = |c: usize| rows.iter().map(|r| r[c].chars().count()).fold(least[c], usize::max);
    let w: [usize; 5] = std::array::from_fn(width);
    let mut table = String::new();
    line!(table, "{title}");
    for r in &rows {
        line!(
            table,
            "{:<w0$} {:<w1$} {:>w2$} {:>w3$}   {:>w4$}",
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            w0 = w[0],
            w1 = w[1],
            w2 = w[2],
            w3 = w[3],
            w4 = w[4]
        );
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::time::Duration;

    /// Two workers run two jobs at once (a lock held across a job would serialise them),
    /// and every job runs exactly once.
    #[test]
    fn in_parallel_overlaps_jobs_and_runs_each_once() {
        let (active, peak) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let mut done = in_parallel((0..6).collect(), 2, |j: u32| {
            let now = active.fetch_add(1, Ordering::SeqCst) + 1;
            peak.fetch_max(now, Ordering::SeqCst);
            std::thread::sleep(Duration::from_millis(50));
            active.fetch_sub(1, Ordering::SeqCst);
            j
        });
        done.sort();
        assert_eq!(done, [0, 1, 2, 3, 4, 5]);
        assert_eq!(peak.load(Ordering::SeqCst), 2);
    }
}
