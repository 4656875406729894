//! Hydraulic actuator model, one channel per joint:
//!
//! ```text
//! u ∈ [-1, 1] → deadband → speed target v* = u'·v_max(sign) → dead time T_d
//!             → first-order lag  τ·dv/dt = v*(t - T_d) - v → θ += v·h, stopped at the limits
//! ```
//!
//! The deadband models the spool overlap of the main valve: |u| ≤ δ gives no flow, beyond it
//! the flow rises so that |u| = 1 still gives full speed: u' = sign(u)((|u| - δ)/(1 - δ))^k,
//! k = 1 (linear) unless `valve_exponent` says otherwise.
//! Opt-in effects outside that first-order class act on v* before the dead time: the boom's
//! load dependence (its speed against its reach) and one pump's flow shared by the joints.
//! The lag is discretised exactly for a piecewise-constant input: v ← v + α(v* - v),
//! α = 1 - exp(-h/τ). The dead time is a ring buffer of `round(T_d/h)` sub-steps.

use super::angle_gain::AngleGains;
use super::kinematics::{ExcavatorParams, N_JOINTS, wrap_angle};
use super::learned::Learned;
pub use super::valve::{PerJoint, Valve, ValveTables, valve_curve, valve_opening};
use crate::limits::{Bad, check, count, non_negative};
use serde::{Deserialize, Serialize};

/// The `[actuator]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorParams {
    /// Commands with |u| at or below this give no motion (valve overlap), normalised units;
    /// one value or four (swing, boom, arm, bucket).
    pub deadband: PerJoint,
    /// Pure transport delay between command and flow, s (literature: 0.1-0.3 s, up to 0.5 s);
    /// one value or four.
    pub dead_time_s: PerJoint,
    /// First-order time constant of boom, arm and bucket, s (literature: 0.1-0.2 s); four
    /// values give every joint's, the swing's first (`swing_lag_s` is then not read).
    pub lag_s: PerJoint,
    /// First-order time constant of the swing (larger inertia), s.
    pub swing_lag_s: f64,
    /// Physics sub-steps per control step (h = control_dt_s / substeps).
    pub substeps: usize,
    /// Opt-in progressive valve curve k: beyond the deadband the speed is
    /// ((|u| - δ)/(1 - δ))^k of its limit (1: the linear ramp). Main valves with metering
    /// notches meter finely near the deadband (k about 1.5-2: an engineering estimate).
    pub valve_exponent: f64,
    /// Opt-in flow sharing: the pump's supply, L/min (0: unlimited). Joint j draws
    /// Q_j·|v*_j|/v_max_j; when the draws exceed the supply, every joint's speed target is
    /// scaled by supply/Σ draws (no priority). A 22 t machine's two pumps give about 2 x 215
    /// L/min (spec sheets of the class).
    pub pump_flow_l_min: f64,
    /// Q_j: the flow each joint draws at full speed (swing, boom, arm, bucket), L/min. An
    /// engineering estimate for a 22 t machine: cylinder area x stroke speed at the default
    /// speed limits (boom 2 x ø120 mm, arm ø140, bucket ø120; the swing motor about 200).
    pub joint_flow_l_min: [f64; N_JOINTS],
    /// Opt-in load dependence of the boom: raising slows and lowering speeds up by this
    /// fraction times ρ, the bucket pivot's horizontal reach from the boom foot over L_boom +
    /// L_arm (the gravity moment grows with it): v_raise·(1 - βρ), v_lower·(1 + βρ). About 0.2
    /// with a full bucket on a pressure-limited pump: an engineering estimate.
    pub boom_load_factor: f64,
    /// Opt-in measured valve curves per joint and direction (`[actuator.valve_table.boom]`
    /// `pos = [[u, fraction], ...]`, `neg = ...`); such a joint's deadband and valve exponent
    /// are its table's.
    #[serde(skip_serializing_if = "ValveTables::is_empty")]
    pub valve_table: ValveTables,
    /// Opt-in speed against each joint's own angle (`[actuator.angle_gain]` `bucket = [[θ,
    /// g], ...]`, θ in rad increasing, linear between): θ̇ = g(θ)·v, the cylinder's lever arm
    /// and the bucket's linkage (sim/angle_gain.rs). A real machine's step tests show 1.8x
    /// along the arm's stroke and 3x along the bucket's.
    #[serde(skip_serializing_if = "AngleGains::is_empty")]
    pub angle_gain: AngleGains,
    /// Opt-in learned actuator model (`identify --learned`): a safetensors file beside the
    /// machine file whose networks correct the channels' motion in the plant (sim/learned.rs);
    /// the model IK and the residual assume stays the parametric one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learned: Option<Learned>,
}

/// The range of `actuator.valve_exponent` k: the config's bound and `identify`'s search.
pub const VALVE_EXPONENT_RANGE: (f64, f64) = (0.25, 4.0);

impl ActuatorParams {
    /// The `[actuator]` section's own checks.
    pub fn check(&self) -> Result<(), Bad> {
        self.deadband.check(|d| {
            let why = format!("must be in [0, 1), got {}", crate::limits::num(d));
            check((0.0..1.0).contains(&d), "actuator.deadband", why)
        })?;
        self.dead_time_s.check(|x| non_negative(x, "actuator.dead_time_s"))?;
        self.lag_s.check(|x| non_negative(x, "actuator.lag_s"))?;
        self.valve_table.check()?;
        self.angle_gain.check()?;
        non_negative(self.swing_lag_s, "actuator.swing_lag_s")?;
        count(self.substeps, crate::limits::MAX_SUBSTEPS, "actuator.substeps")?;
        non_negative(self.pump_flow_l_min, "actuator.pump_flow_l_min")?;
        for q in self.joint_flow_l_min {
            crate::limits::positive(q, "actuator.joint_flow_l_min")?;
        }
        let b = self.boom_load_factor;
        check(
            (0.0..=0.9).contains(&b),
            "actuator.boom_load_factor",
            format!("must be in [0, 0.9], got {}", crate::limits::num(b)),
        )?;
        let (k, (lo, hi)) = (self.valve_exponent, VALVE_EXPONENT_RANGE);
        check(
            (lo..=hi).contains(&k),
            "actuator.valve_exponent",
            format!("must be in [{lo}, {hi}], got {}", crate::limits::num(k)),
        )
    }
}

impl ActuatorParams {
    /// First-order time constant τ_j of joint `j`, s.
    pub fn lag(&self, j: usize) -> f64 {
        match self.lag_s {
            PerJoint::One(x) => {
                if j == 0 {
                    self.swing_lag_s
                } else {
                    x
                }
            }
            PerJoint::Four(a) => a[j],
        }
    }

    /// Dead time T_d,j of joint `j`, s.
    pub fn dead_time(&self, j: usize) -> f64 {
        self.dead_time_s.of(j)
    }

    /// The longest dead time of the joints, s.
    pub fn max_dead_time_s(&self) -> f64 {
        self.dead_time_s.values().fold(0.0, f64::max)
    }

    /// Joint `j`'s valve toward larger (`positive`) or smaller angles.
    pub fn valve(&self, j: usize, positive: bool) -> Valve<'_> {
        match self.valve_table.joint(j) {
            Some(t) => Valve::Table(if positive { &t.pos } else { &t.neg }),
            None => Valve::Power { deadband: self.deadband.of(j), k: self.valve_exponent },
        }
    }

    /// Speed target v* of command `u` (clipped to [-1, 1]) on joint `j` with speed limits
    /// `(pos, neg)` (toward larger, smaller angles), rad/s: ±fraction(|u|)·v_max.
    pub fn speed_target(&self, j: usize, u: f64, (pos, neg): (f64, f64)) -> f64 {
        let u = u.clamp(-1.0, 1.0);
        let scaled = self.valve(j, u > 0.0).fraction(u.abs());
        // no motion is +0 in both directions (-0·v_max would be -0)
        if scaled == 0.0 {
            return 0.0;
        }
        if u > 0.0 { scaled * pos } else { -scaled * neg }
    }

    /// The boom's load factor at angles `q` with links `(l_boom, l_arm)`: 1 - βρ raising,
    /// 1 + βρ lowering, ρ = (L_b cos θ_b + L_a cos(θ_b + θ_a)) / (L_b + L_a) the reach the
    /// gravity moment grows with; 1 for the other joints and without load dependence.
    pub fn load_factor(&self, j: usize, raising: bool, (l_boom, l_arm): (f64, f64), q: &[f64; N_JOINTS]) -> f64 {
        let beta = self.boom_load_factor;
        if j != 1 || beta == 0.0 {
            return 1.0;
        }
        let reach = l_boom * q[1].cos() + l_arm * (q[1] + q[2]).cos();
        let rho = (reach / (l_boom + l_arm)).clamp(0.0, 1.0);
        if raising { 1.0 - beta * rho } else { 1.0 + beta * rho }
    }

    /// Speed targets after the opt-in effects beyond the first-order model, at angles `q`:
    /// the boom's load factor, then the pump's flow shared, every target times P/Σ_j Q_j
    /// |v*_j|/v_max_j when the draws exceed the supply P. Neutral: unchanged.
    pub fn coupled(
        &self,
        mut target: [f64; N_JOINTS],
        v_max: &[(f64, f64); N_JOINTS],
        links: (f64, f64),
        q: &[f64; N_JOINTS],
    ) -> [f64; N_JOINTS] {
        if self.boom_load_factor != 0.0 {
            target[1] *= self.load_factor(1, target[1] > 0.0, links, q);
        }
        if self.pump_flow_l_min > 0.0 {
            let draw: f64 = (0..N_JOINTS)
                .map(|j| {
                    let (pos, neg) = v_max[j];
                    let full = if target[j] > 0.0 { pos } else { neg };
                    if full > 0.0 { self.joint_flow_l_min[j] * target[j].abs() / full } else { 0.0 }
                })
                .sum();
            if draw > self.pump_flow_l_min {
                let share = self.pump_flow_l_min / draw;
                target.iter_mut().for_each(|t| *t *= share);
            }
        }
        target
    }

    /// The same actuator with the effects beyond the first-order model neutral (linear valve,
    /// unlimited pump, no load dependence): the model class `identify` fits.
    pub fn first_order(&self) -> Self {
        Self {
            valve_exponent: 1.0,
            pump_flow_l_min: 0.0,
            boom_load_factor: 0.0,
            valve_table: ValveTables::default(),
            angle_gain: AngleGains::default(),
            learned: None,
            ..self.clone()
        }
    }
}

impl Default for ActuatorParams {
    fn default() -> Self {
        Self {
            deadband: PerJoint::One(0.05),
            dead_time_s: PerJoint::One(0.15),
            lag_s: PerJoint::One(0.15),
            swing_lag_s: 0.3,
            substeps: 10,
            valve_exponent: 1.0,
            pump_flow_l_min: 0.0,
            joint_flow_l_min: [200.0, 400.0, 420.0, 310.0],
            boom_load_factor: 0.0,
            valve_table: ValveTables::default(),
            angle_gain: AngleGains::default(),
            learned: None,
        }
    }
}

/// The four actuator channels and the joint angles they drive: the state (angles, speeds,
/// the dead-time line) and what `new` derives from the parameters.
#[derive(Clone, Debug)]
pub struct Hydraulics {
    /// Joint angles, rad (swing wrapped to (-π, π]).
    pub q: [f64; N_JOINTS],
    /// Joint speeds, rad/s.
    pub v: [f64; N_JOINTS],
    /// Speed limits (positive, negative direction), rad/s.
    v_max: [(f64, f64); N_JOINTS],
    /// Joint ranges; swing has none.
    range: [Option<(f64, f64)>; N_JOINTS],
    /// Lag factor α per joint.
    alpha: [f64; N_JOINTS],
    /// The valves, the pump and the load dependence (`[actuator]`).
    act: ActuatorParams,
    /// L_boom, L_arm for the load dependence's ρ, m.
    links: (f64, f64),
    /// Sub-step h, s.
    h: f64,
    /// Delay line of speed targets, one slot per sub-step of the longest dead time; `head`
    /// is the oldest. Joint j reads the target of `dead_slots[j]` sub-steps ago.
    delay: Vec<[f64; N_JOINTS]>,
    head: usize,
    dead_slots: [usize; N_JOINTS],
}

impl Hydraulics {
    /// `control_dt_s` is split into `act.substeps` sub-steps.
    pub fn new(exc: &ExcavatorParams, act: &ActuatorParams, control_dt_s: f64) -> Self {
        let h = control_dt_s / act.substeps as f64;
        let alpha = std::array::from_fn(|j| if act.lag(j) > 0.0 { 1.0 - (-h / act.lag(j)).exp() } else { 1.0 });
        let dead_slots = std::array::from_fn(|j| (act.dead_time(j) / h).round() as usize);
        let n_delay = dead_slots.iter().copied().max().unwrap_or(0);
        Self {
            q: [0.0; N_JOINTS],
            v: [0.0; N_JOINTS],
            v_max: std::array::from_fn(|j| exc.speed_limits(j)),
            range: std::array::from_fn(|j| exc.joint_range(j)),
            alpha,
            act: act.clone(),
            links: (exc.boom_m, exc.arm_m),
            h,
            delay: vec![[0.0; N_JOINTS]; n_delay],
            head: 0,
            dead_slots,
        }
    }

    /// The speed targets in the dead-time line, oldest first.
    pub fn in_flight(&self) -> Vec<[f64; N_JOINTS]> {
        let n = self.delay.len();
        (0..n).map(|k| self.delay[(self.head + k) % n]).collect()
    }

    /// Angles `q`, speeds `v` and the line's targets `in_flight` (oldest first) as saved of
    /// a machine with these parameters; why not, if they cannot be (another line length, a
    /// value not finite, an angle outside its joint's range).
    pub fn set_state(
        &mut self,
        q: [f64; N_JOINTS],
        v: [f64; N_JOINTS],
        in_flight: &[[f64; N_JOINTS]],
    ) -> Result<(), String> {
        if in_flight.len() != self.delay.len() {
            return Err(format!(
                "a dead-time line of {} slots, this machine's has {}",
                in_flight.len(),
                self.delay.len()
            ));
        }
        let finite = |x: &[f64]| x.iter().all(|v| v.is_finite());
        if !(finite(&q) && finite(&v) && in_flight.iter().all(|d| finite(d))) {
            return Err("a joint angle, speed or delayed command that is not finite".into());
        }
        // the swing wrapped to (-π, π] as stepping keeps it (wrapping again would move its bits)
        let range = |j: usize| self.range[j].unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
        if let Some(j) = (0..N_JOINTS).find(|&j| !(range(j).0..=range(j).1).contains(&q[j])) {
            return Err(format!("joint {j} at {} rad, outside its range", q[j]));
        }
        (self.q, self.v) = (q, v);
        self.delay.copy_from_slice(in_flight);
        self.head = 0;
        Ok(())
    }

    /// Put the joints at `q` at rest with an empty (zero) delay line.
    pub fn reset(&mut self, q: [f64; N_JOINTS]) {
        self.q = q;
        self.q[0] = wrap_angle(q[0]);
        self.v = [0.0; N_JOINTS];
        self.delay.iter_mut().for_each(|s| *s = [0.0; N_JOINTS]);
        self.head = 0;
    }

    /// Speed target v* of a command after deadband, valve curve and speed limit, rad/s.
    pub fn speed_target(&self, j: usize, u: f64) -> f64 {
        self.act.speed_target(j, u, self.v_max[j])
    }

    /// Advance one control period holding the commands `u` (normalised, clipped to [-1, 1]).
    pub fn step(&mut self, u: &[f64; N_JOINTS], substeps: usize) {
        let target = self.shared(std::array::from_fn(|j| self.speed_target(j, u[j])));
        // one loop per case: without angle gains g is the constant 1 (its product folds away)
        if self.act.angle_gain.is_empty() {
            self.substeps::<false>(target, substeps);
        } else {
            self.substeps::<true>(target, substeps);
        }
    }

    /// `substeps` sub-steps toward the speed targets `target`, with the angle gains or without.
    fn substeps<const GAINED: bool>(&mut self, target: [f64; N_JOINTS], substeps: usize) {
        // the state in locals over the sub-steps (kept in registers), and the swing's missing
        // range as ±∞ (clamping to it changes nothing), so that the four joints run as one
        // vector loop; the swing is wrapped after it
        let (mut q, mut v) = (self.q, self.v);
        let lo: [f64; N_JOINTS] = std::array::from_fn(|j| self.range[j].map_or(f64::NEG_INFINITY, |r| r.0));
        let hi: [f64; N_JOINTS] = std::array::from_fn(|j| self.range[j].map_or(f64::INFINITY, |r| r.1));
        for _ in 0..substeps {
            let n = self.delay.len();
            let delayed = if n == 0 {
                target
            } else {
                let out = if self.dead_slots == [n; N_JOINTS] {
                    std::mem::replace(&mut self.delay[self.head], target)
                } else {
                    // slot (head - d) mod n holds the target of d sub-steps ago
                    let at = |j: usize| match self.dead_slots[j] {
                        0 => target[j],
                        d => self.delay[(self.head + n - d) % n][j],
                    };
                    let out = std::array::from_fn(at);
                    self.delay[self.head] = target;
                    out
                };
                self.head += 1; // a wrap, not `%`: an integer division per sub-step showed in profiles
                if self.head == self.delay.len() {
                    self.head = 0;
                }
                out
            };
            for j in 0..N_JOINTS {
                v[j] += self.alpha[j] * (delayed[j] - v[j]);
                // θ̇ = g(θ)·v (sim/angle_gain.rs)
                let g = if GAINED { self.act.angle_gain.at(j, q[j]) } else { 1.0 };
                let next = q[j] + g * v[j] * self.h;
                // at an end stop the cylinder stops: no further motion outwards
                if next <= lo[j] || next >= hi[j] {
                    v[j] = 0.0;
                }
                q[j] = next.clamp(lo[j], hi[j]);
            }
            q[0] = wrap_angle(q[0]);
        }
        (self.q, self.v) = (q, v);
    }

    /// The speed targets after the boom's load and the pump's share (`ActuatorParams::coupled`).
    fn shared(&self, target: [f64; N_JOINTS]) -> [f64; N_JOINTS] {
        self.act.coupled(target, &self.v_max, self.links, &self.q)
    }

    /// Sub-step length h, s.
    pub fn substep_s(&self) -> f64 {
        self.h
    }
}

#[cfg(test)]
mod tests;
