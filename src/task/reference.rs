//! The model-based reference: analytic IK with the bucket vertical, feed-forward of the path's
//! joint speeds and P feedback, both previewed by P_j = T_d + τ_j (dead time + lag) with a
//! Smith-style prediction of where the joint will come to rest:
//!
//! ```text
//! q_pred = q + v·τ_j + Σ_{commands still in the pipeline of dead time + sensor delay} v_cmd·dt
//! q̇_cmd  = q̇_des(t + P_j) + K·(q_des(t + P_j) - q_pred)
//! ```
//!
//! q̇_cmd is inverted through the model's speed limits and deadband into a valve command. It
//! is what `eval --controller ik` drives with and what a residual policy (`env.residual`)
//! corrects.

use crate::sim::actuator::valve_opening;
use crate::sim::kinematics::wrap_angle;
use crate::sim::{Excavator, N_JOINTS, Reading};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Position gain K of the reference, 1/s (`eval.ik_gain_per_s`'s default).
pub const GAIN_PER_S: f64 = 2.5;

/// The path points the reference reads: P̂ at t + P_swing, one step later, at t + P_arm and one
/// step later (swing lag for the swing, the common lag for the others).
pub type Plan = [Vector3<f64>; 4];

/// Preview times of a `Plan` from the target's time t, s: T_d + τ_swing, + dt, T_d + τ, + dt.
pub fn plan_times(m: &Excavator) -> [f64; 4] {
    let (a, dt) = (&m.actuator, m.control_dt_s);
    let (s, o) = (a.dead_time_s + a.swing_lag_s, a.dead_time_s + a.lag_s);
    [s, s + dt, o, o + dt]
}

/// The reference's memory: the speed commands still in the dead-time pipeline.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Reference {
    /// Position gain K, 1/s.
    pub gain_per_s: f64,
    /// Speed commands of the last dead-time steps (rad/s), newest last.
    pipeline: Vec<[f64; N_JOINTS]>,
}

impl Reference {
    pub fn new(gain_per_s: f64) -> Self {
        Self { gain_per_s, pipeline: Vec::new() }
    }

    pub fn reset(&mut self) {
        self.pipeline.clear();
    }

    /// Valve commands u ∈ [-1, 1] for model `m` read as `r`, towards `plan`.
    pub fn commands(&self, m: &Excavator, r: &Reading, plan: &Plan) -> [f64; N_JOINTS] {
        let (dt, act) = (m.control_dt_s, &m.actuator);
        let (q, v) = (r.q, r.qdot);
        let ik = |p: &Vector3<f64>| m.params.inverse_vertical(p).unwrap_or(q);
        // two IK pairs per step, not one per joint
        let (swing, arm) = ((ik(&plan[0]), ik(&plan[1])), (ik(&plan[2]), ik(&plan[3])));
        let db = act.deadband;
        std::array::from_fn(|j| {
            let (lag, (q_a, q_b)) = if j == 0 { (act.swing_lag_s, swing) } else { (act.lag_s, arm) };
            let in_pipeline: f64 = self.pipeline.iter().map(|c| c[j]).sum::<f64>() * dt;
            let q_pred = q[j] + v[j] * lag + in_pipeline;
            let ff = wrap_angle(q_b[j] - q_a[j]) / dt;
            let qdot = ff + self.gain_per_s * wrap_angle(q_a[j] - q_pred);
            // invert u → speed: the speed target is sign(u)((|u| - δ)/(1 - δ))^k·v_max
            let v_max = if qdot >= 0.0 { m.speed_target(j, 1.0) } else { -m.speed_target(j, -1.0) };
            let mag = (qdot.abs() / v_max).min(1.0);
            let mag = valve_opening(mag, act.valve_exponent);
            // below 1 mrad/s stay inside the deadband: no hunting around the target
            if qdot.abs() < 1e-3 { 0.0 } else { qdot.signum() * (db + (1.0 - db) * mag) }
        })
    }

    /// Remember the valve commands `u` sent (as model `m` turns them into speeds): the
    /// readings are `delay_steps` old, so the commands of that time are in flight too.
    pub fn push(&mut self, m: &Excavator, delay_steps: usize, u: &[f64; N_JOINTS]) {
        let n_dead = (m.actuator.dead_time_s / m.control_dt_s).round() as usize + delay_steps;
        if n_dead > 0 {
            if self.pipeline.len() == n_dead {
                self.pipeline.remove(0);
            }
            self.pipeline.push(std::array::from_fn(|j| m.speed_target(j, u[j])));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ActuatorParams, ExcavatorParams};

    /// At rest on the path with no dead time, q̇_cmd is the feed-forward alone: the command
    /// inverts the valve curve exactly, the progressive one (k = 1.6) as the linear one.
    #[test]
    fn commands_give_the_speeds_asked_through_the_valve_curve() {
        for k in [1.0, 1.6] {
            let act = ActuatorParams { dead_time_s: 0.0, valve_exponent: k, ..Default::default() };
            let mut m = Excavator::new(ExcavatorParams::default(), act, 0.05);
            let p = Vector3::new(6.0, 1.0, 0.5);
            let q = m.params.inverse_vertical(&p).unwrap();
            m.reset(q);
            let next = p + Vector3::new(-0.01, 0.01, 0.005);
            let u = Reference::new(GAIN_PER_S).commands(&m, &Reading::of(&m), &[p, next, p, next]);
            let q_next = m.params.inverse_vertical(&next).unwrap();
            for j in 0..N_JOINTS {
                let want = wrap_angle(q_next[j] - q[j]) / m.control_dt_s;
                let got = m.speed_target(j, u[j]);
                assert!((got - want).abs() < 1e-9 * want.abs().max(1.0), "k {k} joint {j}: {got} vs {want}");
            }
        }
    }
}
