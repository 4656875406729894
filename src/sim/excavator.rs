//! The machine: kinematics plus one hydraulic channel per joint, stepped at the control rate.

use super::actuator::{ActuatorParams, Hydraulics};
use super::kinematics::{ExcavatorParams, N_JOINTS, Pose};

/// A simulated excavator. Knows nothing of targets, rewards or learning.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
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

impl Excavator {
    /// A restored machine's checks: why it cannot be stepped, if it cannot
    /// (`Hydraulics::check_restored`).
    pub fn check_restored(&self) -> Result<(), String> {
        let ok = self.control_dt_s > 0.0 && self.control_dt_s.is_finite() && self.u.iter().all(|u| u.is_finite());
        if !ok {
            return Err("its control period or command is not valid".into());
        }
        self.hyd.check_restored()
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
