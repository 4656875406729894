//! `excavator-rl bench`: throughput figures, each the median of several timed repetitions
//! after a warm-up. The environment runs on one thread; the update and training-loop figures
//! in a pool of `--threads` (2: the update's independent tasks side by side, `Agent::update`).
//! Without `--config` the nets are Table I's (the default config); with it, the config's
//! environment, observation, nets and batch size, and the real `train` loop of that config
//! (`perf::real_loop`), so that the loop's rate is read against the update's in one command. The
//! ceiling the update is compared with is measured too (`perf::fma_peak_gflops`): the clock of these
//! machines varies from day to day.

use super::line;
use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::perf::{
    env_steps_per_s, fma_peak_gflops, plant_steps_per_s, real_loop, update_and_step_per_s, updates_per_s,
};
use excavator_rl::run::Phases;
use std::path::Path;

/// What one `bench` measures.
struct Figures {
    /// The config's name and its networks' shapes.
    name: String,
    nets: String,
    obs_dim: usize,
    batch: usize,
    /// The plant alone, and the whole env step, control steps/s on one thread.
    plant: f64,
    env: f64,
    /// Updates/s and FLOP per update at batch 256, updates/s at 100, at the config's batch.
    u256: f64,
    flops256: f64,
    u100: f64,
    u_cfg: f64,
    flops_cfg: f64,
    /// act + env step + store + update steps/s.
    train: f64,
    /// The FMA ceiling of the same threads, GFLOP/s (none without FMA).
    peak: Option<f64>,
    /// The real loop: steps, steps/s, its periodic work, the update rate right after it.
    real: Option<(u64, f64, Phases, f64)>,
    reps: usize,
    threads: usize,
}

/// `config`: the file the figures are for and the real loop's steps (`None`: the default
/// config, Table I nets, no real loop).
pub fn bench(json: bool, reps: usize, threads: usize, config: Option<(&Path, u64)>) -> Result<(), Error> {
    let f = measure(reps, threads, config)?;
    super::out(&if json { to_json(&f) } else { table(&f) })
}

fn measure(reps: usize, threads: usize, config: Option<(&Path, u64)>) -> Result<Figures, Error> {
    let (config, loop_steps) = (config.map(|c| c.0), config.map_or(0, |c| c.1));
    let cfg = config.map(Config::load).transpose()?.unwrap_or_default();
    let batch = cfg.agent.batch_size;
    let plant = plant_steps_per_s(&cfg, reps);
    let env = env_steps_per_s(&cfg, reps);
    let ((u256, flops256), (u100, _), (u_cfg, flops_cfg), train, peak) =
        excavator_rl::rl::with_threads(threads, || {
            // the clock drifts within minutes: the ceiling is the best of runs before and after
            let peak_before = fma_peak_gflops(reps);
            let u256 = updates_per_s(&cfg, 256, reps);
            let u100 = updates_per_s(&cfg, 100, reps);
            let (u_cfg, train, flops_cfg) = update_and_step_per_s(&cfg, reps);
            let u_cfg = (u_cfg, flops_cfg);
            let peak = peak_before.zip(fma_peak_gflops(reps)).map(|(a, b)| a.max(b));
            (u256, u100, u_cfg, train, peak)
        })
        .map_err(Error::Input)?;
    // after the update figures, so that a failed run (e.g. no room in the temp dir) costs
    // little; the update rate again right after it, and the loop read against the mean of both
    let real = match config {
        Some(c) if loop_steps > 0 => {
            let (sps, phases) = real_loop(c, loop_steps, threads)?;
            let after =
                excavator_rl::rl::with_threads(threads, || updates_per_s(&cfg, batch, reps).0).map_err(Error::Input)?;
            Some((loop_steps, sps, phases, after))
        }
        _ => None,
    };
    let sizes = |h: &[usize]| h.iter().map(|n| n.to_string()).collect::<Vec<_>>().join("x");
    let nets = format!(
        "actor {}, critics {} / {}",
        sizes(&cfg.agent.actor_hidden),
        sizes(&cfg.agent.critic1_hidden),
        sizes(&cfg.agent.critic2_hidden)
    );
    let name = config.map_or("default (Table I nets)".to_string(), |p| p.display().to_string());
    let obs_dim = cfg.env.obs.obs_dim();
    Ok(Figures {
        name,
        nets,
        obs_dim,
        batch,
        plant,
        env,
        u256,
        flops256,
        u100,
        u_cfg,
        flops_cfg,
        train,
        peak,
        real,
        reps,
        threads,
    })
}

/// The update at batch 256 against the measured ceiling of the same threads: (GFLOP/s,
/// updates/s the ceiling allows).
fn against_peak(f: &Figures) -> (f64, Option<f64>) {
    (f.u256 * f.flops256 / 1e9, f.peak.map(|p| p * 1e9 / f.flops256))
}

fn to_json(f: &Figures) -> String {
    let (gflops, ceiling) = against_peak(f);
    let real = f.real;
    let j = serde_json::json!({
        "config": f.name,
        "obs_dim": f.obs_dim,
        "batch_size": f.batch,
        "plant_steps_per_s": f.plant,
        "env_steps_per_s": f.env,
        "td3_updates_per_s_b256": f.u256,
        "td3_updates_per_s_b100": f.u100,
        "updates_per_s_config_batch": f.u_cfg,
        "train_steps_per_s": f.train,
        "real_loop_steps": real.map(|r| r.0),
        "real_loop_steps_per_s": real.map(|r| r.1),
        "updates_per_s_config_batch_after_real_loop": real.map(|r| r.3),
        "real_loop_over_update": real.map(|r| r.1 / (0.5 * (f.u_cfg + r.3))),
        "real_loop_eval_s": real.map(|r| r.2.eval_s),
        "real_loop_checkpoint_s": real.map(|r| r.2.checkpoint_s),
        "real_loop_curve_s": real.map(|r| r.2.curve_s),
        "gflops_b256": gflops,
        "gflops_config_batch": f.u_cfg * f.flops_cfg / 1e9,
        "fma_peak_gflops": f.peak,
        "ceiling_updates_per_s_b256": ceiling,
        "fraction_of_peak_b256": f.peak.map(|p| gflops / p),
        "reps": f.reps,
        "threads": f.threads,
    });
    serde_json::to_string_pretty(&j).expect("json") + "\n"
}

fn table(f: &Figures) -> String {
    let (gflops, ceiling) = against_peak(f);
    let (batch, threads) = (f.batch, f.threads);
    let mut s = String::new();
    line!(s, "{}: {}; median of {} repetitions; env on one thread, updates on {threads}", f.name, f.nets, f.reps);
    line!(s, "{:<40} {:>14.0}", "plant control steps/s (the machine alone)", f.plant);
    line!(s, "{:<40} {:>14.0}", "env control steps/s", f.env);
    line!(s, "{:<40} {:>14.1}", "updates/s, batch 256", f.u256);
    line!(s, "{:<40} {:>14.1}", "updates/s, batch 100", f.u100);
    line!(s, "{:<40} {:>14.1}", format!("updates/s, batch {batch} (the config's)"), f.u_cfg);
    line!(s, "{:<40} {:>14.1}", format!("act+step+store+update /s (batch {batch})"), f.train);
    if let Some((loop_steps, sps, p, after)) = f.real {
        let wall = loop_steps as f64 / sps;
        line!(
            s,
            "{:<40} {:>14.1}   ({:.2} of the update rate, {:.1} before it and {:.1} after)",
            format!("real train loop steps/s ({loop_steps} steps)"),
            sps,
            sps / (0.5 * (f.u_cfg + after)),
            f.u_cfg,
            after
        );
        line!(
            s,
            "{:<40} {:>14}   evaluation {:.1} s, checkpoints {:.1} s, curve {:.1} s",
            format!("  of its {wall:.1} s"),
            "",
            p.eval_s,
            p.checkpoint_s,
            p.curve_s
        );
    }
    line!(s, "{:<40} {:>14.1}   ({:.0} MFLOP/update)", "GFLOP/s of the update, batch 256", gflops, f.flops256 / 1e6);
    match (f.peak, ceiling) {
        (Some(p), Some(c)) => {
            line!(s, "{:<40} {:>14.1}", format!("FMA peak GFLOP/s, {threads} thread(s)"), p);
            line!(
                s,
                "{:<40} {:>14.0}   ({:.0} % of it reached)",
                "ceiling: updates/s at batch 256",
                c,
                100.0 * f.u256 / c
            );
        }
        _ => line!(s, "FMA peak: not measured (no AVX2/AVX-512 FMA on this CPU)"),
    }
    s
}
