//! The `[env]` config section: the action map, the residual, the region, targets and
//! observation it holds, and their checks.

use crate::limits::{self, Bad, check, non_negative, positive, probability, range};
use crate::sim::N_JOINTS;
use crate::task::obs::{FeatureId, ObsParams};
pub use crate::task::reference::Speeds;
use crate::task::region::WorkRegion;
use crate::task::targets::TargetParams;
use serde::{Deserialize, Serialize};

/// The `[env]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvParams {
    /// Control period, s (20 Hz).
    pub control_dt_s: f64,
    /// Steps per training episode before truncation (the paper's 2,048).
    pub episode_steps: usize,
    /// Full command the actor's ±1 maps to, per joint (swing, boom, arm, bucket), as a
    /// fraction of the valve's full stroke: u_j = a_j · action_scale_j. 1 = the paper's
    /// direct command. The shipped 0.3 m/s paths need 9-27 % of the stroke.
    pub action_scale: [f64; N_JOINTS],
    /// Invert the valve deadband δ and curve k of the machine driven (the assumed one), as a
    /// calibrated valve map would: |u| = δ + (1 - δ)·(|a|·scale)^(1/k) for a ≠ 0, so the joint
    /// speed is proportional to the action with no dead zone (a = 0 still gives u = 0).
    pub deadband_compensation: bool,
    /// The actor's output is a correction to the model-based reference's action (residual
    /// RL, Johannink et al. 2019): a = clamp(a_ref + ρ·π(o), ±1), the reference designed on the
    /// assumed machine (the configured one; the identified one with `--controller-machine`).
    pub residual: bool,
    /// The correction's authority ρ, actor units (with `residual`).
    pub residual_scale: f64,
    /// The machine the reference is designed on in randomised training episodes.
    pub residual_model: ResidualModel,
    /// The joint speeds the controller side uses: the `joint_speeds` feature and the
    /// reference's prediction q + q̇·τ.
    pub speeds: Speeds,
    /// Where targets and episode starts live.
    pub region: WorkRegion,
    pub targets: TargetParams,
    pub obs: ObsParams,
}

impl EnvParams {
    /// The `[env]` section's own checks (its region, targets and observation included).
    pub fn check(&self) -> Result<(), Bad> {
        let (lo, hi) = limits::CONTROL_DT_S;
        let dt = self.control_dt_s;
        check(
            (lo..=hi).contains(&dt),
            "env.control_dt_s",
            format!("must be in [{lo}, {hi}] s, got {}", limits::num(dt)),
        )?;
        check(self.episode_steps >= 1, "env.episode_steps", "must be >= 1")?;
        let r = &self.region;
        range(r.reach_min_m, r.reach_max_m, "env.region.reach_min_m", "env.region.reach_max_m")?;
        range(r.azimuth_min_rad, r.azimuth_max_rad, "env.region.azimuth_min_rad", "env.region.azimuth_max_rad")?;
        range(r.z_min_m, r.z_max_m, "env.region.z_min_m", "env.region.z_max_m")?;
        let g = &self.targets;
        non_negative(g.max_speed_m_s, "env.targets.max_speed_m_s")?;
        probability(g.static_prob, "env.targets.static_prob")?;
        probability(g.shipped_prob, "env.targets.shipped_prob")?;
        positive(g.static_hold_min_s, "env.targets.static_hold_min_s")?;
        let (lo, hi) = (g.static_hold_min_s, g.static_hold_max_s + 1e-12);
        range(lo, hi, "env.targets.static_hold_min_s", "env.targets.static_hold_max_s")?;
        positive(g.jump_max_m, "env.targets.jump_max_m")?;
        for (j, &a) in self.action_scale.iter().enumerate() {
            let why = format!("entry {j} must be in (0, 1], got {}", limits::num(a));
            check(a > 0.0 && a <= 1.0, "env.action_scale", why)?;
        }
        if self.obs.has(FeatureId::REFERENCE_ACTION) != self.residual {
            let why = "lists `reference_action` if and only if env.residual = true (what the actor's output corrects)";
            return Err(Bad("env.obs.features".into(), why.into()));
        }
        let rho = self.residual_scale;
        check(rho > 0.0 && rho <= 2.0, "env.residual_scale", format!("must be in (0, 2], got {}", limits::num(rho)))?;
        self.obs.check()
    }
}

/// `EnvParams::residual_model`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResidualModel {
    /// The configured machine, whatever the episode draws (the residual learns the gap).
    Configured,
    /// Each episode's drawn machine, as `identify` would give it (its first-order part): the
    /// residual learns what a right first-order model leaves, as it meets it assuming an
    /// identified machine.
    Episode,
}

impl EnvParams {
    /// Where `reference_action` starts in the observation, for a residual policy.
    pub fn reference_offset(&self) -> Option<usize> {
        let before = self.obs.features.iter().take_while(|&&f| f != FeatureId::REFERENCE_ACTION);
        self.residual.then(|| before.map(|f| (f.feature().width)(&self.obs)).sum())
    }

    /// The action a policy's output `pi` stands for, given the observation `obs` it saw: `pi`
    /// itself, or with `residual` clamp(a_ref + ρ·π, ±1), a_ref read from `reference_action`.
    pub fn action(&self, obs: &[f32], pi: &[f32]) -> [f32; N_JOINTS] {
        let Some(at) = self.reference_offset() else {
            return std::array::from_fn(|j| pi[j]);
        };
        std::array::from_fn(|j| residual_action(obs[at + j] as f64, self.residual_scale, pi[j] as f64) as f32)
    }
}

/// U = clamp(a_ref + ρ·clamp(π, ±1), ±1): the action of a residual policy's output π, the one
/// rule the env's step and a loaded policy's `act` both apply.
pub fn residual_action(a_ref: f64, rho: f64, pi: f64) -> f64 {
    (a_ref + rho * pi.clamp(-1.0, 1.0)).clamp(-1.0, 1.0)
}

impl Default for EnvParams {
    fn default() -> Self {
        Self {
            control_dt_s: 0.05,
            episode_steps: 2048,
            action_scale: [1.0; N_JOINTS],
            deadband_compensation: false,
            residual: false,
            residual_scale: 1.0,
            residual_model: ResidualModel::Configured,
            speeds: Speeds::State,
            region: WorkRegion::default(),
            targets: TargetParams::default(),
            obs: ObsParams::default(),
        }
    }
}
