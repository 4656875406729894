//! Point chasing (the paper's environment): the bucket tip chases a target point P̂. Training
//! targets come from `targets`; evaluation drives the target along a path (`step_driven`).
//! Each step computes the reward's term errors once, for the reward and the observation.

use super::obs::{FeatureId, IkMemo, View};
use super::reference::{self, Plan, Reference};
use super::reward::{self, RewardParams, RewardTerms};
use super::targets::Target;
use super::terms::TermErrors;
use crate::rl::env::{Env, Step};
use crate::sim::actuator::Valve;
use crate::sim::kinematics::joint_delta;
use crate::sim::{Excavator, Machine, N_JOINTS, RandomizeParams, Reading, Sensors};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

mod params;
mod state;
pub use params::{EnvParams, ResidualModel, Speeds};

/// Names of the logged reward components (columns of progress.csv).
pub const COMPONENTS: [&str; 5] = ["r_swg", "r_bmarm", "r_bkt", "r_act", "d_tip_m"];

/// The target generator running ahead and the (position, velocity) states between it and
/// the target, oldest first.
type Ahead = (Target, VecDeque<(Vector3<f64>, Vector3<f64>)>);

/// The reference a residual policy corrects (`env.residual`).
#[derive(Clone)]
struct Residual {
    reference: Reference,
    /// The machine it is designed on now: the assumed one, or a training episode's draw with
    /// `ResidualModel::Episode` (with the assumed one's sensors).
    model: Machine,
    /// The path points it reads for the next step.
    plan: Plan,
    /// a_ref, actor units, for the next step.
    action: [f64; N_JOINTS],
}

/// What an episode moves besides the machine and its sensors (saved as it is).
#[derive(Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Episode {
    target: Target,
    /// With the `target_preview` feature: the generator, run `obs.preview_s` ahead of the
    /// target, and the states between (the target's next ones, oldest first); the target
    /// takes them one per step. Empty without the feature.
    ahead: Option<Ahead>,
    /// P̂(t + preview_s): the generator's position in training, the path's in evaluation.
    preview: Vector3<f64>,
    rng: ChaCha8Rng,
    steps: usize,
    /// The current action U, actor units.
    action: [f64; N_JOINTS],
    /// The actions before U, newest first (`obs.past_commands` of them).
    past: Vec<[f64; N_JOINTS]>,
    /// The joint angles read one control period ago (`Speeds::Readings`).
    read_before: [f64; N_JOINTS],
}

/// The point-chasing environment on one machine.
#[derive(Clone)]
pub struct ExcavatorEnv {
    pub params: EnvParams,
    pub reward: RewardParams,
    machine: Excavator,
    /// What the observation reads of the machine (`nominal.sensor`).
    sensors: Sensors,
    /// The configured machine; training episodes may draw variants of it (`randomize`).
    nominal: Machine,
    randomize: RandomizeParams,
    /// The machine the controller side assumes (`assume`; the configured one unless told,
    /// never a randomised episode's variant): the geometry of the IK view, the valve curve the
    /// action map inverts, and all of it for the residual's reference.
    assumed: Machine,
    /// The target, the commands and the episode's RNG.
    ep: Episode,
    /// The term errors of the true pose (the reward's) and of the read one (the observation's).
    errors: TermErrors,
    seen_errors: TermErrors,
    terms: RewardTerms,
    residual: Option<Residual>,
    comps: [f64; 5],
    /// `terms` split for a per-term critic (`RewardTerms::split`): values and count.
    parts: ([f64; 4], usize),
    /// A cache of the observation's IK, not state: a resumed run rebuilds it.
    ik: IkMemo,
    /// Read from outside (`reset_read`): the readings' pose is the observation's.
    outside: bool,
}

impl ExcavatorEnv {
    /// The env on `plant`, read through its sensors, its controller side assuming it.
    pub fn new(plant: Machine, params: EnvParams, reward: RewardParams) -> Self {
        let machine = plant.plant(params.control_dt_s);
        let target = Target::at(machine.pose().tip);
        let n_past = if params.obs.has(FeatureId::PAST_COMMANDS) { params.obs.past_commands } else { 0 };
        let residual = params.residual.then(|| Residual {
            reference: Reference::new(reference::GAIN_PER_S),
            model: plant.clone(),
            plan: [[target.pos; 2]; N_JOINTS],
            action: [0.0; N_JOINTS],
        });
        Self {
            params,
            machine,
            sensors: Sensors::new(plant.sensor.clone()),
            assumed: plant.clone(),
            nominal: plant,
            randomize: RandomizeParams::default(),
            ep: Episode {
                ahead: None,
                preview: target.pos,
                target,
                action: [0.0; N_JOINTS],
                past: vec![[0.0; N_JOINTS]; n_past],
                rng: ChaCha8Rng::seed_from_u64(0),
                steps: 0,
                read_before: [0.0; N_JOINTS],
            },
            errors: TermErrors::default(),
            seen_errors: TermErrors::default(),
            parts: RewardTerms::default().split(&reward),
            ik: IkMemo::default(),
            outside: false,
            terms: RewardTerms::default(),
            residual,
            comps: [0.0; 5],
            reward,
        }
    }

    /// Draw a new machine around the nominal one at every training episode (`reset`).
    pub fn with_randomize(mut self, r: RandomizeParams) -> Self {
        self.randomize = r;
        self
    }

    /// The residual's reference with position gain K (1/s) instead of the default.
    pub fn with_reference_gain(mut self, gain_per_s: f64) -> Self {
        if let Some(r) = &mut self.residual {
            r.reference.gain_per_s = gain_per_s;
        }
        self
    }

    /// The machine the controller side assumes from now on (default: the configured one).
    pub fn assume(&mut self, m: Machine) {
        if let Some(r) = &mut self.residual {
            r.model = m.clone();
        }
        self.assumed = m;
        self.ik.clear();
    }

    /// The machine the controller side assumes (`assume`).
    pub fn assumed(&self) -> &Machine {
        &self.assumed
    }

    pub fn machine(&self) -> &Excavator {
        &self.machine
    }

    /// The machine as the controller side reads it now: the sensors' reading, its speeds as
    /// `params.speeds` says.
    pub fn reading(&self) -> Reading {
        let mut r = *self.sensors.read();
        if self.params.speeds == Speeds::Readings {
            let (q, before, dt) = (&r.q, &self.ep.read_before, self.params.control_dt_s);
            r.qdot = std::array::from_fn(|j| joint_delta(j, q[j], before[j]) / dt);
        }
        r
    }

    pub fn target(&self) -> &Vector3<f64> {
        &self.ep.target.pos
    }

    pub fn terms(&self) -> &RewardTerms {
        &self.terms
    }

    /// Put the machine at rest at `q` with the target at `target` (evaluation start).
    pub fn reset_to(&mut self, q: [f64; N_JOINTS], target: Vector3<f64>, obs: &mut [f32]) {
        if !self.randomize.is_off() {
            // evaluation always runs on the configured machine
            self.machine = self.nominal.plant(self.params.control_dt_s);
        }
        self.machine.reset(q);
        self.sensors.reset(&self.machine, 0);
        self.clear_past();
        self.ep.target = Target::at(target);
        self.ep.preview = target;
        self.ep.steps = 0;
        self.update_terms();
        if let Some(r) = &mut self.residual {
            r.reference.reset();
            r.model = self.assumed.clone();
            r.plan = [[target; 2]; N_JOINTS];
        }
        self.update_reference();
        self.observe(obs);
    }

    /// Steps the `target_preview` feature looks ahead: `obs.preview_s` in control steps (0
    /// without the feature).
    pub fn preview_steps(&self) -> usize {
        let o = &self.params.obs;
        if o.has(FeatureId::TARGET_PREVIEW) {
            ((o.preview_s / self.params.control_dt_s).round() as usize).max(1)
        } else {
            0
        }
    }

    /// Steps the generator runs ahead of the target in training: the preview's, or as far
    /// as the residual's reference reads the path.
    fn ahead_steps(&self) -> usize {
        let dt = self.params.control_dt_s;
        let reads = |r: &Residual| {
            (reference::plan_times(&r.model, dt).as_flattened().iter().copied().fold(0.0, f64::max) / dt).ceil()
        };
        self.residual.as_ref().map_or(0, |r| reads(r) as usize + 1).max(self.preview_steps())
    }

    /// The path ahead of the target for the next `step_driven` (evaluation): `path(s)` is
    /// P̂ at s seconds after the target's time.
    pub fn set_ahead(&mut self, path: &dyn Fn(f64) -> Vector3<f64>) {
        self.ep.preview = path(self.preview_steps() as f64 * self.params.control_dt_s);
        if let Some(r) = &mut self.residual {
            r.plan = reference::plan_times(&r.model, self.params.control_dt_s).map(|t| t.map(path));
        }
    }

    /// Run the target generator `ahead_steps` ahead of a fresh target (training episodes);
    /// the buffer of states between is reused from episode to episode.
    fn start_preview(&mut self) {
        self.ep.preview = self.ep.target.pos;
        let n = self.ahead_steps();
        if n == 0 {
            return;
        }
        let (generator, queue) =
            self.ep.ahead.get_or_insert_with(|| (self.ep.target.clone(), VecDeque::with_capacity(n)));
        *generator = self.ep.target.clone();
        queue.clear();
        let p = &self.params;
        for _ in 0..n {
            generator.advance(&p.targets, &p.region, p.control_dt_s, &mut self.ep.rng);
            queue.push_back((generator.pos, generator.vel));
        }
        self.read_ahead();
    }

    /// The preview and the reference's plan from the states ahead (training).
    fn read_ahead(&mut self) {
        let Some((_, queue)) = &self.ep.ahead else { return };
        let k = self.preview_steps();
        if k > 0 {
            self.ep.preview = queue[k - 1].0;
        }
        if let Some(r) = &mut self.residual {
            let dt = self.params.control_dt_s;
            // P̂ at i steps ahead: the target (i = 0), then the queue; linear between steps
            let at = |i: usize| if i == 0 { self.ep.target.pos } else { queue[(i - 1).min(queue.len() - 1)].0 };
            r.plan = reference::plan_times(&r.model, dt).map(|t| {
                t.map(|s| {
                    let k = s / dt;
                    let (i, f) = (k.floor() as usize, k - k.floor());
                    at(i) * (1.0 - f) + at(i + 1) * f
                })
            });
        }
    }

    /// One step with the target given by the caller (evaluation along a path).
    pub fn step_driven(
        &mut self,
        action: &[f32],
        target: Vector3<f64>,
        target_vel: Vector3<f64>,
        obs: &mut [f32],
    ) -> Step {
        self.apply(action);
        self.ep.target.pos = target;
        self.ep.target.vel = target_vel;
        self.finish(obs)
    }

    /// The action U (actor units: with `env.residual` a_ref + ρ·π) and the valve commands u
    /// the policy's `action` makes at this step.
    pub fn commands_for(&self, action: &[f32]) -> ([f64; N_JOINTS], [f64; N_JOINTS]) {
        let a: [f64; N_JOINTS] = match &self.residual {
            Some(r) => std::array::from_fn(|j| {
                params::residual_action(r.action[j], self.params.residual_scale, action[j] as f64)
            }),
            None => std::array::from_fn(|j| (action[j] as f64).clamp(-1.0, 1.0)),
        };
        (a, std::array::from_fn(|j| self.command_for_action(j, a[j])))
    }

    /// Send `action`: the command history and the reference's pipeline take it; returns u.
    fn send(&mut self, action: &[f32]) -> [f64; N_JOINTS] {
        if !self.ep.past.is_empty() {
            self.ep.past.rotate_right(1);
            self.ep.past[0] = self.ep.action;
        }
        let u;
        (self.ep.action, u) = self.commands_for(action);
        if let Some(r) = &mut self.residual {
            r.reference.push(&r.model, self.params.control_dt_s, &u, &self.sensors.read().q);
        }
        self.ep.steps += 1;
        u
    }

    fn apply(&mut self, action: &[f32]) {
        let u = self.send(action);
        self.machine.step(&u);
    }

    /// The first reading of a machine read from outside (`step_read`): at rest at `q` (its
    /// tip where read, else the assumed geometry's), the target at `target`.
    pub fn reset_read(&mut self, q: [f64; N_JOINTS], tip: Option<Vector3<f64>>, target: Vector3<f64>, obs: &mut [f32]) {
        self.outside = true;
        self.reset_to(q, target, obs);
        self.take_reading(tip);
        self.observe_step(obs);
    }

    /// `step_driven` on a machine read from outside (`act --traj`): `action` was sent, then
    /// the machine read at `q` (and `tip`, where read). The observation comes from the
    /// readings as they are (no noise or delay added), the commands sent and the path; the
    /// env's own machine only stands at the reading, for the pose where the tip is not read.
    pub fn step_read(
        &mut self,
        action: &[f32],
        (q, tip): ([f64; N_JOINTS], Option<Vector3<f64>>),
        (target, target_vel): (Vector3<f64>, Vector3<f64>),
        obs: &mut [f32],
    ) -> Step {
        let u = self.send(action);
        self.machine.place(q);
        self.machine.u = u;
        (self.ep.target.pos, self.ep.target.vel) = (target, target_vel);
        self.ep.read_before = self.sensors.read().q;
        self.take_reading(tip);
        self.observe_step(obs)
    }

    /// The machine as read now: its state, the read tip in place of its own where given.
    fn take_reading(&mut self, tip: Option<Vector3<f64>>) {
        let mut r = Reading::of(&self.machine);
        if let Some(t) = tip {
            r.pose.tip = t;
        }
        self.sensors.hold(r);
    }

    /// a_ref of the next step, from the reading and the plan (`env.residual`).
    fn update_reference(&mut self) {
        let Some(r) = &self.residual else { return };
        let u = r.reference.commands(&r.model, self.params.control_dt_s, &self.reading(), self.params.speeds, &r.plan);
        // as f32, as the observation shows it: `act` adds the same a_ref
        let a = std::array::from_fn(|j| self.action_for_command(j, u[j]) as f32 as f64);
        self.residual.as_mut().expect("checked above").action = a;
    }

    /// The action U of the last step, actor units (with `env.residual`: a_ref + ρ·π).
    pub fn action(&self) -> &[f64; N_JOINTS] {
        &self.ep.action
    }

    /// The reference's action for the next step, actor units (zeros without `env.residual`).
    pub fn reference_action(&self) -> [f64; N_JOINTS] {
        self.residual.as_ref().map_or([0.0; N_JOINTS], |r| r.action)
    }

    fn finish(&mut self, obs: &mut [f32]) -> Step {
        self.ep.read_before = self.sensors.read().q;
        self.sensors.record(&self.machine);
        self.observe_step(obs)
    }

    /// The step's terms, a_ref and observation from the reading now.
    fn observe_step(&mut self, obs: &mut [f32]) -> Step {
        self.update_terms();
        self.update_reference();
        self.observe(obs);
        let tip = self.machine.pose().tip;
        let finite = tip.iter().all(|x| x.is_finite()) && self.terms.reward.is_finite();
        Step {
            reward: if finite { self.terms.reward } else { 0.0 },
            // no early end on leaving the region: the shaped reward is negative far from the
            // target, so an early end would reward failing; a non-finite state always ends
            terminated: !finite,
            truncated: self.ep.steps >= self.params.episode_steps,
        }
    }

    fn update_terms(&mut self) {
        let (m, target) = (&self.machine, &self.ep.target.pos);
        self.errors = TermErrors::new(m.q()[0], m.pose(), target, m.params.bucket_m);
        let (d_tip, reach_m) = ((target - m.pose().tip).norm(), target.x.hypot(target.y));
        self.terms = reward::evaluate(&self.reward, &self.errors, d_tip, reach_m, &m.u);
        let t = &self.terms;
        self.comps = [t.r_swg, t.r_bmarm, t.r_bkt, t.r_act, t.d_tip];
        self.parts = t.split(&self.reward);
        self.seen_errors = if self.sensors.params.is_ideal() && !self.outside {
            self.errors
        } else {
            let r = self.sensors.read();
            TermErrors::new(r.q[0], &r.pose, target, m.params.bucket_m)
        };
    }

    /// Clear the command history (a fresh start at rest).
    fn clear_past(&mut self) {
        self.ep.read_before = self.sensors.read().q;
        self.ep.action = [0.0; N_JOINTS];
        self.ep.past.iter_mut().for_each(|p| *p = [0.0; N_JOINTS]);
    }

    /// The valve curve the action map inverts for joint `j` in the direction of `positive`
    /// (the linear one without `deadband_compensation`): the assumed machine's, never a
    /// randomised episode's variant.
    fn compensated_valve(&self, j: usize, positive: bool) -> Valve<'_> {
        if !self.params.deadband_compensation {
            return Valve::Power { deadband: 0.0, k: 1.0 };
        }
        self.assumed.actuator.valve(j, positive)
    }

    /// Valve command of joint `j` for action `a` ∈ [-1, 1]: the |u| whose valve fraction is
    /// |a|·scale_j (power law: δ + (1 - δ)(|a|·scale_j)^(1/k)), so speed is proportional to a.
    pub fn command_for_action(&self, j: usize, a: f64) -> f64 {
        let a = a * self.params.action_scale[j];
        if a == 0.0 { 0.0 } else { a.signum() * self.compensated_valve(j, a > 0.0).command(a.abs()) }
    }

    /// The action that gives valve command `u` (the inverse map, saturating at ±1).
    pub fn action_for_command(&self, j: usize, u: f64) -> f64 {
        let mag = self.compensated_valve(j, u > 0.0).fraction(u.abs()) / self.params.action_scale[j];
        (u.signum() * mag).clamp(-1.0, 1.0)
    }

    /// Write the observation (`params.obs`: its features in order).
    pub fn observe(&self, obs: &mut [f32]) {
        let view = View {
            reading: &self.reading(),
            control_dt_s: self.params.control_dt_s,
            target: &self.ep.target.pos,
            target_vel: &self.ep.target.vel,
            preview: &self.ep.preview,
            errors: &self.seen_errors,
            action: &self.ep.action,
            reference: &self.reference_action(),
            past: &self.ep.past,
            model: &self.assumed.excavator,
            ik: &self.ik,
        };
        self.params.obs.write(&view, obs);
    }
}

impl Env for ExcavatorEnv {
    fn obs_dim(&self) -> usize {
        self.params.obs.obs_dim()
    }

    fn act_dim(&self) -> usize {
        N_JOINTS
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        self.ep.rng = ChaCha8Rng::seed_from_u64(seed);
        if !self.randomize.is_off() {
            let (e, a) = self.randomize.sample(&self.nominal.excavator, &self.nominal.actuator, &mut self.ep.rng);
            self.machine = Excavator::new(e, a, self.params.control_dt_s);
            if let Some(m) = self.episode_model() {
                self.residual.as_mut().expect("an episode model").model = m;
            }
        }
        // the region is validated reachable for the nominal and the extreme machines; a
        // variant that still misses a point gets another start point
        let region = &self.params.region;
        let (start, q) = loop {
            let p = region.sample(&mut self.ep.rng);
            if let Ok(q) = self.machine.params.inverse_vertical(&p) {
                break (p, q);
            }
        };
        let other = region.sample(&mut self.ep.rng);
        self.ep.target = Target::at(if self.params.targets.start_on_tip { start } else { other });
        self.start_preview();
        self.machine.reset(q);
        // its own stream, so the targets' draws are the same with and without sensor noise
        self.sensors.reset(&self.machine, seed ^ 0x5e50_5e50_5e50_5e50);
        self.clear_past();
        if let Some(r) = &mut self.residual {
            r.reference.reset();
        }
        self.ep.steps = 0;
        self.update_terms();
        self.update_reference();
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        self.apply(action);
        let p = &self.params;
        match &mut self.ep.ahead {
            None => self.ep.target.advance(&p.targets, &p.region, p.control_dt_s, &mut self.ep.rng),
            // the target takes the oldest state ahead; the generator draws one more
            Some((generator, queue)) => {
                (self.ep.target.pos, self.ep.target.vel) = queue.pop_front().expect("preview_steps >= 1 states ahead");
                generator.advance(&p.targets, &p.region, p.control_dt_s, &mut self.ep.rng);
                queue.push_back((generator.pos, generator.vel));
                self.read_ahead();
            }
        }
        self.finish(obs)
    }

    fn component_names(&self) -> &'static [&'static str] {
        &COMPONENTS
    }

    fn components(&self) -> &[f64] {
        &self.comps
    }

    fn reward_terms(&self) -> &[f64] {
        &self.parts.0[..self.parts.1]
    }
}

impl ExcavatorEnv {
    /// The machine the residual's reference is designed on in a drawn training episode with
    /// `ResidualModel::Episode`: the draw's first-order part, with the assumed sensors.
    fn episode_model(&self) -> Option<Machine> {
        let episode = self.residual.is_some() && self.params.residual_model == ResidualModel::Episode;
        let (m, sensor) = (&self.machine, self.assumed.sensor.clone());
        (episode && !self.randomize.is_off()).then(|| Machine {
            excavator: m.params.clone(),
            actuator: m.actuator.first_order(),
            sensor,
        })
    }
}

/// Env params whose observation holds the named features (test helper).
#[cfg(test)]
pub(crate) fn with_features(names: &[&str]) -> EnvParams {
    use super::obs::FeatureId;
    let mut p = EnvParams::default();
    p.obs.features = names.iter().map(|n| FeatureId::by_name(n).expect("a feature")).collect();
    p
}

#[cfg(test)]
mod tests;
