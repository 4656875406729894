//! The machine: kinematics plus one hydraulic channel per joint, stepped at the control rate.

use super::actuator::{ActuatorParams, Hydraulics};
use super::kinematics::{ExcavatorParams, N_JOINTS, Pose};
use serde::{Deserialize, Serialize};

/// A simulated excavator. Knows nothing of targets, rewards or learning.
#[derive(Clone, Debug)]
pub struct Excavator {
    pub params: ExcavatorParams,
    pub actuator: ActuatorParams,
    hyd: Hydraulics,
    /// Control period, s.
    pub control_dt_s: f64,
    /// Last commands applied, normalised [-1, 1] (the paper's U).
    pub u: [f64; N_JOINTS],
    pose: Pose,
}

/// What a machine in motion holds beyond its parameters (what a checkpoint saves): the last
/// commands, the joints' angles and speeds, and the speed targets still in the dead time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    pub u: [f64; N_JOINTS],
    pub q: [f64; N_JOINTS],
    pub qdot: [f64; N_JOINTS],
    /// One per sub-step of the longest dead time, oldest first.
    pub in_flight: Vec<[f64; N_JOINTS]>,
}

impl Excavator {
    pub fn motion(&self) -> Motion {
        Motion { u: self.u, q: self.hyd.q, qdot: self.hyd.v, in_flight: self.hyd.in_flight() }
    }

    /// Continue from `m`, saved of a machine with these parameters; why not, if it cannot (a
    /// dead-time line of another length, a value not finite or out of range).
    pub fn set_motion(&mut self, m: &Motion) -> Result<(), String> {
        if !m.u.iter().all(|u| u.is_finite() && u.abs() <= 1.0) {
            return Err("a command that is not finite or outside [-1, 1]".into());
        }
        self.hyd.set_state(m.q, m.qdot, &m.in_flight)?;
        self.u = m.u;
        self.pose = self.params.forward(&self.hyd.q);
        Ok(())
    }

    pub fn new(params: ExcavatorParams, actuator: ActuatorParams, control_dt_s: f64) -> Self {
        let hyd = Hydraulics::new(&params, &actuator, control_dt_s);
        let pose = params.forward(&hyd.q);
        Self { params, actuator, hyd, control_dt_s, u: [0.0; N_JOINTS], pose }
    }

    /// Place the machine at rest at joint angles `q`, rad.
    pub fn reset(&mut self, q: [f64; N_JOINTS]) {
        self.hyd.reset(q);
        self.u = [0.0; N_JOINTS];
        self.pose = self.params.forward(&self.hyd.q);
    }

    /// Move the joints to `q`, rad, keeping the channels' state (speeds, commands in flight):
    /// a free run restarted from a reading.
    pub fn place(&mut self, q: [f64; N_JOINTS]) {
        self.hyd.q = q;
        self.hyd.q[0] = super::kinematics::wrap_angle(q[0]);
        self.pose = self.params.forward(&self.hyd.q);
    }

    /// Apply the commands for one control period.
    pub fn step(&mut self, u: &[f64; N_JOINTS]) {
        self.u = u.map(|x| x.clamp(-1.0, 1.0));
        self.hyd.step(&self.u, self.actuator.substeps);
        self.pose = self.params.forward(&self.hyd.q);
    }

    /// Joint angles, rad.
    pub fn q(&self) -> &[f64; N_JOINTS] {
        &self.hyd.q
    }

    /// Joint speeds, rad/s.
    pub fn qdot(&self) -> &[f64; N_JOINTS] {
        &self.hyd.v
    }

    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Speed target (after deadband and limits) a command would give on joint `j`, rad/s.
    pub fn speed_target(&self, j: usize, u: f64) -> f64 {
        self.hyd.speed_target(j, u)
    }
}
