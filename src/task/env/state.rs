//! What a checkpoint saves of the env: its state variables (`EnvState`), never its structs;
//! what follows from the config or from the state is rebuilt on load.

use super::{Episode, ExcavatorEnv, Plan};
use crate::error::Error;
use crate::limits::Bad;
use crate::sim::{ActuatorParams, Excavator, ExcavatorParams, Motion, N_JOINTS, SensorState};
use crate::tensors::{Loaded, State, TensorBag};
use serde::{Deserialize, Serialize};

/// What the env holds beyond its config, saved as JSON metadata `{prefix}`: the episode's
/// machine where it was drawn, the motion of the machine and its sensors, the `Episode`,
/// and the residual reference's commands in flight and path points. The term errors, the reward and a_ref are recomputed from them.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvState {
    /// The training episode's machine as drawn (`randomize`), none without randomisation.
    drawn: Option<(ExcavatorParams, ActuatorParams)>,
    motion: Motion,
    sensors: SensorState,
    episode: Episode,
    /// The reference's speed commands in flight and the path points it reads next.
    residual: Option<(Vec<[f64; N_JOINTS]>, Plan)>,
}

impl ExcavatorEnv {
    /// Continue from `s`, saved by an env of the same config; why not, if it cannot.
    fn restore(&mut self, s: EnvState) -> Result<(), String> {
        let dt = self.params.control_dt_s;
        self.machine = match s.drawn {
            None if self.randomize.is_off() => self.nominal.plant(dt),
            Some((e, mut a)) if !self.randomize.is_off() => {
                // a drawn machine's learned actuator is the config's (saved by its path)
                a.learned.clone_from(&self.nominal.actuator.learned);
                e.check()
                    .and_then(|()| a.check())
                    .map_err(|Bad(key, why)| format!("the drawn machine's {key} {why}"))?;
                Excavator::new(e, a, dt)
            }
            _ => return Err("a drawn machine where the config's [randomize] draws none, or none where it does".into()),
        };
        self.machine.set_motion(&s.motion)?;
        self.sensors.set_state(&s.sensors, dt)?;
        let ep = s.episode;
        if ep.past.len() != self.ep.past.len() || s.residual.is_some() != self.residual.is_some() {
            return Err("past commands or a residual reference the config does not have".into());
        }
        if let Some(m) = self.episode_model() {
            self.residual.as_mut().expect("an episode model").model = m;
        }
        // an episode's drawn reference may look further ahead than the configured one
        let n_ahead = self.ahead_steps();
        if ep.ahead.as_ref().is_some_and(|(_, q)| q.len() > n_ahead + 1) {
            return Err("more previewed targets than the config looks ahead".into());
        }
        let finite = |x: &[f64]| x.iter().all(|v| v.is_finite());
        if !(finite(&ep.action) && ep.past.iter().all(|p| finite(p)) && finite(ep.preview.as_slice())) {
            return Err("a command or a previewed target that is not finite".into());
        }
        if let (Some(r), Some((in_flight, plan))) = (&mut self.residual, s.residual) {
            r.reference.set_in_flight(&in_flight, &r.model, dt)?;
            r.plan = plan;
        }
        self.ep = ep;
        self.ik.clear();
        self.update_terms();
        self.update_reference();
        Ok(())
    }
}

impl State for ExcavatorEnv {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        let m = &self.machine;
        let s = EnvState {
            drawn: (!self.randomize.is_off()).then(|| (m.params.clone(), m.actuator.clone())),
            motion: m.motion(),
            sensors: self.sensors.state(),
            episode: self.ep.clone(),
            residual: self.residual.as_ref().map(|r| (r.reference.in_flight().to_vec(), r.plan)),
        };
        bag.put_json(prefix, &s);
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        let s: EnvState = f.json(prefix)?;
        self.restore(s).map_err(|why| f.content_err(format!("the saved environment cannot be resumed: {why}")))
    }
}
