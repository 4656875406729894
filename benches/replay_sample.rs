//! `cargo bench --bench replay_sample`: microseconds per `Replay::sample` of the recommended
//! preset's batch (128 rows, 58 observations, 3-step targets) as the buffer fills, from one
//! that fits the caches to the preset's 500,000 transitions (242 MB). Tells how much of the
//! training step is the memory system rather than arithmetic.

use excavator_rl::perf::median_rate;
use excavator_rl::rl::replay::{Batch, Replay};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    let (obs_dim, act_dim, rew_dim, rows) = (58, 4, 1, 128);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let obs: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (act, rew) = (vec![0.1f32; act_dim], vec![-0.5f32; rew_dim]);
    println!("{:>12} {:>10} {:>14}", "transitions", "MB", "us per sample");
    for len in [1_000usize, 10_000, 100_000, 500_000] {
        let mut replay = Replay::new(len, obs_dim, act_dim, rew_dim);
        for i in 0..len {
            replay.push(&obs, &act, &rew, &obs, false, i % 200 == 199);
        }
        let mut b = Batch::new(rows, obs_dim, act_dim, rew_dim);
        let n = 2_000;
        let rate = median_rate(7, n as f64, || {
            for _ in 0..n {
                replay.sample(&mut rng, &mut b, 3, 0.95);
            }
            std::hint::black_box(&b);
        });
        let mb = (len * (2 * obs_dim + act_dim + rew_dim) * 4) as f64 / 1e6;
        println!("{len:>12} {mb:>10.0} {:>14.1}", 1e6 / rate);
    }
}
