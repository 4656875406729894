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

use super::net::{Net, write_critic_input};
use super::parallel::Exec;
use super::replay::Batch;
use crate::error::Error;
use crate::limits::{self, Bad, check, count, hidden, non_negative, num, probability};
use crate::nn::{AdamParams, Mlp, OutAct, Workspace};
use crate::tensors::{Loaded, State, TensorBag};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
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
    /// Opt-in: the bound b of the actor's output layer at initialisation, W, b ~ U(-b, b)
    /// (the DDPG paper's 3e-3: a first policy near zero, as a residual policy starts at its
    /// reference). None: PyTorch's default, U(±1/√n_in).
    pub actor_output_init: Option<f64>,
    /// Opt-in (0 = off): α of TD3+BC's actor loss (Fujimoto & Gu 2021) with the zero action
    /// as the behaviour, L_π = -(α / mean|Q|)·mean Q + mean ||π(s)||² (mean|Q| of the batch,
    /// held fixed): for a residual policy zero is its reference's action, so the actor
    /// departs from the reference only as far as Q's gain outweighs the pull.
    pub bc_alpha: f64,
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
            actor_output_init: None,
            bc_alpha: 0.0,
        }
    }
}

impl AgentParams {
    /// The `[agent]` section's own checks.
    pub fn check(&self) -> Result<(), Bad> {
        hidden(&self.actor_hidden, "agent.actor_hidden")?;
        hidden(&self.critic1_hidden, "agent.critic1_hidden")?;
        hidden(&self.critic2_hidden, "agent.critic2_hidden")?;
        self.actor_adam.check("agent.actor_adam")?;
        self.critic_adam.check("agent.critic_adam")?;
        check((0.0..=1.0).contains(&self.gamma), "agent.gamma", format!("must be in [0, 1], got {}", num(self.gamma)))?;
        check(self.tau > 0.0 && self.tau <= 1.0, "agent.tau", format!("must be in (0, 1], got {}", num(self.tau)))?;
        count(self.batch_size, limits::MAX_BATCH, "agent.batch_size")?;
        non_negative(self.policy_noise, "agent.policy_noise")?;
        non_negative(self.noise_clip, "agent.noise_clip")?;
        check(self.policy_delay >= 1, "agent.policy_delay", "must be >= 1")?;
        count(self.n_step, limits::MAX_N_STEP, "agent.n_step")?;
        probability(self.actor_average_tau, "agent.actor_average_tau")?;
        if let Some(b) = self.actor_output_init {
            check(b > 0.0 && b <= 1.0, "agent.actor_output_init", format!("must be in (0, 1], got {}", num(b)))?;
        }
        non_negative(self.bc_alpha, "agent.bc_alpha")?;
        non_negative(self.actor_smooth_temporal, "agent.actor_smooth_temporal")
    }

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

    pub fn smoothing(&self) -> bool {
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

/// The learned state: networks (online, target, Adam) and the update count.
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
    /// Critic updates done.
    updates: u64,
    /// Critic-only updates left before the actor's steps start (its target held too; the
    /// critics' targets still follow): a warm start's fresh critics learn first.
    actor_held_updates: u64,
    scratch: Scratch,
}

/// What `Agent::warm_start` starts from.
pub enum WarmStart {
    /// A deployed policy: the actor only.
    Policy(Mlp),
    /// A training checkpoint's agent.
    Agent(Box<Agent>),
}

/// Buffers of an update besides the networks' own.
struct Scratch {
    y: DMatrix<f32>, // (B, rew_dim)
    /// π(s) for `act`, one row.
    ws_act: Workspace,
    /// π(s') of the online actor (temporal smoothness), B rows (1 when off).
    ws_next: Workspace,
    /// Q_1 on [s | π(s)] for the actor step in two halves of the batch, side by side:
    /// (first row, workspace, ∂L/∂Q). A row's result does not depend on the split.
    q1_halves: Vec<(usize, Workspace, DMatrix<f32>)>,
}

impl Agent {
    /// Networks are initialised from `init_seed`. The critics have `rew_dim` outputs (the
    /// replay's reward width).
    pub fn new(params: AgentParams, obs_dim: usize, act_dim: usize, rew_dim: usize, init_seed: u64) -> Self {
        let mut init = ChaCha8Rng::seed_from_u64(init_seed);
        let b = params.batch_size;
        let mut actor = Net::new(&params.actor_sizes(obs_dim, act_dim), OutAct::Tanh, &params.actor_adam, b, &mut init);
        if let Some(bound) = params.actor_output_init {
            // rescale the drawn U(±1/√n_in) of the last layer: the critics' draws stay the same
            let (l, m) = (actor.online.n_layers() - 1, &mut actor.online);
            let (w_off, n_in) = (m.layer_offsets(l).0, m.sizes[l]);
            let k = (bound * (n_in as f64).sqrt()) as f32;
            m.params[w_off..].iter_mut().for_each(|p| *p *= k);
            actor.target = actor.online.clone();
        }
        let critics = (0..params.n_critics())
            .map(|k| {
                let sizes = params.critic_sizes(k, obs_dim, act_dim, rew_dim);
                Net::new(&sizes, OutAct::Linear, &params.critic_adam, b, &mut init)
            })
            .collect();
        let (sizes, h) = (params.critic_sizes(0, obs_dim, act_dim, rew_dim), b / 2);
        let half = |r0: usize, n: usize| (r0, Workspace::new(&sizes, n), DMatrix::zeros(n, rew_dim));
        let scratch = Scratch {
            y: DMatrix::zeros(b, rew_dim),
            ws_act: actor.online.workspace(1),
            ws_next: actor.online.workspace(if params.actor_smooth_temporal > 0.0 { b } else { 1 }),
            q1_halves: if h == 0 { vec![half(0, b)] } else { vec![half(0, h), half(h, b - h)] },
        };
        Self {
            actor_avg: (params.actor_average_tau > 0.0).then(|| actor.online.clone()),
            actor,
            critics,
            updates: 0,
            actor_held_updates: 0,
            scratch,
            obs_dim,
            act_dim,
            rew_dim,
            params,
        }
    }

    /// The policy to evaluate and deploy: the averaged actor θ̄ if on, else the online actor.
    pub fn policy(&self) -> &Mlp {
        self.actor_avg.as_ref().unwrap_or(&self.actor.online)
    }

    /// Warm start from another agent's networks (`from`: its actor, critics, their targets and
    /// Adam moments) or, with only a policy, from that actor (online, target and average; the
    /// critics keep their fresh initialisation). The update counter restarts, so the delayed
    /// actor steps keep their phase. The shapes must match: the error says which does not.
    pub fn warm_start(&mut self, from: WarmStart) -> Result<(), String> {
        let same = |a: &Mlp, b: &Mlp, what: &str| {
            if a.sizes == b.sizes && a.out_act == b.out_act {
                Ok(())
            } else {
                Err(format!("its {what} is {:?}, this run's {:?}", b.sizes, a.sizes))
            }
        };
        match from {
            WarmStart::Policy(actor) => {
                same(&self.actor.online, &actor, "actor")?;
                self.actor.online = actor.clone();
                self.actor.target = actor.clone();
                if let Some(avg) = &mut self.actor_avg {
                    *avg = actor;
                }
            }
            WarmStart::Agent(other) => {
                same(&self.actor.online, &other.actor.online, "actor")?;
                if other.critics.len() != self.critics.len() {
                    return Err(format!("it has {} critics, this run {}", other.critics.len(), self.critics.len()));
                }
                for (k, (c, o)) in self.critics.iter().zip(&other.critics).enumerate() {
                    same(&c.online, &o.online, &format!("critic {}", k + 1))?;
                }
                let avg = other.actor_avg.clone().unwrap_or_else(|| other.actor.online.clone());
                if let Some(a) = &mut self.actor_avg {
                    *a = avg;
                }
                // weights and Adam moments; this run's learning rates and batch buffers
                let take = |mine: &mut Net, theirs: &Net| {
                    mine.online = theirs.online.clone();
                    mine.target = theirs.target.clone();
                    (mine.adam.m, mine.adam.v, mine.adam.t) =
                        (theirs.adam.m.clone(), theirs.adam.v.clone(), theirs.adam.t);
                };
                take(&mut self.actor, &other.actor);
                self.critics.iter_mut().zip(&other.critics).for_each(|(c, o)| take(c, o));
            }
        }
        Ok(())
    }

    /// The deterministic (online) policy π(s) for one observation.
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        action.copy_from_slice(self.actor.online.forward_row(&mut self.scratch.ws_act, obs));
    }

    /// Scale both learning rates to `factor` × their configured values.
    pub fn set_lr_factor(&mut self, factor: f64) {
        self.actor.adam.p.lr = self.params.actor_adam.lr * factor;
        for c in &mut self.critics {
            c.adam.p.lr = self.params.critic_adam.lr * factor;
        }
    }

    /// One gradient update on batch `b` (module docs: the maths), with the smoothing noise
    /// ε ~ N(0, 1) (B, act_dim) drawn by the caller; `x` runs the tasks marked ‖.
    pub fn update(&mut self, b: &Batch, eps: &DMatrix<f32>, x: Exec) -> UpdateStats {
        let p = &self.params;
        let (actor, critics, buf) = (&mut self.actor, &mut self.critics[..], &mut self.scratch);
        self.updates += 1;
        let actor_due = self.updates.is_multiple_of(p.delay());
        let actor_steps = actor_due && self.actor_held_updates == 0;
        self.actor_held_updates = self.actor_held_updates.saturating_sub(1);

        // a' = clip(π'(s') + clip(σ̃ε, -c, c), -1, 1)
        actor.ws_target.input_mut().copy_from(&b.next_obs);
        actor.target.forward(&mut actor.ws_target);
        let a_next = actor.ws_target.acts.last_mut().expect("layers"); // (B, act_dim)
        if p.smoothing() {
            let (sigma, clip) = (p.policy_noise as f32, p.noise_clip as f32);
            a_next.zip_apply(eps, |a, e| *a = (*a + (sigma * e).clamp(-clip, clip)).clamp(-1.0, 1.0));
        }
        // Q_k(s, a) and Q'_k(s', a') of each critic ‖
        x.each(critics, |c| {
            c.forward_on(&b.obs, &b.act);
            c.target_on(&b.next_obs, a_next);
        });
        // y = R + γ^m (1 - terminated) min_k Q'_k(s', a')
        td_targets(&mut buf.y, b, critics);
        // each critic's step on L_Q = mean (Q_k(s, a) - y)² ‖ π(s) (and π(s')) if the actor is due
        let (loss, ()) = x.join(
            || x.sum(critics, |c| c.regress_to(&buf.y, x.par())),
            || {
                if actor_steps {
                    actor.ws.input_mut().copy_from(&b.obs);
                    actor.online.forward(&mut actor.ws);
                    if p.actor_smooth_temporal > 0.0 {
                        buf.ws_next.input_mut().copy_from(&b.next_obs);
                        actor.online.forward(&mut buf.ws_next);
                    }
                }
            },
        );
        let critic_loss = loss / critics.len() as f64;
        if !actor_due {
            return UpdateStats { critic_loss, actor_loss: None };
        }
        let tau = p.tau as f32;
        if !actor_steps {
            x.each(critics, |c| c.polyak(tau));
            return UpdateStats { critic_loss, actor_loss: None };
        }
        // L_π = -mean Q_1(s, π(s)) + λ_T mean ||π(s) - π(s')||², through the updated Q_1
        let terms = ActorTerms { lambda_t: p.actor_smooth_temporal as f32, bc_alpha: p.bc_alpha as f32 };
        let actor_loss = actor_step(actor, &critics[0].online, &b.obs, buf, terms, x);
        // θ' ← θ' + τ(θ - θ') for every target, θ̄ ← θ̄ + τ̄(θ - θ̄): the actor's ‖ the critics'
        let avg = &mut self.actor_avg;
        x.join(
            || {
                if let Some(avg) = avg {
                    avg.polyak_from(&actor.online, p.actor_average_tau as f32);
                }
                actor.polyak(tau);
            },
            || x.each(critics, |c| c.polyak(tau)),
        );
        UpdateStats { critic_loss, actor_loss: Some(actor_loss) }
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
        // actor step: π forward, Q_1 forward, Q_1 ∂X only (of the action at its input), π
        // backward without ∂input
        let to_action = (self.act_dim * c0.sizes[1]) as f64 * b;
        let delayed = macs(actor) + 2.0 * macs(c0) - first(c0) + to_action + 2.0 * macs(actor) - first(actor);
        2.0 * (every + delayed / self.params.delay() as f64)
    }

    /// Hold the actor over the next `updates` updates (`TrainParams::actor_hold_steps`).
    pub fn hold_actor_for(&mut self, updates: u64) {
        self.actor_held_updates = updates;
    }

    /// Whether the next update leaves the actor as it is.
    pub fn actor_held(&self) -> bool {
        self.actor_held_updates > 0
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
        self.scratch.y.as_slice()
    }
}

/// y = R + γ^m(1 - term)·min_k Q'_k(s', a') (B, rew_dim), with R and γ^m of the n-step
/// sample. Clipped double-Q on the total: per row, the twin of lower Σ_j Q'_j gives all of
/// that row's terms (with one output, min_k Q'_k).
fn td_targets(y: &mut DMatrix<f32>, b: &Batch, critics: &[Net]) {
    for i in 0..y.nrows() {
        let total = |c: &&Net| c.ws_target.output().row(i).sum();
        let q = critics.iter().min_by(|x, z| total(x).total_cmp(&total(z))).expect("a critic");
        let q = q.ws_target.output();
        for j in 0..y.ncols() {
            y[(i, j)] = b.rew[(i, j)] + b.discount[i] * q[(i, j)];
        }
    }
}

/// The actor loss's terms beside -mean Q: CAPS's λ_T and TD3+BC's α (`AgentParams`).
#[derive(Clone, Copy)]
struct ActorTerms {
    lambda_t: f32,
    bc_alpha: f32,
}

/// The deterministic policy gradient ∂L_π/∂θ = -mean ∂Q_1/∂a · ∂π/∂θ (with TD3+BC's α, the Q
/// part scaled by α/mean|Q| plus 2π(s)/B; plus the CAPS term 2λ_T(π(s) - π(s'))/B, π(s') held
/// fixed), with π(s) in the actor's workspace, and the actor's Adam step. Q_1 and ∂Q_1/∂a run
/// on the batch's halves ‖. Returns -mean Q.
fn actor_step(actor: &mut Net, q1: &Mlp, obs: &DMatrix<f32>, buf: &mut Scratch, t: ActorTerms, x: Exec) -> f64 {
    let (b, o) = (obs.nrows(), obs.ncols());
    let pi = actor.ws.output();
    x.each(&mut buf.q1_halves, |(r0, ws, d)| {
        write_critic_input(ws, obs, pi, *r0); // (h, o + act_dim)
        q1.forward(ws);
        d.fill(-1.0 / b as f32); // ∂/∂Q_j of -mean Σ_j Q_j
        q1.backward(ws, d, None, Some(o..o + pi.ncols()), x.par()); // ∂/∂a only
    });
    // L_π = -mean Σ_j Q_j, summed in the full batch's order
    let mut sum = 0.0f64;
    for j in 0..q1.sizes.last().copied().unwrap_or(0) {
        for (_, ws, _) in &buf.q1_halves {
            ws.output().column(j).iter().for_each(|&q| sum += q as f64);
        }
    }
    // ∂L/∂π(s) (B, act_dim): each half's input gradient, of the action's columns only
    for (r0, ws, _) in &buf.q1_halves {
        let (h, g) = (ws.batch, ws.input_grad().as_slice());
        for (j, col) in actor.d_out.as_mut_slice().chunks_exact_mut(b).enumerate() {
            col[*r0..][..h].copy_from_slice(&g[j * h..][..h]);
        }
    }
    if t.bc_alpha > 0.0 {
        // mean over the batch of |Σ_j Q_j(s, π(s))|
        let mut abs_q = 0.0f64;
        for (_, ws, _) in &buf.q1_halves {
            ws.output().row_iter().for_each(|r| abs_q += (r.sum() as f64).abs());
        }
        let lambda = t.bc_alpha / (abs_q / b as f64).max(1e-6) as f32;
        for (d, &a) in actor.d_out.iter_mut().zip(actor.ws.output().iter()) {
            *d = lambda * *d + 2.0 * a / b as f32;
        }
    }
    if t.lambda_t > 0.0 {
        let (now, next) = (actor.ws.output().iter(), buf.ws_next.output().iter());
        for ((d, &a), &a_next) in actor.d_out.iter_mut().zip(now).zip(next) {
            *d += 2.0 * t.lambda_t * (a - a_next) / b as f32;
        }
    }
    actor.online.backward(&mut actor.ws, &actor.d_out, Some(&mut actor.grads), None, x.par());
    actor.step();
    -sum / b as f64
}

/// The agent saves its networks (`actor`, `critic0`, `critic1`, `actor_avg`), its update
/// count and the updates its actor is still held (`agent`); it must have been built from
/// the same config.
impl State for Agent {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        self.actor.save_state(&format!("{prefix}actor"), bag);
        for (k, c) in self.critics.iter().enumerate() {
            c.save_state(&format!("{prefix}critic{k}"), bag);
        }
        if let Some(avg) = &self.actor_avg {
            avg.save_state(&format!("{prefix}actor_avg"), bag);
        }
        bag.put_json(&format!("{prefix}agent"), &(self.updates, self.actor_held_updates));
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        self.actor.load_state(&format!("{prefix}actor"), f)?;
        for (k, c) in self.critics.iter_mut().enumerate() {
            c.load_state(&format!("{prefix}critic{k}"), f)?;
        }
        if let Some(avg) = &mut self.actor_avg {
            avg.load_state(&format!("{prefix}actor_avg"), f)?;
        }
        (self.updates, self.actor_held_updates) = f.json(&format!("{prefix}agent"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
