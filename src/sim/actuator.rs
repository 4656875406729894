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

use super::kinematics::{ExcavatorParams, N_JOINTS, wrap_angle};
use crate::limits::{Bad, check, count, non_negative};
use serde::{Deserialize, Serialize};

/// The `[actuator]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorParams {
    /// Commands with |u| at or below this give no motion (valve overlap), normalised units.
    pub deadband: f64,
    /// Pure transport delay between command and flow, s (literature: 0.1-0.3 s, up to 0.5 s).
    pub dead_time_s: f64,
    /// First-order time constant of boom, arm and bucket, s (literature: 0.1-0.2 s).
    pub lag_s: f64,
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
}

impl ActuatorParams {
    /// The `[actuator]` section's own checks.
    pub fn check(&self) -> Result<(), Bad> {
        check(
            (0.0..1.0).contains(&self.deadband),
            "actuator.deadband",
            format!("must be in [0, 1), got {}", crate::limits::num(self.deadband)),
        )?;
        non_negative(self.dead_time_s, "actuator.dead_time_s")?;
        non_negative(self.lag_s, "actuator.lag_s")?;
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
        let k = self.valve_exponent;
        check(
            (0.25..=4.0).contains(&k),
            "actuator.valve_exponent",
            format!("must be in [0.25, 4], got {}", crate::limits::num(k)),
        )
    }
}

impl ActuatorParams {
    /// The same actuator with the effects beyond the first-order model neutral (linear valve,
    /// unlimited pump, no load dependence): the model class `identify` fits.
    pub fn first_order(&self) -> Self {
        Self { valve_exponent: 1.0, pump_flow_l_min: 0.0, boom_load_factor: 0.0, ..self.clone() }
    }
}

impl Default for ActuatorParams {
    fn default() -> Self {
        Self {
            deadband: 0.05,
            dead_time_s: 0.15,
            lag_s: 0.15,
            swing_lag_s: 0.3,
            substeps: 10,
            valve_exponent: 1.0,
            pump_flow_l_min: 0.0,
            joint_flow_l_min: [200.0, 400.0, 420.0, 310.0],
            boom_load_factor: 0.0,
        }
    }
}

/// State of the four actuator channels and the joint angles they drive.
/// All of it is state, saved in checkpoints so a resumed run continues exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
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
    deadband: f64,
    /// Valve curve exponent k (`ActuatorParams::valve_exponent`).
    valve_exponent: f64,
    /// Pump supply and the joints' full-speed draws, L/min (0 supply: unlimited).
    #[serde(default)]
    pump_flow_l_min: f64,
    #[serde(default)]
    joint_flow_l_min: [f64; N_JOINTS],
    /// β of `ActuatorParams::boom_load_factor`, and L_boom, L_arm for ρ, m.
    #[serde(default)]
    boom_load: (f64, f64, f64),
    /// Sub-step h, s.
    h: f64,
    /// Delay line of speed targets, one slot per sub-step; `head` is the oldest.
    delay: Vec<[f64; N_JOINTS]>,
    head: usize,
}

impl Hydraulics {
    /// `control_dt_s` is split into `act.substeps` sub-steps.
    pub fn new(exc: &ExcavatorParams, act: &ActuatorParams, control_dt_s: f64) -> Self {
        let h = control_dt_s / act.substeps as f64;
        let lag = |j: usize| if j == 0 { act.swing_lag_s } else { act.lag_s };
        let alpha = std::array::from_fn(|j| if lag(j) > 0.0 { 1.0 - (-h / lag(j)).exp() } else { 1.0 });
        let n_delay = (act.dead_time_s / h).round() as usize;
        Self {
            q: [0.0; N_JOINTS],
            v: [0.0; N_JOINTS],
            v_max: std::array::from_fn(|j| exc.speed_limits(j)),
            range: std::array::from_fn(|j| exc.joint_range(j)),
            alpha,
            deadband: act.deadband,
            valve_exponent: act.valve_exponent,
            pump_flow_l_min: act.pump_flow_l_min,
            joint_flow_l_min: act.joint_flow_l_min,
            boom_load: (act.boom_load_factor, exc.boom_m, exc.arm_m),
            h,
            delay: vec![[0.0; N_JOINTS]; n_delay],
            head: 0,
        }
    }

    /// Why a restored state cannot be stepped (its line position past its end, a sub-step or
    /// lag outside its range, a value not finite, a delay line longer than the bound), if it
    /// cannot.
    pub fn invalid(&self) -> Option<String> {
        let finite = |x: &[f64]| x.iter().all(|v| v.is_finite());
        if self.delay.len() as f64 > crate::limits::MAX_DELAY_SLOTS {
            return Some(format!("a dead-time line of {} slots", self.delay.len()));
        }
        if self.head >= self.delay.len().max(1) {
            return Some(format!("dead-time line position {} of {} slots", self.head, self.delay.len()));
        }
        let limits_ok = self.v_max.iter().all(|&(p, n)| p.is_finite() && n.is_finite() && p >= 0.0 && n >= 0.0);
        let ranges_ok = self.range.iter().flatten().all(|&(lo, hi)| lo.is_finite() && hi.is_finite() && lo <= hi);
        let params_ok = self.alpha.iter().all(|a| *a > 0.0 && *a <= 1.0)
            && self.h > 0.0
            && self.h.is_finite()
            && (0.0..1.0).contains(&self.deadband)
            && (0.25..=4.0).contains(&self.valve_exponent)
            && self.pump_flow_l_min >= 0.0
            && (self.pump_flow_l_min == 0.0 || self.joint_flow_l_min.iter().all(|q| *q > 0.0))
            && (0.0..=0.9).contains(&self.boom_load.0)
            && (self.boom_load.0 == 0.0 || (self.boom_load.1 > 0.0 && self.boom_load.2 > 0.0));
        if !(limits_ok && ranges_ok && params_ok) {
            return Some("speed limits, joint ranges, lags, deadband or sub-step out of range".into());
        }
        if !(finite(&self.q) && finite(&self.v) && self.delay.iter().all(|d| finite(d))) {
            return Some("a joint angle, speed or delayed command that is not finite".into());
        }
        None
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
        let u = u.clamp(-1.0, 1.0);
        let mag = u.abs();
        if mag <= self.deadband {
            return 0.0;
        }
        let scaled = valve_curve((mag - self.deadband) / (1.0 - self.deadband), self.valve_exponent);
        let (pos, neg) = self.v_max[j];
        if u > 0.0 { scaled * pos } else { -scaled * neg }
    }

    /// Advance one control period holding the commands `u` (normalised, clipped to [-1, 1]).
    pub fn step(&mut self, u: &[f64; N_JOINTS], substeps: usize) {
        let target = self.shared(std::array::from_fn(|j| self.speed_target(j, u[j])));
        // the state in locals over the sub-steps (kept in registers), and the swing's missing
        // range as ±∞ (clamping to it changes nothing), so that the four joints run as one
        // vector loop; the swing is wrapped after it
        let (mut q, mut v) = (self.q, self.v);
        let lo: [f64; N_JOINTS] = std::array::from_fn(|j| self.range[j].map_or(f64::NEG_INFINITY, |r| r.0));
        let hi: [f64; N_JOINTS] = std::array::from_fn(|j| self.range[j].map_or(f64::INFINITY, |r| r.1));
        for _ in 0..substeps {
            let delayed = if self.delay.is_empty() {
                target
            } else {
                let out = std::mem::replace(&mut self.delay[self.head], target);
                self.head += 1; // a wrap, not `%`: an integer division per sub-step showed in profiles
                if self.head == self.delay.len() {
                    self.head = 0;
                }
                out
            };
            for j in 0..N_JOINTS {
                v[j] += self.alpha[j] * (delayed[j] - v[j]);
                let next = q[j] + v[j] * self.h;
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

    /// The speed targets after the opt-in effects beyond the first-order model: the boom's
    /// load dependence, then the pump's flow shared among the joints. Neutral: unchanged.
    fn shared(&self, mut target: [f64; N_JOINTS]) -> [f64; N_JOINTS] {
        let (beta, l_boom, l_arm) = self.boom_load;
        if beta != 0.0 {
            // ρ = (L_b cos θ_b + L_a cos(θ_b + θ_a)) / (L_b + L_a), the reach the moment grows with
            let reach = l_boom * self.q[1].cos() + l_arm * (self.q[1] + self.q[2]).cos();
            let rho = (reach / (l_boom + l_arm)).clamp(0.0, 1.0);
            target[1] *= if target[1] > 0.0 { 1.0 - beta * rho } else { 1.0 + beta * rho };
        }
        if self.pump_flow_l_min > 0.0 {
            // Σ_j Q_j |v*_j| / v_max_j against the supply
            let draw: f64 = (0..N_JOINTS)
                .map(|j| {
                    let (pos, neg) = self.v_max[j];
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

    /// Sub-step length h, s.
    pub fn substep_s(&self) -> f64 {
        self.h
    }
}

/// The valve curve: a command's opening beyond the deadband, (|u| - δ)/(1 - δ) ∈ [0, 1], to
/// its fraction of full speed, opening^k (k = 1 takes no power: the linear valve is exact).
pub fn valve_curve(opening: f64, k: f64) -> f64 {
    if k == 1.0 { opening } else { opening.powf(k) }
}

/// The opening that gives `speed_fraction` of full speed: the inverse of `valve_curve`.
pub fn valve_opening(speed_fraction: f64, k: f64) -> f64 {
    if k == 1.0 { speed_fraction } else { speed_fraction.powf(1.0 / k) }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.05;

    /// A restored state whose line position is past its end, or with a NaN, is refused
    /// before it is stepped (it would index out of bounds or spread the NaN).
    #[test]
    fn restored_states_are_checked() {
        let (h, ..) = setup();
        assert_eq!(h.invalid(), None);
        let edit = |key: &str, v: serde_json::Value| {
            let mut j = serde_json::to_value(&h).unwrap();
            j[key] = v;
            serde_json::from_value::<Hydraulics>(j).unwrap()
        };
        assert!(edit("head", 10_000.into()).invalid().unwrap().contains("position"));
        assert!(edit("h", (-1.0).into()).invalid().is_some());
        let mut nan = h.clone();
        nan.v[2] = f64::NAN;
        assert!(nan.invalid().unwrap().contains("not finite"));
    }

    fn setup() -> (Hydraulics, ActuatorParams, ExcavatorParams) {
        let exc = ExcavatorParams::default();
        let act = ActuatorParams::default();
        let mut h = Hydraulics::new(&exc, &act, DT);
        h.reset([0.0, 0.0, -1.5, 0.0]);
        (h, act, exc)
    }

    /// Step the arm channel (index 2) one sub-step at a time to check the timing precisely.
    #[test]
    fn step_response_dead_time_then_first_order_lag() {
        let (mut h, act, exc) = setup();
        let sub = h.substep_s();
        let n_dead = (act.dead_time_s / sub).round() as usize;
        let n_tau = (act.lag_s / sub).round() as usize;
        let u = [0.0, 0.0, 1.0, 0.0];
        for _ in 0..n_dead {
            h.step(&u, 1);
            assert_eq!(h.v[2], 0.0, "nothing moves during the dead time");
            assert_eq!(h.q[2], -1.5);
        }
        for _ in 0..n_tau {
            h.step(&u, 1);
        }
        let frac = h.v[2] / exc.arm_speed_rad_s;
        assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 1e-9, "63 % after one τ, got {frac}");
        for _ in 0..(20.0 / sub) as usize {
            h.step(&u, 1);
        }
        // the arm has reached its upper stop and is held there
        assert_eq!(h.q[2], exc.arm_max_rad);
        assert_eq!(h.v[2], 0.0);
    }

    #[test]
    fn zero_command_gives_no_drift() {
        let (mut h, _, _) = setup();
        let q0 = h.q;
        for _ in 0..1000 {
            h.step(&[0.0; 4], 10);
        }
        assert_eq!(h.q, q0);
    }

    #[test]
    fn deadband_blocks_small_commands_and_full_command_gives_full_speed() {
        let (h, act, exc) = setup();
        assert_eq!(h.speed_target(1, act.deadband * 0.99), 0.0);
        assert_eq!(h.speed_target(1, -act.deadband), 0.0);
        assert!(h.speed_target(1, act.deadband + 0.01) > 0.0);
        assert_eq!(h.speed_target(1, 1.0), exc.boom_raise_speed_rad_s);
        // boom lowers faster than it raises
        assert_eq!(h.speed_target(1, -1.0), -exc.boom_lower_speed_rad_s);
        assert!(exc.boom_lower_speed_rad_s > exc.boom_raise_speed_rad_s);
        // commands beyond ±1 are clipped
        assert_eq!(h.speed_target(3, 7.0), exc.bucket_speed_rad_s);
    }

    #[test]
    fn saturated_commands_never_leave_the_joint_range() {
        let (mut h, _, exc) = setup();
        for sign in [1.0, -1.0, 1.0] {
            for _ in 0..400 {
                h.step(&[sign; 4], 10);
                for j in 1..4 {
                    let (lo, hi) = exc.joint_range(j).unwrap();
                    assert!(h.q[j] >= lo && h.q[j] <= hi);
                }
                assert!(h.q[0] > -std::f64::consts::PI && h.q[0] <= std::f64::consts::PI);
            }
        }
    }

    /// The sub-step loop (the four joints as one vector loop, the swing's range as ±∞) against
    /// the model written joint by joint: the same angles and speeds bit for bit, over random
    /// commands that drive every joint into its end stops and the swing around the circle.
    #[test]
    fn substeps_agree_with_the_plain_model_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let (mut h, _, exc) = setup();
        let mut plain = h.clone();
        let mut delay: std::collections::VecDeque<[f64; N_JOINTS]> = plain.delay.iter().copied().collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut stops, mut wraps) = (0, 0);
        for k in 0..3000 {
            let u: [f64; N_JOINTS] = std::array::from_fn(|_| rng.random_range(-1.5..1.5));
            let u = if k % 500 < 250 { u.map(|x| x.abs()) } else { u }; // long pushes: end stops
            h.step(&u, 10);
            let target: [f64; N_JOINTS] = std::array::from_fn(|j| plain.speed_target(j, u[j]));
            for _ in 0..10 {
                delay.push_back(target);
                let d = delay.pop_front().expect("a delay of whole sub-steps");
                for (j, d_j) in d.into_iter().enumerate() {
                    plain.v[j] += plain.alpha[j] * (d_j - plain.v[j]);
                    let q = plain.q[j] + plain.v[j] * plain.h;
                    plain.q[j] = match exc.joint_range(j) {
                        None => {
                            wraps += (q.abs() > std::f64::consts::PI) as usize;
                            wrap_angle(q)
                        }
                        Some((lo, hi)) if q <= lo || q >= hi => {
                            plain.v[j] = 0.0;
                            stops += 1;
                            q.clamp(lo, hi)
                        }
                        Some(_) => q,
                    };
                }
            }
            assert_eq!(h.q.map(f64::to_bits), plain.q.map(f64::to_bits), "step {k}");
            assert_eq!(h.v.map(f64::to_bits), plain.v.map(f64::to_bits), "step {k}");
        }
        assert!(stops > 1000 && wraps > 0, "the run exercised {stops} end stops and {wraps} wraps");
    }

    #[test]
    fn steady_speed_matches_limit() {
        let (mut h, _, exc) = setup();
        for _ in 0..100 {
            h.step(&[1.0, 0.0, 0.0, 0.0], 10);
        }
        assert!((h.v[0] - exc.swing_speed_rad_s).abs() < 1e-6);
    }

    /// Steady speeds with a progressive valve (k = 2) and slower arm and bucket motion towards
    /// smaller angles (ratio 0.6): v = ((|u| - δ)/(1 - δ))^k · v_max(direction).
    #[test]
    fn valve_curve_and_direction_asymmetry_set_the_steady_speeds() {
        let exc =
            ExcavatorParams { arm_speed_ratio_negative: 0.6, bucket_speed_ratio_negative: 0.6, ..Default::default() };
        let act = ActuatorParams { valve_exponent: 2.0, ..Default::default() };
        let steady = |u: [f64; N_JOINTS]| {
            let mut h = Hydraulics::new(&exc, &act, DT);
            h.reset([0.0, 0.0, -1.5, -0.3]);
            for _ in 0..80 {
                h.step(&u, 10); // 4 s: past the dead time and 12 swing lags, before the end stops
            }
            h.v
        };
        let ramp = |u: f64| ((u - act.deadband) / (1.0 - act.deadband)).powi(2);
        let v = steady([0.5, 0.0, 0.5, 0.5]);
        assert!((v[0] - ramp(0.5) * exc.swing_speed_rad_s).abs() < 1e-5, "{v:?}");
        assert!((v[2] - ramp(0.5) * exc.arm_speed_rad_s).abs() < 1e-5, "{v:?}");
        let v = steady([0.0, 0.0, -0.5, -0.5]);
        assert!((v[2] + 0.6 * ramp(0.5) * exc.arm_speed_rad_s).abs() < 1e-5, "{v:?}");
        assert!((v[3] + 0.6 * ramp(0.5) * exc.bucket_speed_rad_s).abs() < 1e-5, "{v:?}");
        // full command still gives full speed; the deadband still gives none
        let v = steady([1.0, 0.0, 0.04, 0.0]);
        assert!((v[0] - exc.swing_speed_rad_s).abs() < 1e-5 && v[2] == 0.0, "{v:?}");
    }

    /// With every new effect at its neutral value (valve exponent 1, speed ratios 1, no pump
    /// limit whatever the joints' flows, no load dependence) the machine steps bit for bit as
    /// without the keys, for any commands.
    #[test]
    fn neutral_effects_are_bit_identical() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let base = ExcavatorParams::default();
        let neutral =
            ExcavatorParams { arm_speed_ratio_negative: 1.0, bucket_speed_ratio_negative: 1.0, ..base.clone() };
        let act = ActuatorParams::default();
        let (mut a, mut b) = (
            Hydraulics::new(&base, &act, DT),
            Hydraulics::new(
                &neutral,
                &ActuatorParams {
                    valve_exponent: 1.0,
                    pump_flow_l_min: 0.0,
                    boom_load_factor: 0.0,
                    joint_flow_l_min: [1.0; N_JOINTS],
                    ..act.clone()
                },
                DT,
            ),
        );
        a.reset([0.0, 0.0, -1.5, 0.0]);
        b.reset([0.0, 0.0, -1.5, 0.0]);
        for _ in 0..500 {
            let u: [f64; N_JOINTS] = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
            a.step(&u, 10);
            b.step(&u, 10);
            assert_eq!((a.q, a.v), (b.q, b.v));
            for j in 0..N_JOINTS {
                let x = rng.random_range(-1.0..=1.0);
                assert_eq!(a.speed_target(j, x).to_bits(), b.speed_target(j, x).to_bits());
            }
        }
    }

    /// Flow sharing: one joint at full speed draws less than the pump gives and moves as with
    /// no limit; boom and arm together draw 820 of 500 L/min and both move at 500/820 of
    /// their unlimited speeds all along the response (the lag is linear).
    #[test]
    fn flow_sharing_slows_the_joints_together() {
        let exc = ExcavatorParams::default();
        let speeds = |pump: f64, u: [f64; N_JOINTS]| {
            let act = ActuatorParams { pump_flow_l_min: pump, ..Default::default() };
            let mut h = Hydraulics::new(&exc, &act, DT);
            h.reset([0.0, -0.3, -2.2, -0.3]);
            (0..20)
                .map(|_| {
                    h.step(&u, 10);
                    h.v
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(speeds(500.0, [0.0, 1.0, 0.0, 0.0]), speeds(0.0, [0.0, 1.0, 0.0, 0.0]));
        let share = 500.0 / 820.0;
        let both = [0.0, 1.0, 1.0, 0.0];
        for (v, free) in speeds(500.0, both).iter().zip(speeds(0.0, both)) {
            for j in [1, 2] {
                assert!((v[j] - share * free[j]).abs() <= 1e-12 * free[j].abs(), "{v:?} vs {free:?}");
            }
        }
        assert!(speeds(0.0, both)[19][1] > 0.47, "the free boom is near its speed limit");
    }

    /// Load dependence: with the arm out horizontally (ρ near 1) the boom raises 20 % slower
    /// and lowers 20 % faster; folded in (ρ = 0.28 here) by less.
    #[test]
    fn boom_speed_depends_on_the_reach() {
        let exc = ExcavatorParams::default();
        let act = ActuatorParams { boom_load_factor: 0.2, dead_time_s: 0.0, lag_s: 0.0, ..Default::default() };
        let first_speed = |q: [f64; N_JOINTS], u: f64| {
            let mut h = Hydraulics::new(&exc, &act, DT);
            h.reset(q);
            h.step(&[0.0, u, 0.0, 0.0], 1);
            h.v[1]
        };
        let out = [0.0, 0.0, -0.7, 0.0]; // ρ = (5.7 + 2.9 cos 0.7) / 8.6
        let rho = (5.7 + 2.9 * 0.7f64.cos()) / 8.6;
        assert!((first_speed(out, 1.0) - (1.0 - 0.2 * rho) * exc.boom_raise_speed_rad_s).abs() < 1e-12);
        assert!((first_speed(out, -1.0) + (1.0 + 0.2 * rho) * exc.boom_lower_speed_rad_s).abs() < 1e-12);
        let folded = [0.0, 1.0, -2.6, 0.0];
        assert!(first_speed(folded, 1.0) > first_speed(out, 1.0));
    }
}
