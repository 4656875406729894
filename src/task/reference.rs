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

use crate::sim::kinematics::wrap_angle;
use crate::sim::{Machine, N_JOINTS, Reading};
use nalgebra::Vector3;

/// Position gain K of the reference, 1/s (`eval.ik_gain_per_s`'s default).
pub const GAIN_PER_S: f64 = 2.5;

/// The path points the reference reads, per joint: P̂ at t + P_j and one step later.
pub type Plan = [[Vector3<f64>; 2]; N_JOINTS];

/// Preview times of a `Plan` from the target's time t, s: T_d,j + τ_j and + dt.
pub fn plan_times(m: &Machine, dt: f64) -> [[f64; 2]; N_JOINTS] {
    std::array::from_fn(|j| {
        let p = m.preview_s(j);
        [p, p + dt]
    })
}

/// The reference's memory: the speed commands still in the dead-time pipeline.
#[derive(Clone, Debug, Default)]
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

    /// The speed commands in the pipeline, oldest first (what a checkpoint saves).
    pub fn in_flight(&self) -> &[[f64; N_JOINTS]] {
        &self.pipeline
    }

    /// Continue with `in_flight` in the pipeline of model `m` stepped every `dt` s; why not,
    /// if it cannot (more than its dead time and delay hold, a value not finite).
    pub fn set_in_flight(&mut self, in_flight: &[[f64; N_JOINTS]], m: &Machine, dt: f64) -> Result<(), String> {
        let n_dead = (0..N_JOINTS).map(|j| m.in_flight_steps(j, dt)).max().unwrap_or(0);
        if in_flight.len() > n_dead {
            return Err(format!("{} reference commands in flight, more than the model's {n_dead}", in_flight.len()));
        }
        if !in_flight.iter().flatten().all(|v| v.is_finite()) {
            return Err("a reference command that is not finite".into());
        }
        self.pipeline = in_flight.to_vec();
        Ok(())
    }

    /// Valve commands u ∈ [-1, 1] for model `m` stepped every `dt` s, read as `r`, towards `plan`.
    pub fn commands(&self, m: &Machine, dt: f64, r: &Reading, plan: &Plan) -> [f64; N_JOINTS] {
        let act = &m.actuator;
        let (q, v) = (r.q, r.qdot);
        let ik = |p: &Vector3<f64>| m.excavator.inverse_vertical(p).unwrap_or(q);
        // one IK pair per distinct preview (two when boom, arm and bucket share theirs)
        let mut sol = [([0.0; N_JOINTS], [0.0; N_JOINTS]); N_JOINTS];
        for j in 0..N_JOINTS {
            sol[j] = if j > 0 && plan[j] == plan[j - 1] { sol[j - 1] } else { (ik(&plan[j][0]), ik(&plan[j][1])) };
        }
        let len = self.pipeline.len();
        std::array::from_fn(|j| {
            let (lag, (q_a, q_b)) = (act.lag(j), sol[j]);
            let own = &self.pipeline[len - len.min(m.in_flight_steps(j, dt))..];
            let in_pipeline: f64 = own.iter().map(|c| c[j]).sum::<f64>() * dt;
            let q_pred = q[j] + v[j] * lag + in_pipeline;
            let ff = wrap_angle(q_b[j] - q_a[j]) / dt;
            let qdot = ff + self.gain_per_s * wrap_angle(q_a[j] - q_pred);
            // invert u → speed through the valve curve of the direction and the boom's load at
            // the reading: v* = sign(u)·fraction(|u|)·v_max·(1 ∓ βρ)
            let v_full = if qdot >= 0.0 { m.speed_target(j, 1.0) } else { -m.speed_target(j, -1.0) };
            let v_max = v_full * act.load_factor(j, qdot >= 0.0, (m.excavator.boom_m, m.excavator.arm_m), &q);
            let frac = (qdot.abs() / v_max).min(1.0);
            // below 1 mrad/s stay inside the deadband: no hunting around the target
            if qdot.abs() < 1e-3 { 0.0 } else { qdot.signum() * act.valve(j, qdot >= 0.0).command(frac) }
        })
    }

    /// Remember the valve commands `u` sent, as model `m` turns them into speeds at the
    /// reading `q` (the boom's load, the pump's share): the readings are `m.sensor.delay_s`
    /// old, so the commands of that time are in flight too.
    pub fn push(&mut self, m: &Machine, dt: f64, u: &[f64; N_JOINTS], q: &[f64; N_JOINTS]) {
        let n_dead = (0..N_JOINTS).map(|j| m.in_flight_steps(j, dt)).max().unwrap_or(0);
        if n_dead > 0 {
            if self.pipeline.len() == n_dead {
                self.pipeline.remove(0);
            }
            self.pipeline.push(m.speed_targets(u, q));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ActuatorParams, Excavator};

    /// At rest on the path with no dead time, q̇_cmd is the feed-forward alone: the command
    /// inverts the valve curve exactly, the progressive one (k = 1.6) as the linear one, and
    /// the boom's load where it has one (β = 0.2).
    #[test]
    fn commands_give_the_speeds_asked_through_the_valve_curve() {
        for (k, beta) in [(1.0, 0.0), (1.6, 0.0), (1.0, 0.2)] {
            let act = ActuatorParams {
                dead_time_s: 0.0.into(),
                valve_exponent: k,
                boom_load_factor: beta,
                ..Default::default()
            };
            let model = Machine { actuator: act, ..Default::default() };
            let mut m: Excavator = model.plant(0.05);
            let p = Vector3::new(6.0, 1.0, 0.5);
            let q = m.params.inverse_vertical(&p).unwrap();
            m.reset(q);
            let next = p + Vector3::new(-0.01, 0.01, 0.005);
            let u = Reference::new(GAIN_PER_S).commands(&model, 0.05, &Reading::of(&m), &[[p, next]; N_JOINTS]);
            let q_next = m.params.inverse_vertical(&next).unwrap();
            for j in 0..N_JOINTS {
                let want = wrap_angle(q_next[j] - q[j]) / m.control_dt_s;
                let got = model.speed_targets(&u, &q)[j];
                assert!((got - want).abs() < 1e-9 * want.abs().max(1.0), "k {k} joint {j}: {got} vs {want}");
            }
        }
    }
}
