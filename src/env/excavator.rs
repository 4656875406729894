//! Point chasing (the paper's environment): the bucket tip chases a target point P̂.
//!
//! Training targets come from a random generator that covers what evaluation asks: static
//! points re-sampled during the episode, and targets moving along random straight segments at
//! random speeds (0 to `target_max_speed_m_s`), all inside the working region. Evaluation
//! drives the target itself along a trajectory (`step_driven`).

use super::{Env, Step};
use crate::reward::{self, RewardParams, RewardTerms};
use crate::sim::kinematics::wrap_angle;
use crate::sim::{ActuatorParams, Excavator, ExcavatorParams, N_JOINTS, RandomizeParams};
use crate::traj::WorkRegion;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Fixed observation scale for positions, m (positions are divided by it).
pub const POS_SCALE_M: f64 = 5.0;
/// Fixed observation scale for angles, rad.
pub const ANGLE_SCALE_RAD: f64 = PI;
/// Fixed observation scale for target velocities, m/s.
pub const VEL_SCALE_M_S: f64 = 0.5;
/// Fixed observation scale of the tip error P̂ - P, m: finer than `POS_SCALE_M` so that the
/// centimetres that matter for tracking are visible to the network (1 cm → 0.02).
pub const ERR_SCALE_M: f64 = 0.5;
/// Base observation size: P (3), P̂ (3), U (4), q (4), p^{bm·arm} (3) — Table I's 17 inputs.
pub const BASE_OBS_DIM: usize = 17;

/// The `[env]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvParams {
    /// Control period, s (20 Hz).
    pub control_dt_s: f64,
    /// Steps per training episode before truncation (the paper's 2,048).
    pub episode_steps: usize,
    /// Where targets live.
    pub region: WorkRegion,
    /// Highest speed of a moving training target, m/s (the shipped paths move at 0.3 m/s).
    pub target_max_speed_m_s: f64,
    /// Probability that a new target segment is a static point (else a moving segment).
    pub static_prob: f64,
    /// A static point is held for a uniform time in this range, s.
    pub static_hold_min_s: f64,
    pub static_hold_max_s: f64,
    /// A re-sampled static point lies within this distance of the previous target, m
    /// (bounded jumps keep most training near the target, where precision is learned).
    pub jump_max_m: f64,
    /// Opt-in (0 = off): probability that a re-sampled static point ignores `jump_max_m` and
    /// comes from the whole region (long moves, as from the home pose to a far path start).
    pub far_jump_prob: f64,
    /// Episodes start with the target on the tip (else at a random point of the region).
    pub start_on_tip: bool,
    /// Optional early termination when the tip goes this far below ground level, m.
    /// Off by default: the shaped reward is negative far from the target, so an early end
    /// would reward failing (the agent learns to dive). Non-finite states always terminate.
    pub terminate_below_z_m: Option<f64>,
    /// Opt-in: append the target velocity (3 values) to the observation.
    pub obs_target_velocity: bool,
    /// Opt-in: append the tip error P̂ - P (3 values) to the observation.
    pub obs_tip_error: bool,
    /// Opt-in: append the error in the machine's own cylindrical frame (3 values): swing
    /// angle to the target wrap(θ̂ - θ)/π, reach error (l̂_xy - l_xy) and height error
    /// (p̂_z - p_z), both / ERR_SCALE_M — the quantities each joint group acts on.
    pub obs_polar_error: bool,
    /// Opt-in (0 = off): append a fine view of the tip error, tanh((P̂ - P)/scale) (3 values),
    /// m: with 0.05 m, 1 cm reads 0.2 where `obs_tip_error` gives 0.02.
    pub obs_fine_error_scale_m: f64,
    /// Opt-in (needs `obs_fine_error_scale_m`): append the errors the independent reward's
    /// terms measure, each as tanh(e / obs_fine_error_scale_m) (5 values): the swing's arc
    /// wrap(θ̂^swg - θ^swg)·l̂_xy, the bucket pivot's error to p̂^{bm·arm} along the reach and
    /// in height, and the tip's error to p̂^{bkt} (below the pivot) along the reach and in
    /// height. The tip error alone does not show them: a tilted bucket can make up for a
    /// pivot a few centimetres short, with the tip within one.
    pub obs_fine_term_errors: bool,
    /// Opt-in (0 = off): append the joint-space view of the target through the machine's
    /// analytic IK with the bucket vertical, q̂ = IK(P̂) (8 values): the joint errors
    /// tanh(wrap(q̂_j - q_j) / scale), rad, and the joint speeds that follow the target,
    /// (IK(P̂ + v̂·dt) - q̂)/dt, each / its raising speed limit. They make the per-joint
    /// feedback and feed-forward nearly linear in the inputs. Zero for a target out of reach.
    pub obs_joint_target_scale_rad: f64,
    /// Opt-in: append the joint speeds, the state of the actuator lag (4 values, each / its
    /// raising speed limit). Without them the actuator's state is hidden from the policy.
    pub obs_joint_speed: bool,
    /// Opt-in: append the last N commands before U (4·N values, newest first, in actor
    /// units). With the dead time these are the commands still in flight; 0 = off.
    pub obs_past_commands: usize,
    /// Opt-in (0 = off): append the tip error's exponential average over this time, s
    /// (3 values, / ERR_SCALE_M): ē ← ē + (1 - e^{-dt/τ})(e - ē) — the integral action of a
    /// PI controller with a leak, which shows a slow, persistent offset growing.
    pub obs_error_average_s: f64,
    /// How `obs_error_average_s` reads: 0 = ē / ERR_SCALE_M; > 0 = tanh(ē / scale), m (the
    /// fine view of `obs_fine_error_scale_m`, for offsets of a centimetre or two).
    pub obs_error_average_scale_m: f64,
    /// Full command the actor's ±1 maps to, per joint (swing, boom, arm, bucket), as a
    /// fraction of the valve's full stroke: u_j = a_j · action_scale_j. 1 = the paper's
    /// direct command. The shipped 0.3 m/s paths need 9-27 % of the stroke (the IK
    /// reference's commands), so a smaller scale gives the policy resolution where it works.
    pub action_scale: [f64; N_JOINTS],
    /// Opt-in: invert the valve deadband δ of the machine driven (`actuator.deadband`, as a
    /// calibrated valve map would), as electro-hydraulic controllers do: |u| = δ + (1 - δ)·|a|·scale for a ≠ 0, so the joint speed is
    /// proportional to the action with no dead zone (a = 0 still gives u = 0).
    pub deadband_compensation: bool,
}

impl Default for EnvParams {
    fn default() -> Self {
        Self {
            control_dt_s: 0.05,
            episode_steps: 2048,
            region: WorkRegion::default(),
            target_max_speed_m_s: 0.5,
            static_prob: 0.5,
            static_hold_min_s: 2.0,
            static_hold_max_s: 8.0,
            jump_max_m: 100.0,
            far_jump_prob: 0.0,
            start_on_tip: false,
            terminate_below_z_m: None,
            obs_target_velocity: false,
            obs_tip_error: false,
            obs_polar_error: false,
            obs_fine_error_scale_m: 0.0,
            obs_fine_term_errors: false,
            obs_joint_target_scale_rad: 0.0,
            obs_joint_speed: false,
            obs_past_commands: 0,
            obs_error_average_s: 0.0,
            obs_error_average_scale_m: 0.0,
            action_scale: [1.0; N_JOINTS],
            deadband_compensation: false,
        }
    }
}

impl EnvParams {
    pub fn obs_dim(&self) -> usize {
        BASE_OBS_DIM
            + 3 * (self.obs_target_velocity as usize + self.obs_tip_error as usize + self.obs_polar_error as usize)
            + 3 * (self.obs_fine_error_scale_m > 0.0) as usize
            + 5 * self.obs_fine_term_errors as usize
            + 2 * N_JOINTS * (self.obs_joint_target_scale_rad > 0.0) as usize
            + N_JOINTS * (self.obs_joint_speed as usize + self.obs_past_commands)
            + 3 * (self.obs_error_average_s > 0.0) as usize
    }
}

/// Names of the logged reward components.
pub const COMPONENTS: [&str; 5] = ["r_swg", "r_bmarm", "r_bkt", "r_act", "d_tip_m"];

/// The whole episode state is serialisable (checkpoints resume mid-episode exactly).
#[derive(Clone, Serialize, Deserialize)]
pub struct ExcavatorEnv {
    pub params: EnvParams,
    pub reward: RewardParams,
    machine: Excavator,
    /// The configured machine; training episodes may draw variants of it (`randomize`).
    nominal: (ExcavatorParams, ActuatorParams),
    randomize: RandomizeParams,
    /// The geometry the policy's IK view (`obs_joint_target_scale_rad`) assumes; none = the
    /// configured machine's, never a randomised episode's variant (`set_ik_geometry`: a policy
    /// evaluated on another machine than it was trained for).
    #[serde(default)]
    ik_geometry: Option<ExcavatorParams>,
    target: Vector3<f64>,
    target_vel: Vector3<f64>,
    /// Control steps left in the current target segment (an integer, so the target stops
    /// exactly on the segment's end and never outside the region).
    segment_left_steps: u64,
    rng: ChaCha8Rng,
    steps: usize,
    /// The current action U, actor units (default: checkpoints written before it existed).
    #[serde(default)]
    action: [f64; N_JOINTS],
    /// U minus the action before it (`reward.action_rate_cost`).
    #[serde(default)]
    action_change: [f64; N_JOINTS],
    /// The last `obs_past_commands` actions before the current one, newest first.
    #[serde(default)]
    past: Vec<[f64; N_JOINTS]>,
    terms: RewardTerms,
    comps: [f64; 5],
    /// Exponential average of the tip error P̂ - P, m (`obs_error_average_s`).
    #[serde(default)]
    err_avg: Vector3<f64>,
    /// `terms` split for a per-term critic (`RewardTerms::split`): values and count.
    #[serde(default)]
    parts: ([f64; 4], usize),
}

impl ExcavatorEnv {
    pub fn new(exc: ExcavatorParams, act: ActuatorParams, params: EnvParams, reward: RewardParams) -> Self {
        let machine = Excavator::new(exc.clone(), act.clone(), params.control_dt_s);
        let target = machine.pose().tip;
        let past = vec![[0.0; N_JOINTS]; params.obs_past_commands];
        Self {
            params,
            machine,
            ik_geometry: None,
            nominal: (exc, act),
            randomize: RandomizeParams::default(),
            target,
            target_vel: Vector3::zeros(),
            segment_left_steps: 0,
            action: [0.0; N_JOINTS],
            action_change: [0.0; N_JOINTS],
            past,
            rng: ChaCha8Rng::seed_from_u64(0),
            steps: 0,
            err_avg: Vector3::zeros(),
            parts: RewardTerms::default().split(&reward),
            terms: RewardTerms::default(),
            comps: [0.0; 5],
            reward,
        }
    }

    /// Draw a new machine around the nominal one at every training episode (`reset`).
    pub fn with_randomize(mut self, r: RandomizeParams) -> Self {
        self.randomize = r;
        self
    }

    /// The geometry the IK view assumes (default: the configured machine's).
    pub fn set_ik_geometry(&mut self, geometry: ExcavatorParams) {
        self.ik_geometry = Some(geometry);
    }

    pub fn machine(&self) -> &Excavator {
        &self.machine
    }

    pub fn target(&self) -> &Vector3<f64> {
        &self.target
    }

    pub fn terms(&self) -> &RewardTerms {
        &self.terms
    }

    /// Put the machine at rest at `q` with the target at `target` (evaluation start).
    pub fn reset_to(&mut self, q: [f64; N_JOINTS], target: Vector3<f64>, obs: &mut [f32]) {
        if !self.randomize.is_off() {
            // evaluation always runs on the configured machine
            self.machine = Excavator::new(self.nominal.0.clone(), self.nominal.1.clone(), self.params.control_dt_s);
        }
        self.machine.reset(q);
        self.clear_past();
        self.target = target;
        self.target_vel = Vector3::zeros();
        self.steps = 0;
        self.update_terms();
        self.observe(obs);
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
        self.target = target;
        self.target_vel = target_vel;
        self.finish(obs)
    }

    fn apply(&mut self, action: &[f32]) {
        if !self.past.is_empty() {
            self.past.rotate_right(1);
            self.past[0] = self.action;
        }
        let prev = self.action;
        self.action = std::array::from_fn(|j| (action[j] as f64).clamp(-1.0, 1.0));
        self.action_change = std::array::from_fn(|j| self.action[j] - prev[j]);
        let u: [f64; N_JOINTS] = std::array::from_fn(|j| self.command_for_action(j, self.action[j]));
        self.machine.step(&u);
        self.steps += 1;
    }

    fn finish(&mut self, obs: &mut [f32]) -> Step {
        self.update_terms();
        let tau = self.params.obs_error_average_s;
        if tau > 0.0 {
            let e = self.target - self.machine.pose().tip;
            self.err_avg += (1.0 - (-self.params.control_dt_s / tau).exp()) * (e - self.err_avg);
        }
        self.observe(obs);
        let tip = self.machine.pose().tip;
        let finite = tip.iter().all(|x| x.is_finite()) && self.terms.reward.is_finite();
        Step {
            reward: if finite { self.terms.reward } else { 0.0 },
            terminated: !finite || self.params.terminate_below_z_m.is_some_and(|z| tip.z < z),
            truncated: self.steps >= self.params.episode_steps,
        }
    }

    fn update_terms(&mut self) {
        let m = &self.machine;
        self.terms = reward::evaluate(
            &self.reward,
            m.q()[0],
            m.pose(),
            &self.target,
            m.params.bucket_m,
            &m.u,
            &self.action_change,
        );
        let t = &self.terms;
        self.comps = [t.r_swg, t.r_bmarm, t.r_bkt, t.r_act, t.d_tip];
        self.parts = t.split(&self.reward);
    }

    /// Clear the command history and the error average (a fresh start at rest).
    fn clear_past(&mut self) {
        self.err_avg = Vector3::zeros();
        self.action = [0.0; N_JOINTS];
        self.action_change = [0.0; N_JOINTS];
        self.past.iter_mut().for_each(|p| *p = [0.0; N_JOINTS]);
    }

    /// Deadband δ the action map inverts (0 without `deadband_compensation`).
    fn compensated_deadband(&self) -> f64 {
        if self.params.deadband_compensation { self.machine.actuator.deadband } else { 0.0 }
    }

    /// Valve command of joint `j` for action `a` ∈ [-1, 1]: u = sign(a)(δ + (1 - δ)|a|·scale_j).
    pub fn command_for_action(&self, j: usize, a: f64) -> f64 {
        let (db, a) = (self.compensated_deadband(), a * self.params.action_scale[j]);
        if a == 0.0 { 0.0 } else { a.signum() * (db + (1.0 - db) * a.abs()) }
    }

    /// The action that gives valve command `u` (the inverse map, saturating at ±1).
    pub fn action_for_command(&self, j: usize, u: f64) -> f64 {
        let db = self.compensated_deadband();
        let mag = ((u.abs() - db) / (1.0 - db)).max(0.0) / self.params.action_scale[j];
        (u.signum() * mag).clamp(-1.0, 1.0)
    }

    /// Write the scaled observation (layout in `BASE_OBS_DIM`, then the opt-in features).
    pub fn observe(&self, obs: &mut [f32]) {
        let m = &self.machine;
        let pose = m.pose();
        let pos = |v: &Vector3<f64>, o: &mut [f32]| {
            for i in 0..3 {
                o[i] = (v[i] / POS_SCALE_M) as f32;
            }
        };
        pos(&pose.tip, &mut obs[0..3]);
        pos(&self.target, &mut obs[3..6]);
        for j in 0..N_JOINTS {
            obs[6 + j] = self.action[j] as f32;
            obs[10 + j] = (m.q()[j] / ANGLE_SCALE_RAD) as f32;
        }
        pos(&pose.arm_tip, &mut obs[14..17]);
        // the opt-in features, in the order of `EnvParams`, each appended at `k`
        let mut k = BASE_OBS_DIM;
        fn put(obs: &mut [f32], k: &mut usize, vals: impl IntoIterator<Item = f64>) {
            for v in vals {
                obs[*k] = v as f32;
                *k += 1;
            }
        }
        let p = &self.params;
        let e = self.target - pose.tip; // P̂ - P
        if p.obs_target_velocity {
            put(obs, &mut k, self.target_vel.iter().map(|v| v / VEL_SCALE_M_S));
        }
        if p.obs_tip_error {
            put(obs, &mut k, e.iter().map(|v| v / ERR_SCALE_M));
        }
        let terms = || reward::term_errors(m.q()[0], pose, &self.target, m.params.bucket_m);
        if p.obs_polar_error {
            let t = &self.target;
            let swing = terms().swing_rad / ANGLE_SCALE_RAD;
            let reach = (t.xy().norm() - pose.tip.xy().norm()) / ERR_SCALE_M;
            put(obs, &mut k, [swing, reach, e.z / ERR_SCALE_M]);
        }
        if p.obs_fine_error_scale_m > 0.0 {
            put(obs, &mut k, e.iter().map(|v| (v / p.obs_fine_error_scale_m).tanh()));
        }
        if p.obs_fine_term_errors {
            let (e, swing) = (terms(), m.q()[0]);
            let radial = Vector3::new(swing.cos(), swing.sin(), 0.0); // current swing direction
            let arc = e.swing_rad * self.target.xy().norm(); // d^swg · l̂_xy, signed
            let (arm, bkt) = (e.arm_tip_m, e.bucket_m);
            let vals = [arc, arm.dot(&radial), arm.z, bkt.dot(&radial), bkt.z];
            put(obs, &mut k, vals.map(|v| (v / p.obs_fine_error_scale_m).tanh()));
        }
        if p.obs_joint_target_scale_rad > 0.0 {
            let (exc, dt) = (self.ik_geometry.as_ref().unwrap_or(&self.nominal.0), p.control_dt_s);
            let ahead = self.target + self.target_vel * dt;
            let (err, vel) = match (exc.vertical_angles(&self.target), exc.vertical_angles(&ahead)) {
                (Ok(qt), Ok(qa)) => {
                    let d = |a: f64, b: f64, j: usize| if j == 0 { wrap_angle(a - b) } else { a - b };
                    let err: [f64; N_JOINTS] = std::array::from_fn(|j| d(qt[j], m.q()[j], j));
                    let vel: [f64; N_JOINTS] =
                        std::array::from_fn(|j| d(qa[j], qt[j], j) / dt / m.params.speed_limits(j).0);
                    (err, vel)
                }
                _ => ([0.0; N_JOINTS], [0.0; N_JOINTS]),
            };
            put(obs, &mut k, err.map(|e| (e / p.obs_joint_target_scale_rad).tanh()));
            put(obs, &mut k, vel);
        }
        if p.obs_joint_speed {
            put(obs, &mut k, (0..N_JOINTS).map(|j| m.qdot()[j] / m.params.speed_limits(j).0));
        }
        for past in &self.past {
            put(obs, &mut k, past.iter().copied());
        }
        if p.obs_error_average_s > 0.0 {
            let scale = p.obs_error_average_scale_m;
            if scale > 0.0 {
                put(obs, &mut k, self.err_avg.iter().map(|v| (v / scale).tanh()));
            } else {
                put(obs, &mut k, self.err_avg.iter().map(|v| v / ERR_SCALE_M));
            }
        }
    }

    /// Advance the random training target by one control period.
    fn advance_target(&mut self) {
        let dt = self.params.control_dt_s;
        if self.segment_left_steps == 0 {
            self.new_segment();
        }
        self.target += self.target_vel * dt;
        self.segment_left_steps = self.segment_left_steps.saturating_sub(1);
    }

    /// A random hold time of a static target, in control steps (at least one).
    fn hold_steps(&mut self) -> u64 {
        let p = &self.params;
        let s = self.rng.random_range(p.static_hold_min_s..=p.static_hold_max_s);
        ((s / p.control_dt_s).round() as u64).max(1)
    }

    fn new_segment(&mut self) {
        let p = &self.params;
        if self.rng.random_bool(p.static_prob) {
            let from = self.target;
            // no draw when off, so configs without it keep their random streams
            let far = p.far_jump_prob > 0.0 && self.rng.random_bool(p.far_jump_prob);
            let max_m = if far { f64::INFINITY } else { p.jump_max_m };
            self.target =
                (0..64).map(|_| p.region.sample(&mut self.rng)).find(|c| (c - from).norm() <= max_m).unwrap_or(from);
            self.target_vel = Vector3::zeros();
            self.segment_left_steps = self.hold_steps();
            return;
        }
        // a moving segment from the current target to a new point whose chord stays inside;
        // from a corner few chords do, so after some tries start from a fresh point instead
        let mut end = p.region.sample(&mut self.rng);
        for _ in 0..32 {
            if p.region.contains_segment(&self.target, &end) {
                break;
            }
            self.target = p.region.sample(&mut self.rng);
            end = p.region.sample(&mut self.rng);
        }
        if !p.region.contains_segment(&self.target, &end) {
            end = self.target;
        }
        let speed = self.rng.random_range(0.0..=p.target_max_speed_m_s);
        let len = (end - self.target).norm();
        let n_steps = (len / speed.max(1e-9) / p.control_dt_s).floor();
        if speed < 0.01 || n_steps < 1.0 {
            // too slow to matter: hold the current point instead
            self.target_vel = Vector3::zeros();
            self.segment_left_steps = self.hold_steps();
        } else {
            self.target_vel = (end - self.target) * (speed / len);
            // whole control periods, so the target stops on (not past) the end point
            self.segment_left_steps = n_steps as u64;
        }
    }
}

impl Env for ExcavatorEnv {
    fn obs_dim(&self) -> usize {
        self.params.obs_dim()
    }

    fn act_dim(&self) -> usize {
        N_JOINTS
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        if !self.randomize.is_off() {
            let (e, a) = self.randomize.sample(&self.nominal.0, &self.nominal.1, &mut self.rng);
            self.machine = Excavator::new(e, a, self.params.control_dt_s);
        }
        // the region is validated reachable for the nominal and the extreme machines; a
        // variant that still misses a point gets another start point
        let (start, q) = loop {
            let p = self.params.region.sample(&mut self.rng);
            if let Ok(q) = self.machine.params.inverse_vertical(&p) {
                break (p, q);
            }
        };
        let other = self.params.region.sample(&mut self.rng);
        self.target = if self.params.start_on_tip { start } else { other };
        self.target_vel = Vector3::zeros();
        self.segment_left_steps = 0;
        self.machine.reset(q);
        self.clear_past();
        self.steps = 0;
        self.update_terms();
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        self.apply(action);
        self.advance_target();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn env(params: EnvParams) -> ExcavatorEnv {
        ExcavatorEnv::new(ExcavatorParams::default(), ActuatorParams::default(), params, RewardParams::default())
    }

    /// `reset_to` a fixed pose and target, both returned (to drive and reset again with).
    fn at_rest(e: &mut ExcavatorEnv, obs: &mut [f32]) -> ([f64; N_JOINTS], Vector3<f64>) {
        let (q, tgt) = ([0.2, 0.3, -1.7, 0.1], Vector3::new(6.0, 1.0, -0.5));
        e.reset_to(q, tgt, obs);
        (q, tgt)
    }

    #[test]
    fn observation_layout_and_scaling() {
        let mut e = env(EnvParams { obs_target_velocity: true, obs_tip_error: true, ..Default::default() });
        assert_eq!(e.obs_dim(), 23);
        let mut obs = vec![0.0f32; 23];
        let q = [0.2, 0.3, -1.7, 0.1];
        let tgt = Vector3::new(6.0, 1.0, -0.5);
        e.reset_to(q, tgt, &mut obs);
        let pose = *e.machine().pose();
        assert!((obs[0] as f64 - pose.tip.x / 5.0).abs() < 1e-6);
        assert!((obs[5] as f64 - -0.1).abs() < 1e-7);
        assert_eq!(&obs[6..10], &[0.0; 4]);
        assert!((obs[12] as f64 - -1.7 / PI).abs() < 1e-6);
        assert!((obs[16] as f64 - pose.arm_tip.z / 5.0).abs() < 1e-6);
        assert!((obs[20] as f64 - (tgt.x - pose.tip.x) / ERR_SCALE_M).abs() < 1e-6);
        e.step_driven(&[0.5, 0.0, 0.0, -0.2], tgt, Vector3::new(0.25, 0.0, 0.0), &mut obs);
        assert_eq!(&obs[6..10], &[0.5, 0.0, 0.0, -0.2]);
        assert_eq!(obs[17], 0.5);
    }

    #[test]
    fn action_scale_joint_speeds_and_past_commands() {
        let p = EnvParams {
            obs_joint_speed: true,
            obs_past_commands: 2,
            action_scale: [0.5, 0.25, 1.0, 1.0],
            ..Default::default()
        };
        let mut e = env(p);
        assert_eq!(e.obs_dim(), 17 + 4 + 8);
        let mut obs = vec![0.0f32; 29];
        let (q, tgt) = at_rest(&mut e, &mut obs);
        assert_eq!(&obs[17..29], &[0.0; 12]);
        let a1 = [1.0f32, 1.0, -0.5, 0.0];
        e.step_driven(&a1, tgt, Vector3::zeros(), &mut obs);
        // the machine gets the scaled command; U and the history are in actor units
        assert_eq!(e.machine().u, [0.5, 0.25, -0.5, 0.0]);
        assert_eq!(&obs[6..10], &a1);
        assert_eq!(&obs[21..29], &[0.0; 8]);
        let a2 = [0.0f32, -1.0, 0.0, 0.5];
        for _ in 0..10 {
            e.step_driven(&a2, tgt, Vector3::zeros(), &mut obs);
        }
        assert_eq!(&obs[21..25], &a2, "newest past command first");
        let exc = ExcavatorParams::default();
        let boom_speed = e.machine().qdot()[1] / exc.boom_raise_speed_rad_s;
        assert!((obs[18] as f64 - boom_speed).abs() < 1e-6 && boom_speed < -0.2, "{boom_speed}");
        e.reset_to(q, tgt, &mut obs);
        assert_eq!(&obs[17..29], &[0.0; 12], "a reset clears speeds and history");
    }

    /// With the machine held still the error is constant: its average rises as 1 - e^{-t/τ}
    /// towards it; a reset clears it.
    #[test]
    fn error_average_is_a_first_order_filter_of_the_tip_error() {
        let mut e = env(EnvParams { obs_tip_error: true, obs_error_average_s: 0.5, ..Default::default() });
        assert_eq!(e.obs_dim(), 17 + 3 + 3);
        let mut obs = vec![0.0f32; 23];
        let (q, tgt) = at_rest(&mut e, &mut obs);
        assert_eq!(&obs[20..23], &[0.0; 3]);
        for k in 1..=20 {
            e.step_driven(&[0.0; 4], tgt, Vector3::zeros(), &mut obs);
            let want = 1.0 - (-(k as f64) * 0.05 / 0.5).exp(); // fraction of the error
            for i in 0..3 {
                assert!((obs[20 + i] as f64 - want * obs[17 + i] as f64).abs() < 1e-6, "step {k}, axis {i}");
            }
        }
        assert!(obs[20..23].iter().any(|v| v.abs() > 0.1));
        e.reset_to(q, tgt, &mut obs);
        assert_eq!(&obs[20..23], &[0.0; 3], "a reset clears the average");
        // the fine reading: tanh(ē / 5 cm) of the same average
        let p = EnvParams { obs_error_average_scale_m: 0.05, ..e.params.clone() };
        let (mut plain, mut fine) = (env(e.params.clone()), env(p));
        let mut obs_fine = obs.clone();
        at_rest(&mut plain, &mut obs);
        at_rest(&mut fine, &mut obs_fine);
        for _ in 0..5 {
            plain.step_driven(&[0.0; 4], tgt, Vector3::zeros(), &mut obs);
            fine.step_driven(&[0.0; 4], tgt, Vector3::zeros(), &mut obs_fine);
        }
        for i in 20..23 {
            let want = (obs[i] as f64 * ERR_SCALE_M / 0.05).tanh();
            assert!((obs_fine[i] as f64 - want).abs() < 1e-6, "{i}: {} vs {want}", obs_fine[i]);
        }
        assert!(obs_fine[20..23].iter().any(|v| v.abs() > 0.5));
    }

    #[test]
    fn fine_error_is_a_saturating_magnified_tip_error() {
        let mut e = env(EnvParams { obs_tip_error: true, obs_fine_error_scale_m: 0.05, ..Default::default() });
        assert_eq!(e.obs_dim(), 23);
        let mut obs = vec![0.0f32; 23];
        let q = [0.2, 0.3, -1.7, 0.1];
        let tip = ExcavatorParams::default().forward(&q).tip;
        e.reset_to(q, tip + Vector3::new(0.01, -0.5, 0.0), &mut obs);
        assert!((obs[17] - 0.02).abs() < 1e-6 && (obs[20] - 0.2f64.tanh() as f32).abs() < 1e-6);
        assert!(obs[21] < -0.999 && obs[22].abs() < 1e-6);
    }

    #[test]
    fn joint_target_view_is_the_ik_error_and_the_ik_speed() {
        let mut e = env(EnvParams { obs_joint_target_scale_rad: 0.01, ..Default::default() });
        assert_eq!(e.obs_dim(), 25);
        let mut obs = vec![0.0f32; 25];
        let exc = ExcavatorParams::default();
        let target = Vector3::new(6.0, 0.5, -0.6);
        let q = exc.inverse_vertical(&target).unwrap();
        e.reset_to(q, target, &mut obs);
        assert!(obs[17..25].iter().all(|v| v.abs() < 1e-6), "on the target, at rest: {:?}", &obs[17..25]);
        // an IK that assumes another geometry sees an error where there is none
        let mut e2 = e.clone();
        e2.set_ik_geometry(ExcavatorParams { boom_m: exc.boom_m * 1.1, ..exc.clone() });
        e2.reset_to(q, target, &mut obs);
        assert!(obs[18].abs() > 0.1, "boom error {}", obs[18]);
        e.reset_to(q, target, &mut obs);
        // the boom 5 mrad low and the target moving at 0.3 m/s along -y
        let vel = Vector3::new(0.0, -0.3, 0.0);
        e.reset_to([q[0], q[1] - 0.005, q[2], q[3]], target, &mut obs);
        e.step_driven(&[0.0; 4], target, vel, &mut obs);
        assert!((obs[18] as f64 - 0.5f64.tanh()).abs() < 1e-3, "boom error {}", obs[18]);
        let ahead = exc.inverse_vertical(&(target + vel * 0.05)).unwrap();
        let swing_speed = (ahead[0] - q[0]) / 0.05 / exc.speed_limits(0).0;
        assert!(swing_speed < -0.01 && (obs[21] as f64 - swing_speed).abs() < 1e-6, "{} {swing_speed}", obs[21]);
    }

    #[test]
    fn action_rate_cost_charges_the_change_of_the_action() {
        let reward = RewardParams { action_rate_cost: 2.0, ..Default::default() };
        let mut e =
            ExcavatorEnv::new(ExcavatorParams::default(), ActuatorParams::default(), EnvParams::default(), reward);
        let mut obs = vec![0.0f32; e.obs_dim()];
        let (_, tgt) = at_rest(&mut e, &mut obs);
        let mut r_act = |a: [f32; 4]| {
            e.step_driven(&a, tgt, Vector3::zeros(), &mut obs);
            e.terms().r_act
        };
        assert!((r_act([0.5, 0.0, 0.0, -0.25]) + 2.0 * 0.3125).abs() < 1e-12, "from rest");
        assert_eq!(r_act([0.5, 0.0, 0.0, -0.25]), 0.0, "held");
        assert!((r_act([0.2, 0.0, 0.0, -0.25]) + 2.0 * 0.09).abs() < 1e-6, "0.2f32 is not 0.2");
    }

    #[test]
    fn fine_term_errors_vanish_only_on_the_terms_own_targets() {
        let params = EnvParams { obs_fine_error_scale_m: 0.05, obs_fine_term_errors: true, ..Default::default() };
        let mut e = env(params);
        assert_eq!(e.obs_dim(), 25);
        let mut obs = vec![0.0f32; 25];
        let exc = ExcavatorParams::default();
        let target = Vector3::new(6.0, 0.5, -0.6);
        let q = exc.inverse_vertical(&target).unwrap(); // bucket vertical, tip on the target
        e.reset_to(q, target, &mut obs);
        assert!(obs[17..25].iter().all(|v| v.abs() < 1e-6), "{:?}", &obs[17..25]);
        // the bucket tilted: the tip error is small, the bucket term's error is large
        let tilted = [q[0], q[1], q[2], q[3] + 0.02];
        e.reset_to(tilted, target, &mut obs);
        let p = exc.forward(&tilted);
        let bkt = (p.arm_tip - Vector3::new(0.0, 0.0, exc.bucket_m) - p.tip) / 0.05;
        let radial = Vector3::new(q[0].cos(), q[0].sin(), 0.0);
        assert!(obs[20..23].iter().all(|v| v.abs() < 1e-6), "pivot and swing unchanged");
        assert!((obs[23] as f64 - bkt.dot(&radial).tanh()).abs() < 1e-6 && obs[23].abs() > 0.3);
        assert!((obs[24] as f64 - bkt.z.tanh()).abs() < 1e-6);
        // the swing 1 cm of arc short of the target's azimuth (positive = turn left)
        let reach = target.xy().norm();
        let turned = [q[0] - 0.01 / reach, q[1], q[2], q[3]];
        e.reset_to(turned, target, &mut obs);
        assert!((obs[20] as f64 - 0.2f64.tanh()).abs() < 1e-5, "{}", obs[20]);
    }

    #[test]
    fn deadband_compensation_makes_speed_proportional_to_the_action() {
        let params = EnvParams { deadband_compensation: true, action_scale: [0.5; 4], ..Default::default() };
        let mut e = env(params);
        let mut obs = vec![0.0f32; 17];
        let q = [0.2, 0.3, -1.7, 0.1];
        let tgt = Vector3::new(6.0, 1.0, -0.5);
        let m = |e: &ExcavatorEnv, a: f64| e.machine().speed_target(2, e.command_for_action(2, a));
        let full = m(&e, 1.0);
        assert!((full - 0.5 * ExcavatorParams::default().arm_speed_rad_s).abs() < 1e-12);
        for a in [-0.7, -0.01, 0.01, 0.3] {
            assert!((m(&e, a) - a * full).abs() < 1e-12, "a = {a}");
            let u = e.command_for_action(2, a);
            assert!((e.action_for_command(2, u) - a).abs() < 1e-12);
        }
        assert_eq!(e.command_for_action(2, 0.0), 0.0);
        // a small action moves the joint (without compensation it would sit in the deadband)
        e.reset_to(q, tgt, &mut obs);
        for _ in 0..20 {
            e.step_driven(&[0.0, 0.0, 0.05, 0.0], tgt, Vector3::zeros(), &mut obs);
        }
        assert!(e.machine().q()[2] > -1.7 + 0.01, "{}", e.machine().q()[2]);
        let mut plain = env(EnvParams { action_scale: [0.5; 4], ..Default::default() });
        plain.reset_to(q, tgt, &mut obs);
        for _ in 0..20 {
            plain.step_driven(&[0.0, 0.0, 0.05, 0.0], tgt, Vector3::zeros(), &mut obs);
        }
        assert_eq!(plain.machine().q()[2], -1.7);
    }

    #[test]
    fn reward_terms_sum_to_the_reward() {
        for (kind, n) in [(crate::reward::RewardKind::Independent, 4), (crate::reward::RewardKind::Euclidean, 2)] {
            let reward = RewardParams { kind, c1: 0.7, c2: 1.3, action_cost: 0.5, ..Default::default() };
            let mut e =
                ExcavatorEnv::new(ExcavatorParams::default(), ActuatorParams::default(), EnvParams::default(), reward);
            let mut obs = vec![0.0f32; 17];
            e.reset(4, &mut obs);
            assert_eq!(e.reward_terms().len(), n, "{kind:?}: fixed from the start");
            for k in 0..50 {
                let a = (k as f32 * 0.3).sin();
                let s = e.step(&[a, -a, 0.4, 0.2], &mut obs);
                let t = e.reward_terms();
                assert_eq!(t.len(), n);
                assert!((t.iter().sum::<f64>() - s.reward).abs() < 1e-12, "{kind:?}: {t:?} vs {}", s.reward);
                assert_eq!(t[n - 1], e.terms().r_act);
                assert!(t[n - 1] < 0.0, "action cost is the last term");
            }
        }
    }

    #[test]
    fn random_targets_stay_in_region_move_and_rest() {
        let mut e = env(EnvParams::default());
        let mut obs = vec![0.0f32; 17];
        e.reset(3, &mut obs);
        let (mut moving, mut still, mut jumps) = (0, 0, 0);
        let mut last = *e.target();
        let mut max_speed: f64 = 0.0;
        for k in 0..300_000 {
            let s = e.step(&[0.0; 4], &mut obs);
            if s.truncated {
                e.reset(k as u64, &mut obs);
                last = *e.target();
                continue;
            }
            let t = *e.target();
            assert!(e.params.region.contains(&t), "{t:?}");
            let v = (t - last).norm() / 0.05;
            if v > 1.0 {
                jumps += 1
            } else if v > 1e-9 {
                moving += 1;
                max_speed = max_speed.max(v);
            } else {
                still += 1
            }
            last = t;
        }
        assert!(moving > 75_000 && still > 30_000 && jumps > 150, "{moving} {still} {jumps}");
        assert!(max_speed > 0.4 && max_speed <= 0.5 + 1e-9, "{max_speed}");
    }

    #[test]
    fn static_jumps_respect_jump_max_unless_far() {
        let largest_jump = |far_jump_prob: f64| {
            let p = EnvParams { static_prob: 1.0, jump_max_m: 0.5, far_jump_prob, ..Default::default() };
            let mut e = env(p);
            let mut obs = vec![0.0f32; 17];
            e.reset(4, &mut obs);
            let mut last = *e.target();
            let mut largest: f64 = 0.0;
            for _ in 0..20_000 {
                e.step(&[0.0; 4], &mut obs);
                largest = largest.max((e.target() - last).norm());
                last = *e.target();
            }
            largest
        };
        assert!(largest_jump(0.0) <= 0.5 + 1e-12);
        assert!(largest_jump(0.5) > 2.0);
    }

    #[test]
    fn same_seed_same_episode() {
        let run = |seed| {
            let mut e = env(EnvParams::default());
            let mut obs = vec![0.0f32; 17];
            e.reset(seed, &mut obs);
            let mut sum = 0.0;
            for k in 0..500 {
                let a = [(k as f32 * 0.1).sin(), 0.3, -0.2, 0.1];
                sum += e.step(&a, &mut obs).reward;
            }
            (sum, obs)
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5).0, run(6).0);
    }

    #[test]
    fn truncates_after_episode_steps_and_terminates_below_ground() {
        let mut e = env(EnvParams { episode_steps: 10, ..Default::default() });
        let mut obs = vec![0.0f32; 17];
        e.reset(1, &mut obs);
        for k in 1..=10 {
            let s = e.step(&[0.0; 4], &mut obs);
            assert_eq!(s.truncated, k == 10);
            assert!(!s.terminated);
        }
        let mut e = env(EnvParams { terminate_below_z_m: Some(-0.5), ..Default::default() });
        let q = ExcavatorParams::default().inverse_vertical(&Vector3::new(7.0, 0.0, 0.0)).unwrap();
        e.reset_to(q, Vector3::new(7.0, 0.0, 0.0), &mut obs);
        // lowering the boom drives the tip into the ground
        let ended = (0..200).any(|_| e.step(&[0.0, -1.0, 0.0, 0.0], &mut obs).terminated);
        assert!(ended);
    }

    #[test]
    fn randomized_episodes_draw_machines_and_evaluation_uses_the_nominal_one() {
        let r = RandomizeParams { link_factor: [0.97, 1.03], dead_time_factor: [1.0, 2.0], ..Default::default() };
        let mut e = env(EnvParams::default()).with_randomize(r);
        let mut obs = vec![0.0f32; 17];
        let mut booms = Vec::new();
        for seed in 0..5 {
            e.reset(seed, &mut obs);
            booms.push(e.machine().params.boom_m);
            assert!((5.7 * 0.97..=5.7 * 1.03).contains(&e.machine().params.boom_m));
        }
        booms.dedup();
        assert_eq!(booms.len(), 5, "each episode its own machine");
        let q = ExcavatorParams::default().inverse_vertical(&Vector3::new(6.0, 0.0, 0.0)).unwrap();
        e.reset_to(q, Vector3::new(6.0, 0.0, 0.0), &mut obs);
        assert_eq!(e.machine().params, ExcavatorParams::default());
        assert_eq!(e.machine().actuator, ActuatorParams::default());
    }

    #[test]
    fn region_corners_are_reachable() {
        let r = WorkRegion::default();
        let exc = ExcavatorParams::default();
        for reach in [r.reach_min_m, r.reach_max_m] {
            for az in [r.azimuth_min_rad, r.azimuth_max_rad] {
                for z in [r.z_min_m, r.z_max_m] {
                    let p = Vector3::new(reach * az.cos(), reach * az.sin(), z);
                    assert!(exc.inverse_vertical(&p).is_ok(), "{p:?}");
                }
            }
        }
    }
}
