//! `excavator-rl bench`: throughput figures, each the median of several timed repetitions
//! after a warm-up. The environment runs on one thread; the update and training-loop figures
//! in a pool of `--threads` (2: the update's independent tasks side by side, `Agent::update`).

use crate::cli::Failure;
use crate::config::Config;
use crate::env::Env;
use crate::rl::{Agent, AgentParams};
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
pub fn env_steps_per_s(reps: usize) -> f64 {
    let mut env = run::env_from(&Config::default());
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

/// A TD3 agent with the Table I nets and a replay buffer of random transitions.
fn agent_and_replay(batch: usize) -> (Agent, crate::rl::replay::Replay) {
    let ap = AgentParams { batch_size: batch, ..Default::default() };
    let agent = Agent::new(ap, 17, 4, 1, 1, 2);
    let mut rb = crate::rl::replay::Replay::new(20_000, 17, 4, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20_000 {
        let o: [f32; 17] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let a: [f32; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        rb.push(&o, &a, &[rng.random_range(-5.0..3.0)], &o, false, false);
    }
    (agent, rb)
}

/// TD3 updates per second (and FLOP per update) at a batch size, Table I nets.
pub fn td3_updates_per_s(batch: usize, reps: usize) -> (f64, f64) {
    let (mut agent, rb) = agent_and_replay(batch);
    let n = 200;
    let rate = median_rate(reps, n as f64, || {
        for _ in 0..n {
            std::hint::black_box(agent.update(&rb));
        }
    });
    (rate, agent.flops_per_update())
}

/// Full training-loop steps per second (act + env step + store + one update), Table I nets.
pub fn train_steps_per_s(reps: usize) -> f64 {
    let mut cfg = Config::default();
    cfg.train.learning_starts = 1_000;
    cfg.train.buffer_size = 100_000;
    let mut t = run::make_trainer(&cfg);
    for _ in 0..cfg.train.learning_starts {
        t.step();
    }
    let n = 200;
    median_rate(reps, n as f64, || {
        for _ in 0..n {
            std::hint::black_box(t.step());
        }
    })
}

pub fn bench(json: bool, reps: usize, threads: usize) -> Result<(), Failure> {
    let env = env_steps_per_s(reps);
    let ((u256, flops256), (u100, _), train) = crate::rl::with_threads(threads, || {
        (td3_updates_per_s(256, reps), td3_updates_per_s(100, reps), train_steps_per_s(reps))
    })
    .map_err(|msg| Failure { code: 2, msg })?;
    let gflops = u256 * flops256 / 1e9;
    if json {
        let j = serde_json::json!({
            "env_steps_per_s": env,
            "td3_updates_per_s_b256": u256,
            "td3_updates_per_s_b100": u100,
            "train_steps_per_s": train,
            "gflops_b256": gflops,
            "reps": reps,
            "threads": threads,
        });
        println!("{}", serde_json::to_string_pretty(&j).expect("json"));
    } else {
        println!("median of {reps} repetitions; env on one thread, updates on {threads}");
        println!("{:<34} {:>14.0}", "env control steps/s", env);
        println!("{:<34} {:>14.1}", "TD3 updates/s, batch 256", u256);
        println!("{:<34} {:>14.1}", "TD3 updates/s, batch 100", u100);
        println!("{:<34} {:>14.1}", "training loop steps/s (batch 256)", train);
        println!("{:<34} {:>14.1}   ({:.0} MFLOP/update)", "GFLOP/s of the update, batch 256", gflops, flops256 / 1e6);
    }
    Ok(())
}
