//! Deterministic actor-critic: TD3 (Fujimoto et al. 2018) and DDPG (Lillicrap et al. 2015)
//! as two settings of one algorithm.
//!
//! ```text
//! a' = clip(π'(s') + clip(σ̃·N(0,1), -c, c), -1, 1)        target policy smoothing (TD3)
//! y  = r + γ·(1 - terminated)·min_k Q'_k(s', a')           clipped double-Q (TD3: k = 1, 2)
//! L_Q = mean (Q_k(s, a) - y)²                              each critic
//! L_π = -mean Q_1(s, π(s))       every `policy_delay` updates, then Polyak on all targets
//! ```
//! DDPG is the same with one critic, no smoothing and a delay of 1. With `n_step` = n the
//! target bootstraps n steps on: r → Σ_{k<n} γ^k r_{t+k}, γ → γ^n, s' → s_{t+n} (replay.rs).
//!
//! With a decomposed reward r = Σ_j r_j (`critic_per_term`) each critic has one output per
//! term, Q = Σ_j Q_j, and each Q_j learns its own term (a hybrid reward architecture,
//! van Seijen et al. 2017): y_j = r_j + γ(1 - terminated)·Q'_{k*, j}(s', a') with k* the twin
//! of lower total Q' in that row; L_Q sums the terms' squared errors; L_π = -mean Σ_j Q_1j.

use super::ahead::Ahead;
use super::net::Net;
use super::parallel::{each_critic, in_order, join, on_halves};
use super::replay::{Batch, Replay};
use crate::error::Error;
use crate::nn::{AdamParams, Mlp, OutAct, Workspace};
use crate::tensors::{Loaded, State, TensorBag};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    Td3,
    Ddpg,
}

/// Learning settings of the `[agent]` config section. Network defaults: the paper's Table I
/// (actor 17-180-180-180-4; critic 1 hidden 180-180-180; critic 2 hidden 64-180-180).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentParams {
    pub algo: Algo,
    pub actor_hidden: Vec<usize>,
    pub critic1_hidden: Vec<usize>,
    /// Second critic (TD3 only).
    pub critic2_hidden: Vec<usize>,
    pub actor_adam: AdamParams,
    pub critic_adam: AdamParams,
    /// Discount γ.
    pub gamma: f64,
    /// Polyak factor τ of the target networks.
    pub tau: f64,
    pub batch_size: usize,
    /// TD3: std of the target smoothing noise σ̃ (normalised actions).
    pub policy_noise: f64,
    /// TD3: the smoothing noise is clipped to ±noise_clip.
    pub noise_clip: f64,
    /// TD3: actor and targets are updated every `policy_delay` critic updates.
    pub policy_delay: u64,
    /// Opt-in (0 = off): λ_T of the temporal smoothness term of CAPS (Mysore et al. 2021),
    /// λ_T·mean ||π(s) - π(s')||² over the batch's transitions, added to L_π with π(s') held
    /// fixed. Successive commands that flip sign (bang-bang chatter) cost up to 4λ_T per joint.
    pub actor_smooth_temporal: f64,
    /// Opt-in: critics with one output per reward term (an environment's `reward_terms`; the
    /// excavator's independent reward has 4, as Table I's critics have), each learning its
    /// own term; the actor maximises their sum. Off: one output, the summed reward.
    pub critic_per_term: bool,
    /// n of n-step returns (1 = the one-step TD target of TD3/DDPG):
    /// y = Σ_{k<n} γ^k r_{t+k} + γ^n Q'(s_{t+n}, a'), summed over the stored (exploratory)
    /// actions, cut at episode ends. With a dead time of several control steps, an action's
    /// reward arrives n > 1 steps later.
    pub n_step: usize,
    /// Opt-in (0 = off): the policy evaluated and saved is an exponential average of the
    /// actor's weights, θ̄ ← θ̄ + τ̄(θ - θ̄) after every actor update (Polyak-Ruppert
    /// averaging of the iterates); exploration still uses the online actor. 1e-4 averages
    /// over about 10,000 actor updates.
    pub actor_average_tau: f64,
}

impl Default for AgentParams {
    fn default() -> Self {
        Self {
            algo: Algo::Td3,
            actor_hidden: vec![180, 180, 180],
            critic1_hidden: vec![180, 180, 180],
            critic2_hidden: vec![64, 180, 180],
            actor_adam: AdamParams::default(),
            critic_adam: AdamParams::default(),
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            policy_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
            actor_smooth_temporal: 0.0,
            critic_per_term: false,
            n_step: 1,
            actor_average_tau: 0.0,
        }
    }
}

impl AgentParams {
    pub fn n_critics(&self) -> usize {
        match self.algo {
            Algo::Td3 => 2,
            Algo::Ddpg => 1,
        }
    }

    fn delay(&self) -> u64 {
        match self.algo {
            Algo::Td3 => self.policy_delay,
            Algo::Ddpg => 1,
        }
    }

    fn smoothing(&self) -> bool {
        self.algo == Algo::Td3
    }

    pub fn actor_sizes(&self, obs_dim: usize, act_dim: usize) -> Vec<usize> {
        [&[obs_dim][..], &self.actor_hidden, &[act_dim]].concat()
    }

    /// Critic `k` maps [s | a] to `rew_dim` values (1, or one per reward term).
    pub fn critic_sizes(&self, k: usize, obs_dim: usize, act_dim: usize, rew_dim: usize) -> Vec<usize> {
        let hidden = if k == 0 { &self.critic1_hidden } else { &self.critic2_hidden };
        [&[obs_dim + act_dim][..], hidden, &[rew_dim]].concat()
    }
}

/// Losses of one update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Mean over critics of mean over the batch of Σ_terms (Q - y)².
    pub critic_loss: f64,
    /// -mean Q_1(s, π(s)) when the actor was updated.
    pub actor_loss: Option<f64>,
}

pub struct Agent {
    pub params: AgentParams,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Critic outputs: 1, or the number of reward terms.
    pub rew_dim: usize,
    pub actor: Net,
    /// The averaged actor θ̄ (`actor_average_tau` > 0).
    actor_avg: Option<Mlp>,
    pub critics: Vec<Net>,
    /// Drives batch sampling and target smoothing noise.
    rng: ChaCha8Rng,
    /// Critic updates done.
    updates: u64,
    batch: Batch,
    /// The next update's batch, drawn and gathered beside an update (`update_ahead`); taken
    /// out during the update only.
    ahead: Option<Ahead>,
    /// Whether the update's own tasks (‖) go side by side on a pool of two threads: only for
    /// nets large enough to pay for the wake-ups (`SPLIT_MIN_FLOP`).
    split: bool,
    ws_act: Workspace,
    /// The online actor on the batch's next observations (temporal smoothness).
    ws_next: Workspace,
    y: DMatrix<f32>, // (B, rew_dim)
    /// Q_1 on (s, π(s)) for the actor step, in two halves of the batch rows side by side:
    /// (first row, workspace, ∂L/∂Q). Row results do not depend on the split.
    q_halves: Vec<(usize, Workspace, DMatrix<f32>)>,
}

/// FLOP per update from which the update's tasks go side by side on two threads: 2 x 64
/// nets at batch 128 (23 MFLOP) run as fast on one thread, Table I's (400 MFLOP) 1.3-1.5x
/// faster on two (docs/performance.md).
const SPLIT_MIN_FLOP: f64 = 1e8;

/// One half of a critic for a forward pass: the network (online or target) and its workspace.
type Pass<'a> = Option<(&'a Mlp, &'a mut Workspace)>;

/// The forward pass of one half of a critic on rows of [s | a].
fn critic_forward(pass: &mut Pass, s: &DMatrix<f32>, a: &DMatrix<f32>) -> f64 {
    if let Some((net, ws)) = pass {
        write_critic_input(ws, s, a, 0);
        net.forward(ws);
    }
    0.0
}

/// a' = clip(π'(s') + clip(σ̃·N(0,1), -c, c), -1, 1) into the target actor's workspace
/// output (B × act_dim); TD3's smoothing, none for DDPG.
fn target_actions(actor: &mut Net, next_obs: &DMatrix<f32>, rng: &mut ChaCha8Rng, p: &AgentParams) {
    actor.ws_target.input_mut().copy_from(next_obs);
    actor.target.forward(&mut actor.ws_target);
    if p.smoothing() {
        let (sigma, clip) = (p.policy_noise as f32, p.noise_clip as f32);
        for a in actor.ws_target.acts.last_mut().expect("layers").iter_mut() {
            let n: f32 = rng.sample(StandardNormal);
            *a = (*a + (sigma * n).clamp(-clip, clip)).clamp(-1.0, 1.0);
        }
    }
}

/// L_Q = mean_batch Σ_terms (Q - y)² of one critic, its gradient and Adam step; returns L_Q.
fn critic_step(c: &mut Net, y: &DMatrix<f32>) -> f64 {
    let b = y.nrows() as f32;
    let mut loss = 0.0f64;
    for ((d, &q), &y) in c.d_out.iter_mut().zip(c.ws.output().iter()).zip(y.iter()) {
        let e = q - y;
        loss += (e * e) as f64;
        *d = 2.0 * e / b; // ∂L_Q/∂q
    }
    c.online.backward(&mut c.ws, &c.d_out, Some(&mut c.grads), false);
    c.step();
    loss / b as f64
}

/// Copy rows r0..r0 + h of [s | a] into a critic input (h × (o + a), h = `ws.batch`): in
/// column-major layout each input column is a run of a column of s or of a.
fn write_critic_input(ws: &mut Workspace, s: &DMatrix<f32>, a: &DMatrix<f32>, r0: usize) {
    let (h, b, o) = (ws.batch, s.nrows(), s.ncols());
    for (j, col) in ws.input_mut().as_mut_slice().chunks_exact_mut(h).enumerate() {
        let (src, c) = if j < o { (s, j) } else { (a, j - o) };
        col.copy_from_slice(&src.as_slice()[c * b + r0..][..h]);
    }
}

impl Agent {
    /// Networks are initialised from `init_seed`; sampling and noise use `rng_seed`. The
    /// critics have `rew_dim` outputs (the replay's reward width).
    pub fn new(
        params: AgentParams,
        obs_dim: usize,
        act_dim: usize,
        rew_dim: usize,
        init_seed: u64,
        rng_seed: u64,
    ) -> Self {
        let mut init = ChaCha8Rng::seed_from_u64(init_seed);
        let b = params.batch_size;
        let actor = Net::new(&params.actor_sizes(obs_dim, act_dim), OutAct::Tanh, &params.actor_adam, b, &mut init);
        let critics = (0..params.n_critics())
            .map(|k| {
                let sizes = params.critic_sizes(k, obs_dim, act_dim, rew_dim);
                Net::new(&sizes, OutAct::Linear, &params.critic_adam, b, &mut init)
            })
            .collect();
        let mut agent = Self {
            actor_avg: (params.actor_average_tau > 0.0).then(|| actor.online.clone()),
            ws_act: actor.online.workspace(1),
            ws_next: actor.online.workspace(if params.actor_smooth_temporal > 0.0 { b } else { 1 }),
            actor,
            critics,
            rng: ChaCha8Rng::seed_from_u64(rng_seed),
            updates: 0,
            q_halves: {
                let (sizes, h) = (params.critic_sizes(0, obs_dim, act_dim, rew_dim), b / 2);
                let half = |r0: usize, n: usize| (r0, Workspace::new(&sizes, n), DMatrix::zeros(n, rew_dim));
                if h == 0 { vec![half(0, b)] } else { vec![half(0, h), half(h, b - h)] }
            },
            batch: Batch::new(b, obs_dim, act_dim, rew_dim),
            ahead: Some(Ahead::new(Batch::new(b, obs_dim, act_dim, rew_dim))),
            split: true,
            y: DMatrix::zeros(b, rew_dim),
            obs_dim,
            act_dim,
            rew_dim,
            params,
        };
        agent.split = agent.flops_per_update() >= SPLIT_MIN_FLOP;
        agent
    }

    /// The policy to evaluate and deploy: the averaged actor θ̄ if on, else the online actor.
    pub fn policy(&self) -> &Mlp {
        self.actor_avg.as_ref().unwrap_or(&self.actor.online)
    }

    /// The deterministic (online) policy π(s) for one observation.
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        self.ws_act.input_mut().copy_from_slice(obs);
        self.actor.online.forward(&mut self.ws_act);
        action.copy_from_slice(self.ws_act.output().as_slice());
    }

    /// Scale both learning rates to `factor` × their configured values.
    pub fn set_lr_factor(&mut self, factor: f64) {
        self.actor.adam.p.lr = self.params.actor_adam.lr * factor;
        for c in &mut self.critics {
            c.adam.p.lr = self.params.critic_adam.lr * factor;
        }
    }

    /// One gradient update from a batch sampled out of `replay` (module docs: the maths).
    /// Tasks marked ‖ touch only their own buffers and run side by side in a pool of two
    /// threads, one after the other in a pool of one: the numbers are the same.
    pub fn update(&mut self, replay: &Replay) -> UpdateStats {
        self.update_ahead(replay, None)
    }

    /// `update`, and with `next_len` (the replay's length at the next update) the next
    /// update's rows drawn right after this one's smoothing noise, as `update` would draw
    /// them, and gathered ‖ this update's critic and actor steps: a large replay's cache
    /// misses then cost no update time. The next update first gathers again the rows that
    /// read slots written in between, so the batches are those of `update`, bit for bit.
    pub fn update_ahead(&mut self, replay: &Replay, next_len: Option<usize>) -> UpdateStats {
        let (n, gamma, serial) = (self.params.n_step, self.params.gamma as f32, !self.split);
        let mut ahead = self.ahead.take().expect("the batch ahead, outside an update");
        ahead.fill(replay, &mut self.rng, &mut self.batch, n, gamma);
        self.updates += 1;
        let actor_due = self.updates.is_multiple_of(self.params.delay());
        in_order(serial, || self.forward_critics());
        let stats = match next_len {
            None => in_order(serial, || self.learn(actor_due)),
            Some(len) => {
                ahead.draw(&mut self.rng, len);
                let stats = ahead.beside(replay, (n, gamma), serial, || in_order(serial, || self.learn(actor_due)));
                ahead.swap_in(&mut self.batch);
                stats
            }
        };
        self.ahead = Some(ahead);
        stats
    }

    /// The replay length the batch drawn ahead expects (`update_ahead`), if any.
    pub fn ahead_len(&self) -> Option<usize> {
        self.ahead.as_ref().and_then(Ahead::pending_len)
    }

    /// The update after the critics' forward passes: targets, critic steps, and when due
    /// the actor step and the Polyak averages.
    fn learn(&mut self, actor_due: bool) -> UpdateStats {
        self.compute_targets();
        let critic_loss = self.critic_steps(actor_due);
        let actor_loss = actor_due.then(|| {
            let loss = self.actor_step();
            self.soft_updates();
            loss
        });
        UpdateStats { critic_loss, actor_loss }
    }

    /// Q_k(s, a) of each critic ‖ a' (`target_actions`), then Q'_k(s', a') of each target
    /// critic (the target critics start as soon as a' is there, beside the online ones).
    fn forward_critics(&mut self) {
        let (p, batch) = (&self.params, &self.batch);
        let (actor, rng) = (&mut self.actor, &mut self.rng);
        // each critic's online half (net, workspace) and target half, for tasks side by side
        let (mut online, mut target): ([Pass; 2], [Pass; 2]) = Default::default();
        let n = self.critics.len();
        for (k, c) in self.critics.iter_mut().enumerate() {
            online[k] = Some((&c.online, &mut c.ws));
            target[k] = Some((&c.target, &mut c.ws_target));
        }
        join(
            || {
                target_actions(actor, &batch.next_obs, rng, p);
                let a_next = actor.ws_target.output();
                each_critic(&mut target[..n], |c| critic_forward(c, &batch.next_obs, a_next));
            },
            || each_critic(&mut online[..n], |c| critic_forward(c, &batch.obs, &batch.act)),
        );
    }

    /// y = R + γ^m(1 - term)·min_k Q'_k(s', a') into `self.y` (B × rew_dim), with R and γ^m
    /// of the n-step sample (m = 1 with `n_step = 1`).
    fn compute_targets(&mut self) {
        // TD3's clipped double-Q on the total: per row, the twin of lower Σ_j Q'_j (with one
        // output, min_k Q'_k); all of that row's terms come from it
        let (batch, y) = (&self.batch, &mut self.y);
        for i in 0..self.params.batch_size {
            let total = |c: &&Net| c.ws_target.output().row(i).sum();
            let q = self.critics.iter().min_by(|x, z| total(x).total_cmp(&total(z))).expect("a critic");
            let q = q.ws_target.output();
            for j in 0..self.rew_dim {
                y[(i, j)] = batch.rew[(i, j)] + batch.discount[i] * q[(i, j)];
            }
        }
    }

    /// Each critic's step on L_Q ‖ π(s) (and π(s') for the smoothness term) when the actor
    /// is due. Returns L_Q averaged over the critics.
    fn critic_steps(&mut self, actor_due: bool) -> f64 {
        let (batch, y) = (&self.batch, &self.y);
        let (actor, ws_next) = (&mut self.actor, &mut self.ws_next);
        let with_next = self.params.actor_smooth_temporal > 0.0;
        let (loss, ()) = join(
            || each_critic(&mut self.critics, |c| critic_step(c, y)),
            || {
                if actor_due {
                    actor.ws.input_mut().copy_from(&batch.obs);
                    actor.online.forward(&mut actor.ws);
                    if with_next {
                        ws_next.input_mut().copy_from(&batch.next_obs);
                        actor.online.forward(ws_next);
                    }
                }
            },
        );
        loss / self.critics.len() as f64
    }

    /// The deterministic policy gradient ∂L_π/∂θ = -mean ∂Q_1/∂a · ∂π/∂θ (plus the CAPS
    /// term), with π(s) already in the actor's workspace, and the actor's Adam step.
    /// Q_1 and ∂Q_1/∂a run on the two halves of the batch side by side. Returns L_π.
    fn actor_step(&mut self) -> f64 {
        let (b, o) = (self.params.batch_size, self.obs_dim);
        let actor = &mut self.actor;
        let (q1, obs, pi) = (&self.critics[0].online, &self.batch.obs, actor.ws.output());
        on_halves(&mut self.q_halves, |(r0, ws, d)| {
            write_critic_input(ws, obs, pi, *r0); // (h, o + act_dim)
            q1.forward(ws);
            d.fill(-1.0 / b as f32); // ∂/∂Q_j of -mean Σ_j Q_j
            q1.backward(ws, d, None, true);
        });
        // L_π = -mean Σ_j Q_j, summed in the full batch's order; ∂L/∂a: the last act_dim
        // columns of each half's input gradient
        let mut sum = 0.0f64;
        for j in 0..self.rew_dim {
            for (_, ws, _) in &self.q_halves {
                ws.output().column(j).iter().for_each(|&q| sum += q as f64);
            }
        }
        let loss = -sum / b as f64;
        let d_pi = &mut actor.d_out; // (B, act_dim)
        for (r0, ws, _) in &self.q_halves {
            let (h, g) = (ws.batch, ws.input_grad().as_slice());
            for (j, col) in d_pi.as_mut_slice().chunks_exact_mut(b).enumerate() {
                col[*r0..][..h].copy_from_slice(&g[(o + j) * h..][..h]);
            }
        }
        let lambda_t = self.params.actor_smooth_temporal as f32;
        if lambda_t > 0.0 {
            // ∂(λ_T ||π(s) - π(s')||²/B)/∂π(s) = 2λ_T(π(s) - π(s'))/B, π(s') a constant
            let (now, next) = (actor.ws.output().iter(), self.ws_next.output().iter());
            for ((d, &a), &a_next) in d_pi.iter_mut().zip(now).zip(next) {
                *d += 2.0 * lambda_t * (a - a_next) / b as f32;
            }
        }
        actor.online.backward(&mut actor.ws, &actor.d_out, Some(&mut actor.grads), false);
        actor.step();
        loss
    }

    /// Polyak averaging θ' ← θ' + τ(θ - θ') of every target net (and θ̄ of the averaged
    /// actor by τ̄): the actor's ‖ the critics'.
    fn soft_updates(&mut self) {
        let (tau, tau_avg) = (self.params.tau as f32, self.params.actor_average_tau as f32);
        let (actor, avg) = (&mut self.actor, &mut self.actor_avg);
        join(
            || {
                if let Some(avg) = avg {
                    avg.polyak_from(&actor.online, tau_avg);
                }
                actor.target.polyak_from(&actor.online, tau);
            },
            || {
                each_critic(&mut self.critics, |c| {
                    c.target.polyak_from(&c.online, tau);
                    0.0
                })
            },
        );
    }

    /// Floating-point operations of the weight products of one update, as executed (averaged
    /// over the policy delay): 2·B·n_in·n_out per layer forward; backward the same for ∂W of
    /// every layer and for ∂X of every layer whose input gradient is needed.
    pub fn flops_per_update(&self) -> f64 {
        let b = self.params.batch_size as f64;
        let macs = |net: &Mlp| net.sizes.windows(2).map(|w| (w[0] * w[1]) as f64).sum::<f64>() * b;
        let first = |net: &Mlp| (net.sizes[0] * net.sizes[1]) as f64 * b;
        let (actor, c0) = (&self.actor.online, &self.critics[0].online);
        let critics = |f: &dyn Fn(&Mlp) -> f64| self.critics.iter().map(|c| f(&c.online)).sum::<f64>();
        // targets π'(s'), Q'_k; critics forward, ∂W everywhere, ∂X except the input layer
        let every = macs(actor) + critics(&macs) + critics(&|n| 3.0 * macs(n) - first(n));
        // actor step: π forward, Q_1 forward, Q_1 ∂X only, π backward without ∂input
        let delayed = macs(actor) + 2.0 * macs(c0) + 2.0 * macs(actor) - first(actor);
        2.0 * (every + delayed / self.params.delay() as f64)
    }

    /// The actor, then the critics.
    fn nets(&self) -> impl Iterator<Item = &Net> {
        std::iter::once(&self.actor).chain(&self.critics)
    }

    /// Every weight of every network is finite.
    pub fn is_finite(&self) -> bool {
        self.nets().all(|n| n.online.is_finite() && n.target.is_finite()) && self.policy().is_finite()
    }

    /// The targets y of the last update (for tests).
    pub fn last_targets(&self) -> &[f32] {
        self.y.as_slice()
    }
}

/// The agent saves its networks (`actor`, `critic0`, `critic1`, `actor_avg`), its sampling
/// RNG and its update count; it must have been built from the same config.
impl State for Agent {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        self.actor.save_state(&format!("{prefix}actor"), bag);
        for (k, c) in self.critics.iter().enumerate() {
            c.save_state(&format!("{prefix}critic{k}"), bag);
        }
        if let Some(avg) = &self.actor_avg {
            avg.save_state(&format!("{prefix}actor_avg"), bag);
        }
        bag.put_json(&format!("{prefix}agent"), &(&self.rng, self.updates));
        if let Some(saved) = self.ahead.as_ref().and_then(|a| a.saved(&self.batch)) {
            bag.put_json(&format!("{prefix}agent_ahead"), &saved);
        }
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        self.actor.load_state(&format!("{prefix}actor"), f)?;
        for (k, c) in self.critics.iter_mut().enumerate() {
            c.load_state(&format!("{prefix}critic{k}"), f)?;
        }
        if let Some(avg) = &mut self.actor_avg {
            avg.load_state(&format!("{prefix}actor_avg"), f)?;
        }
        (self.rng, self.updates) = f.json(&format!("{prefix}agent"))?;
        let saved = f.json_opt(&format!("{prefix}agent_ahead"))?;
        let ahead = self.ahead.as_mut().expect("the batch ahead, outside an update");
        ahead.restore(saved, &mut self.batch).map_err(|e| f.content_err(e))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
