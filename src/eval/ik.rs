//! The model-based reference controller (`eval --controller ik`): what a policy is compared
//! against, and the floor of Table I when the model is right.

use super::Controller;
use crate::sim::kinematics::wrap_angle;
use crate::sim::{Excavator, N_JOINTS, SensorParams};
use crate::task::env::ExcavatorEnv;
use crate::task::traj::Trajectory;

/// Model-based reference: analytic IK with the bucket vertical, feed-forward of the path's
/// joint speeds and P feedback, both previewed by P_j = T_d + τ_j (dead time + lag) with a
/// Smith-style prediction of where the joint will come to rest:
///
/// ```text
/// q_pred = q + v·τ_j + Σ_{commands still in the pipeline of dead time + sensor delay} v_cmd·dt
/// q̇_cmd  = q̇_des(t + P_j) + K·(q_des(t + P_j) - q_pred)
/// ```
///
/// It acts only through the same commands as a policy: q̇_cmd is inverted through the speed
/// limits and the deadband. Unlike a policy it sees the path ahead (preview).
///
/// It is designed on a model of the machine: the plant itself (`new`, the truth handed over)
/// or another machine (`with_model`: geometry, dead time, lags, deadband, speed limits and sensor delay
/// as assumed). Either way it reads the joint angles and speeds through the plant's sensors
/// (`[sensor]`: noise, delay), as a policy does.
pub struct IkController {
    pub gain_per_s: f64,
    /// The machine it was designed on and the sensors it assumes; `None`: the plant's.
    model: Option<(Excavator, SensorParams)>,
    /// Speed commands of the last dead-time steps (rad/s), newest last.
    pipeline: Vec<[f64; N_JOINTS]>,
}

impl IkController {
    pub fn new(gain_per_s: f64) -> Self {
        Self { gain_per_s, model: None, pipeline: Vec::new() }
    }

    pub fn with_model(gain_per_s: f64, model: Excavator, sensors: SensorParams) -> Self {
        Self { model: Some((model, sensors)), ..Self::new(gain_per_s) }
    }
}

impl Controller for IkController {
    fn reset(&mut self) {
        self.pipeline.clear();
    }

    fn act(&mut self, env: &ExcavatorEnv, _obs: &[f32], traj: &Trajectory, t_s: f64) -> [f32; N_JOINTS] {
        let plant = env.machine();
        let (m, sensors) = self.model.as_ref().map_or((plant, env.sensor_params()), |(m, s)| (m, s));
        let (dt, act) = (m.control_dt_s, &m.actuator);
        let (q, v) = (env.reading().q, env.reading().qdot); // as the sensors read them
        let ik = |t: f64| m.params.inverse_vertical(&traj.at(t)).unwrap_or(q);
        // the readings are the sensor delay old: the commands of that time are in flight too
        let n_dead = (act.dead_time_s / dt).round() as usize + sensors.delay_steps(dt);
        let db = act.deadband;
        // joint targets at the preview time and one step later, for the swing's lag and the
        // other joints' lag (two IK pairs per step, not one per joint)
        let plan = |lag: f64| {
            let t_p = t_s + act.dead_time_s + lag;
            (ik(t_p), ik(t_p + dt))
        };
        let (swing_plan, arm_plan) = (plan(act.swing_lag_s), plan(act.lag_s));
        let mut qdot_cmd = [0.0; N_JOINTS];
        let u = std::array::from_fn(|j| {
            let (lag, (q_a, q_b)) = if j == 0 { (act.swing_lag_s, swing_plan) } else { (act.lag_s, arm_plan) };
            let in_pipeline: f64 = self.pipeline.iter().map(|c| c[j]).sum::<f64>() * dt;
            let q_pred = q[j] + v[j] * lag + in_pipeline;
            let ff = wrap_angle(q_b[j] - q_a[j]) / dt;
            let qdot = ff + self.gain_per_s * wrap_angle(q_a[j] - q_pred);
            // invert u → speed: the speed target is sign(u)(|u| - δ)/(1 - δ)·v_max
            let v_max = if qdot >= 0.0 { m.speed_target(j, 1.0) } else { -m.speed_target(j, -1.0) };
            let mag = (qdot.abs() / v_max).min(1.0);
            // below 1 mrad/s stay inside the deadband: no hunting around the target
            let u = if qdot.abs() < 1e-3 { 0.0 } else { qdot.signum() * (db + (1.0 - db) * mag) };
            // in actor units, like a policy's output (saturating at the env's action scale)
            let a = env.action_for_command(j, u);
            qdot_cmd[j] = m.speed_target(j, env.command_for_action(j, a));
            a as f32
        });
        if n_dead > 0 {
            if self.pipeline.len() == n_dead {
                self.pipeline.remove(0);
            }
            self.pipeline.push(qdot_cmd);
        }
        u
    }
}
