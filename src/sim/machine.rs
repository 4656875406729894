//! The machine as one value: geometry (`[excavator]`), hydraulics (`[actuator]`) and what is
//! read of it (`[sensor]`). The plant a run simulates and the model a controller assumes (IK,
//! the residual's reference, the action map, the observation's IK view) are both a `Machine`;
//! a config, a machine file and an identified file all resolve to one.

use super::N_JOINTS;
use super::actuator::ActuatorParams;
use super::excavator::Excavator;
use super::kinematics::ExcavatorParams;
use super::sensor::SensorParams;
use crate::limits::Bad;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Machine {
    pub excavator: ExcavatorParams,
    pub actuator: ActuatorParams,
    pub sensor: SensorParams,
}

impl Machine {
    /// The sections' own checks, each key named.
    pub fn check(&self) -> Result<(), Bad> {
        self.excavator.check()?;
        self.actuator.check()?;
        self.sensor.check()
    }

    /// The same machine without a learned actuator model: what a controller assumes (IK, the
    /// residual's reference, the action map) and a base for `identify`.
    pub fn parametric(self) -> Self {
        Self { actuator: ActuatorParams { learned: None, ..self.actuator }, ..self }
    }

    /// The simulated plant at rest at zero angles, stepped every `control_dt_s`.
    pub fn plant(&self, control_dt_s: f64) -> Excavator {
        Excavator::new(self.excavator.clone(), self.actuator.clone(), control_dt_s)
    }

    /// Speed target v* of command `u` on joint `j` (deadband, valve curve, speed limit), rad/s:
    /// the plant's `Excavator::speed_target`, bit for bit.
    pub fn speed_target(&self, j: usize, u: f64) -> f64 {
        self.actuator.speed_target(j, u, self.excavator.speed_limits(j))
    }

    /// The speed targets of commands `u` at angles `q`, the boom's load and the pump's share
    /// applied: what the plant's joints head for (`Excavator::step`), rad/s.
    pub fn speed_targets(&self, u: &[f64; N_JOINTS], q: &[f64; N_JOINTS]) -> [f64; N_JOINTS] {
        let e = &self.excavator;
        let v_max = std::array::from_fn(|j| e.speed_limits(j));
        self.actuator.coupled(std::array::from_fn(|j| self.speed_target(j, u[j])), &v_max, (e.boom_m, e.arm_m), q)
    }

    /// Dead time T_d,j plus lag τ_j: how far ahead a command of joint `j` acts, s.
    pub fn preview_s(&self, j: usize) -> f64 {
        self.actuator.dead_time(j) + self.actuator.lag(j)
    }

    /// Joint `j`'s dead-time steps of `control_dt_s` plus the readings' delay: the commands
    /// in flight that a reading does not show yet.
    pub fn in_flight_steps(&self, j: usize, control_dt_s: f64) -> usize {
        (self.actuator.dead_time(j) / control_dt_s).round() as usize + self.sensor.delay_steps(control_dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::N_JOINTS;

    /// The model's speed targets are the plant's, for every joint, direction and valve curve.
    #[test]
    fn speed_targets_are_the_plants() {
        for k in [1.0, 1.6] {
            let m = Machine {
                actuator: ActuatorParams { valve_exponent: k, deadband: 0.08.into(), ..Default::default() },
                excavator: ExcavatorParams { arm_speed_ratio_negative: 0.7, ..Default::default() },
                ..Default::default()
            };
            let plant = m.plant(0.05);
            for j in 0..N_JOINTS {
                for i in -50..=50 {
                    let u = i as f64 / 40.0;
                    assert_eq!(m.speed_target(j, u).to_bits(), plant.speed_target(j, u).to_bits(), "k {k} j {j} u {u}");
                }
            }
        }
    }
}
