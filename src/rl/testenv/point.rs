//! A tiny continuous task to prove the learner learns: move a point in the plane to a goal.
//! x ← clip(x + 0.1·a, -1, 1), reward -||x - g||, 50 steps; obs = (x, g).

use crate::rl::{Env, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const EPISODE_STEPS: usize = 50;
const GAIN: f32 = 0.1;

#[derive(Clone, Debug, Default)]
pub struct PointGoal {
    x: [f32; 2],
    g: [f32; 2],
    steps: usize,
}

impl PointGoal {
    fn observe(&self, obs: &mut [f32]) {
        obs[..2].copy_from_slice(&self.x);
        obs[2..4].copy_from_slice(&self.g);
    }

    pub fn distance(&self) -> f32 {
        ((self.x[0] - self.g[0]).powi(2) + (self.x[1] - self.g[1]).powi(2)).sqrt()
    }
}

impl Env for PointGoal {
    fn obs_dim(&self) -> usize {
        4
    }

    fn act_dim(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.x = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        self.g = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        self.steps = 0;
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        for (x, a) in self.x.iter_mut().zip(action) {
            *x = (*x + GAIN * a.clamp(-1.0, 1.0)).clamp(-1.0, 1.0);
        }
        self.steps += 1;
        self.observe(obs);
        Step { reward: -self.distance() as f64, terminated: false, truncated: self.steps >= EPISODE_STEPS }
    }
}
