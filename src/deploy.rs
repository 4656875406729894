//! A controller (a policy or the IK reference) driving a machine from its readings (`act
//! --traj`): one reading in per control period (time, joint angles, optionally the tip), the
//! valve commands out. The observation
//! is built here as `eval` builds it, from the readings, the commands sent and the path, in
//! `eval`'s timing: the first reading at rest starts the settle phase holding the path's
//! first point, and the path ends after its last command.

use crate::config::Config;
use crate::error::Error;
use crate::eval::{self, Controller};
use crate::ident::log::MAX_JITTER;
use crate::sim::{Machine, N_JOINTS, SensorParams, kinematics::JOINT_NAMES};
use crate::task::env::{ExcavatorEnv, Speeds};
use crate::task::obs::FeatureId;
use crate::task::traj::Trajectory;
use nalgebra::Vector3;
use std::ops::Range;

/// One reading: time, s; joint angles, rad; the tip, m, where the machine reads it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MachineReading {
    pub t_s: f64,
    pub q: [f64; N_JOINTS],
    pub tip: Option<Vector3<f64>>,
}

pub struct Deployment {
    env: ExcavatorEnv,
    controller: Box<dyn Controller>,
    traj: Trajectory,
    obs: Vec<f32>,
    /// The rollout's steps (`eval::rollout_steps`), the step of the next command and the
    /// last one's action.
    steps: Range<i64>,
    k: i64,
    last: Option<[f32; N_JOINTS]>,
    /// The first reading's time, s.
    t0_s: f64,
}

/// How far past the assumed machine's range a read joint may be, rad (an identified range is
/// approximate): beyond it a reading is not one of this machine (or not in radians).
const RANGE_SLACK_RAD: f64 = 0.2;

impl Deployment {
    /// `controller` with `cfg`'s settings (a policy's: those it was trained with), assuming
    /// `assumed` (its geometry also gives the tip where the readings do not), along `traj`;
    /// refused when it reads what a machine does not give.
    pub fn new(
        cfg: &Config,
        controller: Box<dyn Controller>,
        assumed: Machine,
        traj: Trajectory,
    ) -> Result<Self, Error> {
        // the lag state no reading gives: what `joint_speeds` shows and the reference predicts with
        let reads_speeds = cfg.env.obs.has(FeatureId::JOINT_SPEEDS) || cfg.env.residual;
        if reads_speeds && cfg.env.speeds == Speeds::State {
            return Err(Error::Input(
                "the model was trained on the actuators' lag state (env.speeds = \"state\"), which no reading \
                 gives; a model for a machine from its readings is trained with env.speeds = \"readings\""
                    .into(),
            ));
        }
        let mut cfg = cfg.clone();
        // the readings come as the machine gives them: no simulated noise or delay on top
        cfg.set_machine(Machine { sensor: SensorParams::default(), ..assumed.clone() });
        let mut env = crate::setup::env(&cfg);
        env.assume(Machine { sensor: SensorParams::default(), ..assumed });
        let obs = vec![0.0; cfg.env.obs.obs_dim()];
        let steps = eval::rollout_steps(&traj, &cfg.eval, cfg.env.control_dt_s);
        let mut controller = controller;
        controller.reset();
        Ok(Self { env, controller, traj, obs, k: steps.start, steps, last: None, t0_s: 0.0 })
    }

    /// The valve commands in [-1, 1] (swing, boom, arm, bucket) to hold from reading `r` until
    /// the next; none once the path has ended. Refused: a reading off the control period's grid
    /// by more than a logger's jitter (`Error::Input`), an action that is not finite
    /// (`Error::NonFinite`).
    pub fn commands(&mut self, r: &MachineReading) -> Result<Option<[f64; N_JOINTS]>, Error> {
        if self.k >= self.steps.end {
            return Ok(None);
        }
        let exc = &self.env.assumed().excavator;
        let outside = |(j, &q): (usize, &f64)| {
            let (lo, hi) = exc.joint_range(j)?;
            (!(lo - RANGE_SLACK_RAD..=hi + RANGE_SLACK_RAD).contains(&q)).then_some((j, q, lo, hi))
        };
        if let Some((j, q, lo, hi)) = r.q.iter().enumerate().find_map(outside) {
            return Err(Error::Input(format!(
                "{} at {q} rad, outside its range {lo:.3}..{hi:.3} rad (in degrees?)",
                JOINT_NAMES[j]
            )));
        }
        let dt = self.env.params.control_dt_s;
        match self.last {
            None => {
                self.t0_s = r.t_s;
                self.env.reset_read(r.q, r.tip, self.traj.at(0.0), &mut self.obs);
            }
            Some(action) => {
                let periods = (r.t_s - self.t0_s) / dt;
                let want = (self.k - self.steps.start) as f64;
                if (periods - want).abs() > MAX_JITTER {
                    return Err(Error::Input(format!(
                        "a reading at t_s {} is {periods:.2} control periods after the first, expected {want} \
                         (one reading per period of {dt} s)",
                        r.t_s
                    )));
                }
                // as `eval::rollout`: the target at the end of the step just sent, the path ahead
                let traj = &self.traj;
                let (t_next, target, vel) = eval::step_end(traj, self.k - 1, dt);
                self.env.set_ahead(&|s| traj.at(t_next + s));
                self.env.step_read(&action, (r.q, r.tip), (target, vel), &mut self.obs);
            }
        }
        let a = self.controller.act(&self.env, &self.obs, &self.traj, self.k as f64 * dt);
        if !a.iter().all(|a| a.is_finite()) {
            return Err(Error::NonFinite(
                "the policy's action is not finite (a reading far outside the observation's scale)".into(),
            ));
        }
        self.last = Some(a);
        self.k += 1;
        Ok(Some(self.env.commands_for(&a).1))
    }
}
