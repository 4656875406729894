//! A policy driving a machine from its readings (`act --traj`): one reading in per control
//! period (time, joint angles, optionally the tip), the valve commands out. The observation
//! is built here as `eval` builds it, from the readings, the commands sent and the path, in
//! `eval`'s timing: the first reading at rest starts the settle phase holding the path's
//! first point, and the path ends after its last command.

use crate::config::Config;
use crate::error::Error;
use crate::ident::log::MAX_JITTER;
use crate::nn::{Mlp, Workspace};
use crate::sim::{Machine, N_JOINTS, SensorParams, kinematics::JOINT_NAMES};
use crate::task::env::ExcavatorEnv;
use crate::task::obs::FeatureId;
use crate::task::traj::Trajectory;
use nalgebra::Vector3;

/// One reading: time, s; joint angles, rad; the tip, m, where the machine reads it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MachineReading {
    pub t_s: f64,
    pub q: [f64; N_JOINTS],
    pub tip: Option<Vector3<f64>>,
}

/// The features a machine's readings cannot give: the actuators' lag state (speeds) and the
/// reference's action, which reads it.
const NOT_READ: [(FeatureId, &str); 2] = [
    (FeatureId::JOINT_SPEEDS, "the actuators' lag state, which no reading gives"),
    (FeatureId::REFERENCE_ACTION, "the reference's action, computed from the lag state"),
];

pub struct Deployment {
    env: ExcavatorEnv,
    actor: Mlp,
    ws: Workspace,
    traj: Trajectory,
    obs: Vec<f32>,
    /// The step of the next command (from -n_settle while settling to n_track) and the last
    /// one's action.
    k: i64,
    n_settle: i64,
    n_track: i64,
    last: Option<[f32; N_JOINTS]>,
    /// The first reading's time and the control period, s.
    t0_s: f64,
    dt_s: f64,
    /// The assumed machine's joint ranges, rad: a reading beyond them by more than
    /// `RANGE_SLACK_RAD` is not one of this machine (or not in radians).
    ranges: [Option<(f64, f64)>; N_JOINTS],
}

/// How far past its assumed range a read joint may be, rad (an identified range is approximate).
const RANGE_SLACK_RAD: f64 = 0.2;

impl Deployment {
    /// `actor` trained with `cfg`, assuming `assumed` (its geometry also gives the tip where the
    /// readings do not), along `traj`; refused when the observation reads what a machine does
    /// not give.
    pub fn new(cfg: &Config, actor: Mlp, assumed: Machine, traj: Trajectory) -> Result<Self, Error> {
        if let Some((f, why)) = NOT_READ.iter().find(|(f, _)| cfg.env.obs.has(*f)) {
            return Err(Error::Input(format!(
                "the model's observation holds `{}`: {why}; a model for a machine from its readings observes \
                 without it",
                f.feature().name
            )));
        }
        let mut cfg = cfg.clone();
        // the readings come as the machine gives them: no simulated noise or delay on top
        cfg.set_machine(Machine { sensor: SensorParams::default(), ..assumed.clone() });
        let mut env = crate::setup::env(&cfg);
        env.assume(Machine { sensor: SensorParams::default(), ..assumed });
        let dt_s = cfg.env.control_dt_s;
        let obs = vec![0.0; cfg.env.obs.obs_dim()];
        let (n_settle, n_track) = ((cfg.eval.settle_s / dt_s).round() as i64, (traj.duration_s() / dt_s).ceil() as i64);
        let ws = actor.workspace(1);
        let ranges = std::array::from_fn(|j| env.assumed().excavator.joint_range(j));
        Ok(Self { env, actor, ws, traj, obs, k: -n_settle, n_settle, n_track, last: None, t0_s: 0.0, dt_s, ranges })
    }

    /// The valve commands in [-1, 1] (swing, boom, arm, bucket) to hold from reading `r` until
    /// the next; none once the path has ended. Refused: a reading off the control period's grid
    /// by more than a logger's jitter (`Error::Input`), an action that is not finite
    /// (`Error::NonFinite`).
    pub fn commands(&mut self, r: &MachineReading) -> Result<Option<[f64; N_JOINTS]>, Error> {
        if self.k >= self.n_track {
            return Ok(None);
        }
        for (j, range) in self.ranges.iter().enumerate() {
            if let Some((lo, hi)) =
                range.filter(|(lo, hi)| !(lo - RANGE_SLACK_RAD..=hi + RANGE_SLACK_RAD).contains(&r.q[j]))
            {
                return Err(Error::Input(format!(
                    "{} at {} rad, outside its range {lo:.3}..{hi:.3} rad (in degrees?)",
                    JOINT_NAMES[j], r.q[j]
                )));
            }
        }
        let dt = self.dt_s;
        match self.last {
            None => {
                self.t0_s = r.t_s;
                self.env.reset_read(r.q, r.tip, self.traj.at(0.0), &mut self.obs);
            }
            Some(action) => {
                let periods = (r.t_s - self.t0_s) / dt;
                let want = (self.k + self.n_settle) as f64;
                if (periods - want).abs() > MAX_JITTER {
                    return Err(Error::Input(format!(
                        "a reading at t_s {} is {periods:.2} control periods after the first, expected {want} \
                         (one reading per period of {dt} s)",
                        r.t_s
                    )));
                }
                // as `eval::rollout`: the target at the step's end, its velocity, the path ahead
                let (traj, t) = (&self.traj, self.k as f64 * dt);
                let vel = if t < 0.0 { Vector3::zeros() } else { (traj.at(t + 0.5 * dt) - traj.at(t - 0.5 * dt)) / dt };
                self.env.set_ahead(&|s| traj.at(t + s));
                self.env.step_read(&action, (r.q, r.tip), (traj.at(t), vel), &mut self.obs);
            }
        }
        let a = self.actor.forward_row(&mut self.ws, &self.obs);
        if !a.iter().all(|a| a.is_finite()) {
            return Err(Error::NonFinite(
                "the policy's action is not finite (a reading far outside the observation's scale)".into(),
            ));
        }
        let action = std::array::from_fn(|j| a[j]);
        self.last = Some(action);
        self.k += 1;
        Ok(Some(self.env.commands_for(&action).1))
    }
}
