//! The model-based reference controller (`eval --controller ik`): what a policy is compared
//! against, and the floor of Table I when the model is right.

use super::Controller;
use crate::sim::{Excavator, N_JOINTS, SensorParams};
use crate::task::env::ExcavatorEnv;
use crate::task::reference::Reference;
use crate::task::traj::Trajectory;

/// The reference of `task::reference` driving the machine along a path it sees ahead
/// (preview), through the same commands as a policy.
///
/// It is designed on a model of the machine: the plant itself (`new`, the truth handed over)
/// or another machine (`with_model`: geometry, dead time, lags, deadband, speed limits and sensor delay
/// as assumed). Either way it reads the joint angles and speeds through the plant's sensors
/// (`[sensor]`: noise, delay), as a policy does.
pub struct IkController {
    reference: Reference,
    /// The machine it was designed on and the sensors it assumes; `None`: the plant's.
    model: Option<(Excavator, SensorParams)>,
}

impl IkController {
    pub fn new(gain_per_s: f64) -> Self {
        Self { reference: Reference::new(gain_per_s), model: None }
    }

    pub fn with_model(gain_per_s: f64, model: Excavator, sensors: SensorParams) -> Self {
        Self { model: Some((model, sensors)), ..Self::new(gain_per_s) }
    }
}

impl Controller for IkController {
    fn reset(&mut self) {
        self.reference.reset();
    }

    fn act(&mut self, env: &ExcavatorEnv, _obs: &[f32], traj: &Trajectory, t_s: f64) -> [f32; N_JOINTS] {
        let plant = env.machine();
        let (m, sensors) = self.model.as_ref().map_or((plant, env.sensor_params()), |(m, s)| (m, s));
        let (dt, act) = (m.control_dt_s, &m.actuator);
        let at = |lag: f64| t_s + act.dead_time_s + lag;
        let (ts, ta) = (at(act.swing_lag_s), at(act.lag_s));
        let plan = [traj.at(ts), traj.at(ts + dt), traj.at(ta), traj.at(ta + dt)];
        let u = self.reference.commands(m, env.reading(), &plan);
        // in actor units, like a policy's output (saturating at the env's action scale)
        let a: [f64; N_JOINTS] = std::array::from_fn(|j| env.action_for_command(j, u[j]));
        let sent = std::array::from_fn(|j| env.command_for_action(j, a[j]));
        self.reference.push(m, sensors.delay_steps(dt), &sent);
        a.map(|x| x as f32)
    }
}
