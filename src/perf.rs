//! Speed measurements: medians of timed repetitions after a warm-up, the machine's FMA
//! ceiling (the clock of these machines varies from day to day), and the rates of the
//! environment, the update and the real training loop. `bench` prints them; `benches/` use
//! the same timers.

use crate::config::Config;
use crate::error::Error;
use crate::rl::Trainer;
use crate::rl::env::Env;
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

/// Control steps of the config's plant alone (`Excavator::step`: sub-steps, a learned
/// actuator's networks where the machine has one, kinematics) per second, on one thread.
pub fn plant_steps_per_s(cfg: &Config, reps: usize) -> f64 {
    let mut plant = cfg.machine().plant(cfg.env.control_dt_s);
    let home = plant.params.inverse_vertical(&nalgebra::Vector3::from(cfg.eval.home_tip_m));
    let q0 = home.unwrap_or([0.0, 0.5, -1.5, -1.0]);
    plant.reset(q0);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let u: Vec<[f64; 4]> = (0..1024).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
    let n = 500_000;
    median_rate(reps, n as f64, || {
        for i in 0..n {
            // a new command every 8 periods, as a controller's vary, and back home every 20 s
            plant.step(&u[(i / 8) % u.len()]);
            if i % 400 == 399 {
                plant.reset(q0);
            }
        }
        std::hint::black_box(plant.q());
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
/// (random actions, as at the start of training), its updates the full ones: an actor hold
/// (`train.actor_hold_steps`, critic-only updates) would time the cheaper update of a phase.
fn warm_trainer(cfg: &Config, batch: Option<usize>) -> Trainer<ExcavatorEnv> {
    let mut cfg = cfg.clone();
    if let Some(b) = batch {
        cfg.agent.batch_size = b;
    }
    cfg.train.learning_starts = cfg.agent.batch_size.max(1_000) as u64;
    cfg.train.actor_hold_steps = 0;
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
    let parent = private_temp_dir()?;
    let dir = parent.join("run");
    let opts = TrainOptions {
        config: Some(config.into()),
        seed: Some(0),
        out: Some(dir.clone()),
        resume: None,
        force: true,
        total_steps: None,
        sets: vec![format!("train.total_steps={steps}")],
        threads,
        init: None,
    };
    let done = run::train(&opts, &AtomicBool::new(false), &mut |_| Ok(()));
    let _ = std::fs::remove_dir_all(&parent);
    let done = done?;
    Ok((done.steps as f64 / done.wall_s, done.phases))
}

/// A new directory of this process's own in the system's temporary folder (mode 0700): its
/// name is random, and creating it fails rather than follow or reuse anything there.
fn private_temp_dir() -> Result<std::path::PathBuf, Error> {
    let mut rng = rand::rng();
    let mut last = None;
    for _ in 0..16 {
        let dir = std::env::temp_dir().join(format!(
            "excavator-rl-bench-{}-{:016x}",
            std::process::id(),
            rng.random::<u64>()
        ));
        let mut b = std::fs::DirBuilder::new();
        #[cfg(unix)]
        std::os::unix::fs::DirBuilderExt::mode(&mut b, 0o700);
        match b.create(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) => last = Some((dir, e)),
        }
    }
    let (dir, e) = last.expect("tried");
    Err(Error::io("create the temporary directory", &dir, e))
}

#[cfg(test)]
mod tests {
    /// The timed update of a preset that holds its actor at first is the full one.
    #[test]
    fn warm_trainer_times_the_full_update() {
        let cfg = crate::config::Config::load(std::path::Path::new("td3_independent_adaptive")).expect("preset");
        assert!(cfg.train.actor_hold_steps > 0);
        let t = super::warm_trainer(&cfg, Some(32));
        assert!(!t.agent.actor_held());
    }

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
