//! The model-based reference controller (`eval --controller ik`): what a policy is compared
//! against, and the floor of Table I when the model is right.

use super::Controller;
use crate::sim::N_JOINTS;
use crate::task::env::ExcavatorEnv;
use crate::task::reference::Reference;
use crate::task::traj::Trajectory;

/// The reference of `task::reference` driving the machine along a path it sees ahead
/// (preview), through the same commands as a policy.
///
/// It is designed on the machine the env's controller side assumes (`ExcavatorEnv::assumed`:
/// the plant itself unless told otherwise) and reads the joint angles and speeds through the
/// plant's sensors (`[sensor]`: noise, delay; `env.speeds`), as a policy does.
pub struct IkController {
    reference: Reference,
}

impl IkController {
    pub fn new(gain_per_s: f64) -> Self {
        Self { reference: Reference::new(gain_per_s) }
    }
}

impl Controller for IkController {
    fn reset(&mut self) {
        self.reference.reset();
    }

    fn act(&mut self, env: &ExcavatorEnv, _obs: &[f32], traj: &Trajectory, t_s: f64) -> [f32; N_JOINTS] {
        let (m, dt) = (env.assumed(), env.params.control_dt_s);
        let act = &m.actuator;
        let plan = std::array::from_fn(|j| {
            let at = t_s + act.dead_time(j) + act.lag(j);
            [traj.at(at), traj.at(at + dt)]
        });
        let reading = env.reading();
        let u = self.reference.commands(m, dt, &reading, env.params.speeds, &plan);
        // in actor units, like a policy's output (saturating at the env's action scale)
        let a: [f64; N_JOINTS] = std::array::from_fn(|j| env.action_for_command(j, u[j]));
        let sent = std::array::from_fn(|j| env.command_for_action(j, a[j]));
        self.reference.push(m, dt, &sent, &reading.q);
        a.map(|x| x as f32)
    }
}
