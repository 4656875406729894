//! `excavator-rl bench`: throughput figures, each the median of several timed repetitions
//! after a warm-up. The environment runs on one thread; the update and training-loop figures
//! in a pool of `--threads` (2: the update's independent tasks side by side, `Agent::update`).
//! Without `--config` the nets are Table I's (the default config); with it, the config's
//! environment, observation, nets and batch size.

use crate::cli::Failure;
use crate::config::Config;
use crate::env::Env;
use crate::env::excavator::ExcavatorEnv;
use crate::rl::Trainer;
use crate::run;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Median of `reps` timings of `f`, as `work / seconds` per run; one untimed warm-up first.
fn median_rate(reps: usize, work: f64, mut f: impl FnMut()) -> f64 {
    f();
    let mut rates: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            work / t.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    rates[rates.len() / 2]
}

/// Control steps of the simulator (sub-steps, kinematics, reward, observation) per second.
pub fn env_steps_per_s(cfg: &Config, reps: usize) -> f64 {
    let mut env = run::env_from(cfg);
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

/// A trainer of `cfg` (with `batch` if given) whose replay holds its first 1,000 transitions
/// (random actions, as at the start of training).
fn warm_trainer(cfg: &Config, batch: Option<usize>) -> Trainer<ExcavatorEnv> {
    let mut cfg = cfg.clone();
    if let Some(b) = batch {
        cfg.agent.batch_size = b;
    }
    cfg.train.learning_starts = cfg.agent.batch_size.max(1_000) as u64;
    cfg.train.buffer_size = 100_000;
    let mut t = run::make_trainer(&cfg);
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
            std::hint::black_box(t.agent.update(&t.replay));
        }
    });
    (rate, t.agent.flops_per_update())
}

/// Full training-loop steps per second (act + env step + store + one update), the config's batch.
pub fn train_steps_per_s(cfg: &Config, reps: usize) -> f64 {
    let mut t = warm_trainer(cfg, None);
    let n = 200;
    median_rate(reps, n as f64, || {
        for _ in 0..n {
            std::hint::black_box(t.step());
        }
    })
}

/// `config`: the file the figures are for (`None`: the default config, Table I nets).
pub fn bench(json: bool, reps: usize, threads: usize, config: Option<&std::path::Path>) -> Result<(), Failure> {
    let input = |msg: String| Failure { code: 2, msg };
    let cfg = config.map(Config::load).transpose().map_err(|e| input(e.to_string()))?.unwrap_or_default();
    let batch = cfg.agent.batch_size;
    let env = env_steps_per_s(&cfg, reps);
    let ((u256, flops256), (u100, _), (u_cfg, flops_cfg), train) = crate::rl::with_threads(threads, || {
        let u256 = updates_per_s(&cfg, 256, reps);
        let u100 = updates_per_s(&cfg, 100, reps);
        let u_cfg = match batch {
            256 => u256,
            100 => u100,
            b => updates_per_s(&cfg, b, reps),
        };
        (u256, u100, u_cfg, train_steps_per_s(&cfg, reps))
    })
    .map_err(input)?;
    let gflops = u256 * flops256 / 1e9;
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
            "obs_dim": run::env_from(&cfg).obs_dim(),
            "batch_size": batch,
            "env_steps_per_s": env,
            "td3_updates_per_s_b256": u256,
            "td3_updates_per_s_b100": u100,
            "updates_per_s_config_batch": u_cfg,
            "train_steps_per_s": train,
            "gflops_b256": gflops,
            "gflops_config_batch": u_cfg * flops_cfg / 1e9,
            "reps": reps,
            "threads": threads,
        });
        println!("{}", serde_json::to_string_pretty(&j).expect("json"));
    } else {
        println!("{name}: {nets}; median of {reps} repetitions; env on one thread, updates on {threads}");
        println!("{:<40} {:>14.0}", "env control steps/s", env);
        println!("{:<40} {:>14.1}", "updates/s, batch 256", u256);
        println!("{:<40} {:>14.1}", "updates/s, batch 100", u100);
        println!("{:<40} {:>14.1}", format!("updates/s, batch {batch} (the config's)"), u_cfg);
        println!("{:<40} {:>14.1}", format!("training loop steps/s (batch {batch})"), train);
        println!("{:<40} {:>14.1}   ({:.0} MFLOP/update)", "GFLOP/s of the update, batch 256", gflops, flops256 / 1e6);
    }
    Ok(())
}
