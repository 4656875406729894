//! `excavator-rl bench`: throughput figures, each the median of several timed repetitions
//! after a warm-up. The environment runs on one thread; the update and training-loop figures
//! in a pool of `--threads` (2: the update's independent tasks side by side, `Agent::update`).
//! Without `--config` the nets are Table I's (the default config); with it, the config's
//! environment, observation, nets and batch size, and the real `train` loop of that config
//! (`real_loop`), so that the loop's rate is read against the update's in one command. The
//! ceiling the update is compared with is measured too (`fma_peak_gflops`): the clock of these
//! machines varies from day to day.

use super::line;
use crate::config::Config;
use crate::env::Env;
use crate::error::Error;
use crate::rl::Trainer;
use crate::run::{self, Phases, TrainOptions};
use crate::setup;
use crate::task::env::ExcavatorEnv;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// `reps` timings of `f` as `work / seconds` per run, sorted; one untimed warm-up first.
fn rates(reps: usize, work: f64, mut f: impl FnMut()) -> Vec<f64> {
    f();
    let mut rates: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            work / t.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    rates
}

/// The median of `rates` (also used by `benches/gemm_shapes.rs`).
pub fn median_rate(reps: usize, work: f64, f: impl FnMut()) -> f64 {
    median(rates(reps, work, f))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Control steps of the simulator (sub-steps, kinematics, reward, observation) per second.
pub fn env_steps_per_s(cfg: &Config, reps: usize) -> f64 {
    let mut env = setup::env(cfg);
    let mut obs = vec![0.0f32; env.obs_dim()];
    env.reset(0, &mut obs);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let actions: Vec<[f32; 4]> = (0..1024).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
    let n = 200_000;
    let mut k = 0u64;
    median_rate(reps, n as f64, || {
        for i in 0..n {
            let s = env.step(&actions[i % actions.len()], &mut obs);
            if s.terminated || s.truncated {
                k += 1;
                env.reset(k, &mut obs);
            }
        }
        std::hint::black_box(&obs);
    })
}

/// Independent FMA chains per loop round: with a latency of 4 cycles and two FMA ports, 8
/// keep both ports busy; 12 leave a margin.
const CHAINS: usize = 12;

/// `rounds` × `CHAINS` fused multiply-adds on 16 f32 lanes (AVX-512), x ← x·a + b: the chains
/// converge to b/(1 - a) = 1 (no overflow, no subnormals). Returns their sum.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fma_rounds_avx512(rounds: u64) -> f32 {
    use std::arch::x86_64::*;
    let (a, b) = (_mm512_set1_ps(0.999_999), _mm512_set1_ps(1e-6));
    let mut x = [_mm512_set1_ps(0.0); CHAINS];
    for _ in 0..rounds {
        for x in &mut x {
            *x = _mm512_fmadd_ps(*x, a, b);
        }
    }
    x.iter().map(|&v| _mm512_reduce_add_ps(v)).sum()
}

/// The same on 8 lanes (AVX2 with FMA).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn fma_rounds_avx2(rounds: u64) -> f32 {
    use std::arch::x86_64::*;
    let (a, b) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-6));
    let mut x = [_mm256_set1_ps(0.0); CHAINS];
    for _ in 0..rounds {
        for x in &mut x {
            *x = _mm256_fmadd_ps(*x, a, b);
        }
    }
    let s = x.iter().fold(_mm256_set1_ps(0.0), |s, &v| _mm256_add_ps(s, v));
    let q = _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps::<1>(s));
    let q = _mm_hadd_ps(q, q);
    _mm_cvtss_f32(_mm_hadd_ps(q, q))
}

/// The f32 FMA ceiling of the threads of the current pool, measured: all run `fma_rounds_*`
/// at once (the widest the CPU has), GFLOP/s of them together, the best of `reps` + 2 runs
/// (a ceiling: interruptions only lower a run). `None` on a CPU without FMA vectors (the
/// ratio to the ceiling is then not reported).
pub fn fma_peak_gflops(reps: usize) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        let (lanes, run): (usize, fn(u64) -> f32) = if is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has the instructions the function is compiled for
            (16, |n| unsafe { fma_rounds_avx512(n) })
        } else if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            // SAFETY: as above
            (8, |n| unsafe { fma_rounds_avx2(n) })
        } else {
            return None;
        };
        let rounds = 10_000_000u64; // about 0.03-0.06 s at 2-3.5 GHz
        let flop = (rayon::current_num_threads() * CHAINS * lanes * 2) as f64 * rounds as f64;
        let r = rates(reps + 2, flop / 1e9, || {
            rayon::broadcast(|_| std::hint::black_box(run(std::hint::black_box(rounds))));
        });
        r.last().copied()
    }
    #[cfg(not(target_arch = "x86_64"))]
    None
}

/// A trainer of `cfg` (with `batch` if given) whose replay holds its first 1,000 transitions
/// (random actions, as at the start of training).
fn warm_trainer(cfg: &Config, batch: Option<usize>) -> Trainer<ExcavatorEnv> {
    let mut cfg = cfg.clone();
    if let Some(b) = batch {
        cfg.agent.batch_size = b;
    }
    cfg.train.learning_starts = cfg.agent.batch_size.max(1_000) as u64;
    cfg.train.buffer_size = 100_000;
    let mut t = setup::trainer(&cfg);
    for _ in 0..cfg.train.learning_starts {
        t.step();
    }
    t
}

/// Updates (TD3 or DDPG, per `cfg.agent.algo`) per second at a batch size, and FLOP per update.
pub fn updates_per_s(cfg: &Config, batch: usize, reps: usize) -> (f64, f64) {
    let mut t = warm_trainer(cfg, Some(batch));
    let n = 200;
    let rate = median_rate(reps, n as f64, || {
        for _ in 0..n {
            std::hint::black_box(t.learner.update(&mut t.agent, &t.replay, None));
        }
    });
    (rate, t.agent.flops_per_update())
}

/// Updates per second at the config's batch and steps per second of the training step (act +
/// env step + store + one update), timed in alternation (update, step, update, ...) so that
/// the machine's drift falls on both alike; and FLOP per update.
pub fn update_and_step_per_s(cfg: &Config, reps: usize) -> (f64, f64, f64) {
    let (mut u, mut l) = (warm_trainer(cfg, None), warm_trainer(cfg, None));
    let n = 200;
    let time = |f: &mut dyn FnMut()| {
        let t = Instant::now();
        (0..n).for_each(|_| f());
        n as f64 / t.elapsed().as_secs_f64()
    };
    let (mut ur, mut lr) = (Vec::new(), Vec::new());
    for rep in 0..=reps.max(1) {
        let a = time(&mut || {
            std::hint::black_box(u.learner.update(&mut u.agent, &u.replay, None));
        });
        let b = time(&mut || {
            std::hint::black_box(l.step());
        });
        if rep > 0 {
            // rep 0 warms up
            ur.push(a);
            lr.push(b);
        }
    }
    (median(ur), median(lr), u.agent.flops_per_update())
}

/// The real `train` loop of `config` for `steps` steps, its evaluations and checkpoints at
/// their configured intervals, in a temporary run directory: steps/s and where the time went.
pub fn real_loop(config: &Path, steps: u64, threads: usize) -> Result<(f64, Phases), Error> {
    let dir = std::env::temp_dir().join(format!("excavator-rl-bench-{}", std::process::id()));
    let opts = TrainOptions {
        config: Some(config.into()),
        seed: Some(0),
        out: Some(dir.clone()),
        resume: None,
        force: true,
        total_steps: None,
        sets: vec![format!("train.total_steps={steps}")],
        threads,
    };
    let done = run::train(&opts, &AtomicBool::new(false), &mut |_| Ok(()));
    let _ = std::fs::remove_dir_all(&dir);
    let done = done?;
    Ok((done.steps as f64 / done.wall_s, done.phases))
}

/// `config`: the file the figures are for and the real loop's steps (`None`: the default
/// config, Table I nets, no real loop).
pub fn bench(json: bool, reps: usize, threads: usize, config: Option<(&Path, u64)>) -> Result<(), Error> {
    let (config, loop_steps) = (config.map(|c| c.0), config.map_or(0, |c| c.1));
    let cfg = config.map(Config::load).transpose()?.unwrap_or_default();
    let batch = cfg.agent.batch_size;
    let env = env_steps_per_s(&cfg, reps);
    let ((u256, flops256), (u100, _), (u_cfg, flops_cfg), train, peak) = crate::rl::with_threads(threads, || {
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
                crate::rl::with_threads(threads, || updates_per_s(&cfg, batch, reps).0).map_err(Error::Input)?;
            Some((sps, phases, after))
        }
        _ => None,
    };
    let gflops = u256 * flops256 / 1e9;
    // the update at batch 256 against the measured ceiling of the same threads
    let ceiling = peak.map(|p| p * 1e9 / flops256);
    let sizes = |h: &[usize]| h.iter().map(|n| n.to_string()).collect::<Vec<_>>().join("x");
    let nets = format!(
        "actor {}, critics {} / {}",
        sizes(&cfg.agent.actor_hidden),
        sizes(&cfg.agent.critic1_hidden),
        sizes(&cfg.agent.critic2_hidden)
    );
    let name = config.map_or("default (Table I nets)".to_string(), |p| p.display().to_string());
    if json {
        let j = serde_json::json!({
            "config": name,
            "obs_dim": cfg.env.obs.obs_dim(),
            "batch_size": batch,
            "env_steps_per_s": env,
            "td3_updates_per_s_b256": u256,
            "td3_updates_per_s_b100": u100,
            "updates_per_s_config_batch": u_cfg,
            "train_steps_per_s": train,
            "real_loop_steps": real.map(|_| loop_steps),
            "real_loop_steps_per_s": real.map(|r| r.0),
            "updates_per_s_config_batch_after_real_loop": real.map(|r| r.2),
            "real_loop_over_update": real.map(|r| r.0 / (0.5 * (u_cfg + r.2))),
            "real_loop_eval_s": real.map(|r| r.1.eval_s),
            "real_loop_checkpoint_s": real.map(|r| r.1.checkpoint_s),
            "real_loop_curve_s": real.map(|r| r.1.curve_s),
            "gflops_b256": gflops,
            "gflops_config_batch": u_cfg * flops_cfg / 1e9,
            "fma_peak_gflops": peak,
            "ceiling_updates_per_s_b256": ceiling,
            "fraction_of_peak_b256": peak.map(|p| gflops / p),
            "reps": reps,
            "threads": threads,
        });
        super::out(&(serde_json::to_string_pretty(&j).expect("json") + "\n"))?;
    } else {
        let mut s = String::new();
        line!(s, "{name}: {nets}; median of {reps} repetitions; env on one thread, updates on {threads}");
        line!(s, "{:<40} {:>14.0}", "env control steps/s", env);
        line!(s, "{:<40} {:>14.1}", "updates/s, batch 256", u256);
        line!(s, "{:<40} {:>14.1}", "updates/s, batch 100", u100);
        line!(s, "{:<40} {:>14.1}", format!("updates/s, batch {batch} (the config's)"), u_cfg);
        line!(s, "{:<40} {:>14.1}", format!("act+step+store+update /s (batch {batch})"), train);
        if let Some((sps, p, after)) = real {
            let wall = loop_steps as f64 / sps;
            line!(
                s,
                "{:<40} {:>14.1}   ({:.2} of the update rate, {:.1} before it and {:.1} after)",
                format!("real train loop steps/s ({loop_steps} steps)"),
                sps,
                sps / (0.5 * (u_cfg + after)),
                u_cfg,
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
        line!(s, "{:<40} {:>14.1}   ({:.0} MFLOP/update)", "GFLOP/s of the update, batch 256", gflops, flops256 / 1e6);
        match (peak, ceiling) {
            (Some(p), Some(c)) => {
                line!(s, "{:<40} {:>14.1}", format!("FMA peak GFLOP/s, {threads} thread(s)"), p);
                line!(
                    s,
                    "{:<40} {:>14.0}   ({:.0} % of it reached)",
                    "ceiling: updates/s at batch 256",
                    c,
                    100.0 * u256 / c
                );
            }
            _ => line!(s, "FMA peak: not measured (no AVX2/AVX-512 FMA on this CPU)"),
        }
        super::out(&s)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    /// Each FMA chain follows x ← x·a + b from 0: after r rounds x = (1 - aʳ)·b/(1 - a), so the
    /// loops compute what is counted (12 chains × lanes of them), on each path the CPU has.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn fma_loops_compute_the_counted_chains() {
        let r = 1000u64;
        let x = (1.0 - 0.999_999f64.powi(r as i32)) * 1e-6 / (1.0 - 0.999_999f64);
        let check = |got: f32, lanes: usize| {
            let want = x * (super::CHAINS * lanes) as f64;
            assert!((got as f64 - want).abs() < 1e-3 * want, "{got} vs {want}");
        };
        if is_x86_feature_detected!("avx512f") {
            // SAFETY: checked above
            check(unsafe { super::fma_rounds_avx512(r) }, 16);
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            // SAFETY: checked above
            check(unsafe { super::fma_rounds_avx2(r) }, 8);
        }
        let peak = crate::rl::with_threads(1, || super::fma_peak_gflops(1)).expect("pool");
        assert!(peak.is_none_or(|p| p.is_finite() && p > 0.0), "{peak:?}");
    }
}
