//! The training loop, generic over any `Env`: act (random for the first `learning_starts`
//! steps, then π(s) + exploration noise), step, store, update.

use crate::error::Error;
use crate::limits::{self, Bad, check, count, non_negative, positive, probability};
use crate::rl::agent::{Agent, AgentParams, UpdateStats};
use crate::rl::env::Env;
use crate::rl::learner::Learner;
use crate::rl::noise::{Noise, NoiseKind};
use crate::rl::replay::Replay;
use crate::tensors::{Loaded, State, TensorBag};
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The `[train]` config section: budget, schedule and loop settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainParams {
    /// Environment steps to train for.
    pub total_steps: u64,
    /// Master seed (overridden by `train --seed`).
    pub seed: u64,
    /// Evaluate the policy on the paths every this many steps (at the next episode end).
    pub eval_every_steps: u64,
    /// Write a resumable checkpoint every this many steps.
    pub checkpoint_every_steps: u64,
    /// Replay capacity, transitions.
    pub buffer_size: usize,
    /// Uniform random actions before this many steps (`warmup`); updates start after it.
    pub learning_starts: u64,
    /// What acts before `learning_starts`: uniform random actions, or the policy with its
    /// exploration noise (a warm start, whose policy already knows the task).
    pub warmup: Warmup,
    /// Critic-only updates for this many steps after `learning_starts`, the actor held: a
    /// warm start from a policy brings no critics, and fresh ones would steer it anywhere.
    pub actor_hold_steps: u64,
    /// Gradient updates per environment step.
    pub updates_per_step: usize,
    /// The learner stores reward × reward_scale (logged returns stay unscaled). Keeps the
    /// values Q ~ r/(1-γ) near unit scale, which Adam-trained critics reach quickly.
    pub reward_scale: f64,
    pub exploration: NoiseKind,
    /// Exploration noise σ in the normalised action space.
    pub exploration_sigma: f64,
    /// Opt-in: both learning rates fall linearly from their configured values at
    /// `learning_starts` to this fraction of them at `total_steps` (none = constant).
    pub lr_end_factor: Option<f64>,
    /// OU mean reversion θ per step (Ornstein-Uhlenbeck only).
    pub ou_theta: f64,
}

/// `TrainParams::warmup`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Warmup {
    Random,
    Policy,
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            total_steps: 200_000,
            seed: 0,
            eval_every_steps: 20_480,
            checkpoint_every_steps: 50_000,
            buffer_size: 1_000_000,
            learning_starts: 10_000,
            warmup: Warmup::Random,
            actor_hold_steps: 0,
            updates_per_step: 1,
            reward_scale: 1.0,
            exploration: NoiseKind::Gaussian,
            exploration_sigma: 0.1,
            lr_end_factor: None,
            ou_theta: 0.15,
        }
    }
}

impl TrainParams {
    /// The `[train]` section's own checks (its buffer against the batch is the config's).
    pub fn check(&self) -> Result<(), Bad> {
        let max = limits::MAX_TOTAL_STEPS;
        let steps = self.total_steps;
        check((1..=max).contains(&steps), "train.total_steps", format!("must be in 1..={max}, got {steps}"))?;
        count(self.updates_per_step, limits::MAX_UPDATES_PER_STEP, "train.updates_per_step")?;
        non_negative(self.exploration_sigma, "train.exploration_sigma")?;
        if let Some(f) = self.lr_end_factor {
            check(f > 0.0 && f <= 1.0, "train.lr_end_factor", format!("must be in (0, 1], got {}", limits::num(f)))?;
        }
        positive(self.reward_scale, "train.reward_scale")?;
        probability(self.ou_theta, "train.ou_theta")?;
        check(self.eval_every_steps >= 1, "train.eval_every_steps", "must be >= 1")?;
        check(self.checkpoint_every_steps >= 1, "train.checkpoint_every_steps", "must be >= 1")
    }

    /// Fraction of the learning phase done at env step `step`: 0 up to `learning_starts`,
    /// 1 at `total_steps`, the clock of the linear schedules.
    fn progress(&self, step: u64) -> f64 {
        let span = self.total_steps.saturating_sub(self.learning_starts).max(1) as f64;
        (step.saturating_sub(self.learning_starts) as f64 / span).min(1.0)
    }

    /// Learning-rate multiplier at env step `step` (the schedule of `lr_end_factor`).
    pub fn lr_factor_at(&self, step: u64) -> f64 {
        1.0 + (self.lr_end_factor.unwrap_or(1.0) - 1.0) * self.progress(step)
    }
}

/// Statistics of a finished episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeStats {
    pub episode: u64,
    pub ret: f64,
    pub len: u64,
    /// Per-step means of the env's reward components.
    pub components: Vec<f64>,
}

#[derive(Clone, Debug, Default)]
pub struct StepOutcome {
    pub episode: Option<EpisodeStats>,
    pub update: Option<UpdateStats>,
}

/// Independent RNG streams derived from one seed.
pub fn rng_stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

pub struct Trainer<E: Env> {
    pub env: E,
    pub agent: Agent,
    /// Batches, smoothing noise and threads of the agent's updates.
    pub learner: Learner,
    pub replay: Replay,
    pub params: TrainParams,
    noise: Noise,
    /// Exploration noise, random actions and episode seeds.
    rng: ChaCha8Rng,
    pub step: u64,
    pub episode: u64,
    pub ep_return: f64,
    ep_len: u64,
    ep_components: Vec<f64>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    action: Vec<f32>,
    /// The reward as stored: [r], or its terms with `critic_per_term`.
    rew: Vec<f32>,
}

impl<E: Env> Trainer<E> {
    /// Everything random derives from `seed`: network init, batches, noise, episodes.
    pub fn new(mut env: E, agent_params: AgentParams, params: TrainParams, seed: u64) -> Self {
        let (o, a) = (env.obs_dim(), env.act_dim());
        let mut rng = rng_stream(seed, 3);
        let mut obs = vec![0.0; o];
        env.reset(rng.next_u64(), &mut obs);
        let k = if agent_params.critic_per_term { env.reward_terms().len().max(1) } else { 1 };
        let (init, sample) = (rng_stream(seed, 1).next_u64(), rng_stream(seed, 2).next_u64());
        let mut agent = Agent::new(agent_params, o, a, k, init);
        // the first actor_hold_steps steps of updates after learning_starts are critic-only
        agent.hold_actor_for(params.actor_hold_steps.saturating_mul(params.updates_per_step as u64));
        let learner = Learner::new(&agent, sample);
        let noise = Noise::new(params.exploration, params.exploration_sigma as f32, params.ou_theta as f32, a);
        Self {
            replay: Replay::new(params.buffer_size, o, a, k),
            rew: vec![0.0; k],
            ep_components: vec![0.0; env.component_names().len()],
            env,
            agent,
            learner,
            params,
            noise,
            rng,
            step: 0,
            episode: 0,
            ep_return: 0.0,
            ep_len: 0,
            obs,
            next_obs: vec![0.0; o],
            action: vec![0.0; a],
        }
    }

    /// One environment step plus `updates_per_step` updates once learning has started.
    pub fn step(&mut self) -> StepOutcome {
        if self.step < self.params.learning_starts && self.params.warmup == Warmup::Random {
            self.action.iter_mut().for_each(|a| *a = self.rng.random_range(-1.0..=1.0));
        } else {
            self.agent.act(&self.obs, &mut self.action);
            self.noise.apply(&mut self.action, &mut self.rng);
        }
        let s = self.env.step(&self.action, &mut self.next_obs);
        let scale = self.params.reward_scale;
        match self.env.reward_terms() {
            terms if self.rew.len() > 1 => {
                let sum: f64 = terms.iter().sum();
                debug_assert!(!s.reward.is_finite() || (sum - s.reward).abs() < 1e-9 * (1.0 + s.reward.abs()));
                self.rew.iter_mut().zip(terms).for_each(|(r, t)| *r = (t * scale) as f32);
            }
            _ => self.rew[0] = (s.reward * scale) as f32,
        }
        self.replay.push(&self.obs, &self.action, &self.rew, &self.next_obs, s.terminated, s.truncated);
        self.step += 1;
        self.ep_return += s.reward;
        self.ep_len += 1;
        for (acc, c) in self.ep_components.iter_mut().zip(self.env.components()) {
            *acc += c;
        }
        std::mem::swap(&mut self.obs, &mut self.next_obs);
        let mut out = StepOutcome::default();
        if s.terminated || s.truncated {
            out.episode = Some(EpisodeStats {
                episode: self.episode,
                ret: self.ep_return,
                len: self.ep_len,
                components: self.ep_components.iter().map(|c| c / self.ep_len as f64).collect(),
            });
            self.episode += 1;
            self.ep_return = 0.0;
            self.ep_len = 0;
            self.ep_components.iter_mut().for_each(|c| *c = 0.0);
            self.noise.reset();
            self.env.reset(self.rng.next_u64(), &mut self.obs);
        }
        if self.step >= self.params.learning_starts {
            if self.params.lr_end_factor.is_some() {
                self.agent.set_lr_factor(self.params.lr_factor_at(self.step));
            }
            // each update gathers the next one's rows beside it: the replay grows by this
            // step's transition before the first update of the next step
            let u = self.params.updates_per_step;
            for k in 0..u {
                let next_len = if k + 1 < u { self.replay.len } else { self.replay.len_after_push() };
                out.update = Some(self.learner.update(&mut self.agent, &self.replay, Some(next_len)));
            }
        }
        out
    }
}

/// Step, episode, its return, its length and its summed reward components.
type Counters = (u64, u64, f64, u64, Vec<f64>);

/// The trainer saves its parts (`agent`, `learner`, `replay`, the env as `env`) and its own counters,
/// RNG, exploration noise and the episode in progress, so a resumed run continues bit for bit.
impl<E: Env + State> State for Trainer<E> {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        self.agent.save_state(prefix, bag);
        self.learner.save_state(prefix, bag);
        self.replay.save_state(&format!("{prefix}replay"), bag);
        self.env.save_state(&format!("{prefix}env"), bag);
        let counters = (self.step, self.episode, self.ep_return, self.ep_len, &self.ep_components);
        bag.put_json(&format!("{prefix}trainer"), &(counters, &self.obs, &self.rng, &self.noise));
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        self.agent.load_state(prefix, f)?;
        self.learner.load_state(prefix, f)?;
        self.replay.load_state(&format!("{prefix}replay"), f)?;
        self.env.load_state(&format!("{prefix}env"), f)?;
        let (counters, obs, rng, noise): (Counters, Vec<f32>, _, _) = f.json(&format!("{prefix}trainer"))?;
        if obs.len() != self.obs.len() || counters.4.len() != self.ep_components.len() {
            return Err(f.content_err("the saved episode does not fit the config's observation"));
        }
        (self.step, self.episode, self.ep_return, self.ep_len, self.ep_components) = counters;
        (self.obs, self.rng, self.noise) = (obs, rng, noise);
        Ok(())
    }
}

/// Mean undiscounted return of the deterministic policy over `episodes` episodes of `env`.
pub fn evaluate_return<E: Env>(agent: &mut Agent, env: &mut E, episodes: u64, seed: u64) -> f64 {
    let mut obs = vec![0.0; env.obs_dim()];
    let mut action = vec![0.0; env.act_dim()];
    let mut total = 0.0;
    for ep in 0..episodes {
        env.reset(seed.wrapping_add(ep), &mut obs);
        loop {
            agent.act(&obs, &mut action);
            let s = env.step(&action, &mut obs);
            total += s.reward;
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    total / episodes as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::agent::Algo;
    use crate::rl::testenv::point::{EPISODE_STEPS, PointGoal};

    #[test]
    fn lr_schedule_is_linear_between_learning_starts_and_the_end() {
        let p = TrainParams { total_steps: 1100, learning_starts: 100, lr_end_factor: Some(0.1), ..Default::default() };
        assert_eq!(p.lr_factor_at(0), 1.0);
        assert_eq!(p.lr_factor_at(100), 1.0);
        assert!((p.lr_factor_at(600) - 0.55).abs() < 1e-12);
        assert!((p.lr_factor_at(1100) - 0.1).abs() < 1e-12);
    }

    /// TD3 and DDPG each solve the point-goal task within 3,000 steps (200 of them random),
    /// on the median of three seeds: one seed's run moves with the rounding of the CPU's
    /// kernels (AVX-512 or AVX2) as another seed does.
    #[test]
    fn td3_and_ddpg_solve_point_goal() {
        for algo in [Algo::Td3, Algo::Ddpg] {
            let mut runs: Vec<(f64, f64)> = [7, 8, 9]
                .into_iter()
                .map(|seed| {
                    let ap = AgentParams {
                        algo,
                        actor_hidden: vec![64, 64],
                        critic1_hidden: vec![64, 64],
                        critic2_hidden: vec![64, 64],
                        batch_size: 64,
                        ..Default::default()
                    };
                    let lp = TrainParams { learning_starts: 200, buffer_size: 10_000, ..Default::default() };
                    let mut t = Trainer::new(PointGoal::default(), ap, lp, seed);
                    let mut env = PointGoal::default();
                    let before = evaluate_return(&mut t.agent, &mut env, 20, 1000);
                    for _ in 0..3000 {
                        t.step();
                    }
                    assert_eq!(t.step, 3000);
                    assert_eq!(t.episode, 3000 / EPISODE_STEPS as u64);
                    (before, evaluate_return(&mut t.agent, &mut env, 20, 1000))
                })
                .collect();
            runs.sort_by(|a, b| a.1.total_cmp(&b.1));
            let (before, after) = runs[1];
            // mean start distance ≈ 0.75 over 50 steps; a policy moving straight at full speed
            // scores about -9, doing nothing about -38
            assert!(
                after > -14.0 && after > before + 10.0,
                "{algo:?}: median {before} -> {after}, (before, after) {runs:?}"
            );
        }
    }
}
