//! gymnasium `Pendulum-v1`, ported exactly (dynamics, reward, limits, reset distribution,
//! 200-step time limit) as a validation task for the learner. The action is normalised:
//! torque = 2·a, a ∈ [-1, 1].

use crate::rl::{Env, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;
/// gymnasium's `TimeLimit` for Pendulum-v1.
pub const MAX_EPISODE_STEPS: usize = 200;

#[derive(Clone, Debug, Default)]
pub struct Pendulum {
    /// θ (0 = upright), rad.
    pub th: f64,
    /// θ̇, rad/s.
    pub thdot: f64,
    steps: usize,
}

fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    fn observe(&self, obs: &mut [f32]) {
        obs[0] = self.th.cos() as f32;
        obs[1] = self.th.sin() as f32;
        obs[2] = self.thdot as f32;
    }

    /// One step with a torque in N·m (clipped to ±2), as gymnasium's `step`.
    pub fn step_torque(&mut self, torque: f64, obs: &mut [f32]) -> Step {
        let u = torque.clamp(-MAX_TORQUE, MAX_TORQUE);
        let cost = angle_normalize(self.th).powi(2) + 0.1 * self.thdot.powi(2) + 0.001 * u * u;
        let newthdot = (self.thdot + (3.0 * G / (2.0 * L) * self.th.sin() + 3.0 / (M * L * L) * u) * DT)
            .clamp(-MAX_SPEED, MAX_SPEED);
        self.th += newthdot * DT;
        self.thdot = newthdot;
        self.steps += 1;
        self.observe(obs);
        Step { reward: -cost, terminated: false, truncated: self.steps >= MAX_EPISODE_STEPS }
    }
}

impl Env for Pendulum {
    fn obs_dim(&self) -> usize {
        3
    }

    fn act_dim(&self) -> usize {
        1
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.th = rng.random_range(-PI..PI);
        self.thdot = rng.random_range(-1.0..1.0);
        self.steps = 0;
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        self.step_torque(MAX_TORQUE * action[0] as f64, obs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::AdamParams;
    use crate::rl::trainer::evaluate_return;
    use crate::rl::{AgentParams, TrainParams, Trainer};

    /// gymnasium 1.4.0 rollout (tests/data/golden_pendulum_v1.csv): state before the step, the
    /// torque, the reward and the observation after it.
    #[test]
    fn matches_gymnasium_rollout() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden_pendulum_v1.csv");
        let text = std::fs::read_to_string(path).unwrap();
        let mut obs = [0.0f32; 3];
        let mut n = 0;
        for line in text.lines().filter(|l| !l.starts_with('#')).skip(1) {
            let v: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
            let mut p = Pendulum { th: v[1], thdot: v[2], steps: 0 };
            let s = p.step_torque(v[3], &mut obs);
            assert!((s.reward - v[4]).abs() < 1e-6, "row {n}: {} vs {}", s.reward, v[4]);
            for i in 0..3 {
                assert!((obs[i] as f64 - v[5 + i]).abs() < 1e-5, "row {n} obs {i}");
            }
            n += 1;
        }
        assert!(n >= 300);
    }

    #[test]
    fn time_limit_and_speed_clip() {
        let mut p = Pendulum::default();
        let mut obs = [0.0f32; 3];
        p.reset(0, &mut obs);
        for k in 1..=MAX_EPISODE_STEPS {
            let s = p.step(&[1.0], &mut obs);
            assert_eq!(s.truncated, k == MAX_EPISODE_STEPS);
            assert!(p.thdot.abs() <= MAX_SPEED);
        }
    }

    /// TD3 learns Pendulum-v1 in 20,000 steps with the paper's Table I network sizes: mean
    /// evaluation return better than -250 for each of 2 seeds. Settings of the RL Baselines3
    /// Zoo for TD3 on Pendulum-v1 (γ 0.98, lr 1e-3, σ 0.1), with learning_starts 5,000 instead
    /// of 10,000 to leave more of the 20,000-step budget to learning.
    fn train(seed: u64) -> f64 {
        let adam = AdamParams { lr: 1e-3, ..Default::default() };
        let ap = AgentParams { gamma: 0.98, actor_adam: adam.clone(), critic_adam: adam, ..Default::default() };
        let lp = TrainParams { learning_starts: 5_000, buffer_size: 200_000, ..Default::default() };
        let mut t = Trainer::new(Pendulum::default(), ap, lp, seed);
        for _ in 0..20_000 {
            t.step();
        }
        evaluate_return(&mut t.agent, &mut Pendulum::default(), 10, 10_000 + seed)
    }

    #[test]
    fn td3_learns_pendulum_in_20k_steps_for_two_seeds() {
        let handles: Vec<_> = [1u64, 2].into_iter().map(|s| std::thread::spawn(move || (s, train(s)))).collect();
        for h in handles {
            let (seed, ret) = h.join().unwrap();
            assert!(ret > -250.0, "seed {seed}: {ret}");
        }
    }
}
