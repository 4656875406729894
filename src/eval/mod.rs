//! Evaluation along a path: roll out a controller, record every step, score the tracking.
//!
//! The machine starts at rest at a home pose; for `settle_s` the target holds the path's first
//! point (unscored approach), then it moves along the path. The error of a scored step is
//! e_t = ||P̂_t - P_t|| after the step; `rmse_cm` = sqrt(mean e_t²)·100 (the paper's μ_err),
//! `max_err_cm` = max e_t·100.

pub mod ik;
pub mod plot;

pub use ik::IkController;

use crate::error::Error;
use crate::limits::MAX_EVAL_STEPS;
use crate::limits::{Bad, non_negative, positive};
use crate::nn::{Mlp, Workspace};
use crate::sim::N_JOINTS;
use crate::task::env::ExcavatorEnv;
use crate::task::traj::Trajectory;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The `[eval]` config section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalParams {
    /// Unscored approach holding the first point, s.
    pub settle_s: f64,
    /// Tip position of the rest pose every evaluation starts from (bucket vertical), m.
    pub home_tip_m: [f64; 3],
    /// Position gain of the IK reference controller, 1/s.
    pub ik_gain_per_s: f64,
}

impl EvalParams {
    /// The `[eval]` section's own checks (its settling against the control period and its
    /// home against the machine are the config's).
    pub fn check(&self) -> Result<(), Bad> {
        non_negative(self.settle_s, "eval.settle_s")?;
        positive(self.ik_gain_per_s, "eval.ik_gain_per_s")
    }
}

impl Default for EvalParams {
    fn default() -> Self {
        Self { settle_s: 5.0, home_tip_m: [6.0, 0.0, 1.0], ik_gain_per_s: crate::task::reference::GAIN_PER_S }
    }
}

/// One control step of an evaluation (written by `eval --out` as CSV).
#[derive(Clone, Debug, Serialize)]
pub struct StepRecord {
    /// Trajectory time; negative during the settle phase, s.
    pub t_s: f64,
    pub target_x_m: f64,
    pub target_y_m: f64,
    pub target_z_m: f64,
    pub tip_x_m: f64,
    pub tip_y_m: f64,
    pub tip_z_m: f64,
    pub q_swing_rad: f64,
    pub q_boom_rad: f64,
    pub q_arm_rad: f64,
    pub q_bucket_rad: f64,
    pub u_swing: f64,
    pub u_boom: f64,
    pub u_arm: f64,
    pub u_bucket: f64,
    /// The action of this step (actor units, before the valve map): the controller's, or for
    /// a residual policy a_ref + ρ·π (what `act` prints).
    pub action_0: f32,
    pub action_1: f32,
    pub action_2: f32,
    pub action_3: f32,
    pub err_m: f64,
    pub scored: bool,
}

/// Scores of one trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub trajectory: String,
    pub rmse_cm: f64,
    pub max_err_cm: f64,
    pub mean_err_cm: f64,
    /// Trajectory time of the largest error, s.
    pub worst_t_s: f64,
    /// Scored steps.
    pub steps: usize,
}

impl Metrics {
    pub fn from_records(trajectory: &str, rec: &[StepRecord]) -> Self {
        let scored: Vec<&StepRecord> = rec.iter().filter(|r| r.scored).collect();
        let n = scored.len().max(1) as f64;
        let worst = scored.iter().max_by(|a, b| a.err_m.total_cmp(&b.err_m));
        Self {
            trajectory: trajectory.to_string(),
            rmse_cm: (scored.iter().map(|r| r.err_m * r.err_m).sum::<f64>() / n).sqrt() * 100.0,
            max_err_cm: worst.map_or(0.0, |r| r.err_m * 100.0),
            mean_err_cm: scored.iter().map(|r| r.err_m).sum::<f64>() / n * 100.0,
            worst_t_s: worst.map_or(0.0, |r| r.t_s),
            steps: scored.len(),
        }
    }
}

/// Anything that drives the excavator along a path through its normalised commands.
pub trait Controller {
    /// Called once before a rollout.
    fn reset(&mut self) {}
    /// Commands for the step starting at trajectory time `t_s`; `obs` is what a policy sees.
    fn act(&mut self, env: &ExcavatorEnv, obs: &[f32], traj: &Trajectory, t_s: f64) -> [f32; N_JOINTS];
}

/// A trained actor: the commands are π(obs).
pub struct PolicyController {
    actor: Mlp,
    ws: Workspace,
}

impl PolicyController {
    pub fn new(actor: Mlp) -> Self {
        Self { ws: actor.workspace(1), actor }
    }
}

impl Controller for PolicyController {
    fn act(&mut self, _env: &ExcavatorEnv, obs: &[f32], _traj: &Trajectory, _t_s: f64) -> [f32; N_JOINTS] {
        let a = self.actor.forward_row(&mut self.ws, obs);
        std::array::from_fn(|j| a[j])
    }
}

/// Refuse, before any work, a rollout of more than `MAX_EVAL_STEPS` control steps of `dt_s`
/// (the settle phase and the path).
pub fn check_budget(trajs: &[Trajectory], dt_s: f64, p: &EvalParams) -> Result<(), Error> {
    for tr in trajs {
        let steps = (p.settle_s + tr.duration_s()) / dt_s;
        if steps.is_nan() || steps > MAX_EVAL_STEPS {
            return Err(Error::Input(format!(
                "{}: {:.4e} s of path and settling is {steps:.3e} control steps of {dt_s} s, at most {MAX_EVAL_STEPS:.0e} \
                 per rollout",
                tr.name,
                p.settle_s + tr.duration_s()
            )));
        }
    }
    Ok(())
}

/// Score `ctl` on each path, one rollout at a time (only its records are held).
pub fn scores(ctl: &mut dyn Controller, trajs: &[Trajectory], env: &mut ExcavatorEnv, p: &EvalParams) -> Vec<Metrics> {
    trajs.iter().map(|tr| Metrics::from_records(&tr.name, &rollout(env, ctl, tr, p))).collect()
}

/// The per-trajectory table of `eval` and `train`, with the group means (of every row when
/// there is no linear or slope group, e.g. `--traj unseen`).
pub fn table(title: &str, ms: &[Metrics]) -> String {
    let w = ms.iter().map(|m| m.trajectory.len()).chain([16]).max().unwrap_or(16);
    let mut s = format!("{title}\n");
    s += &format!("{:<w$} {:>9} {:>9} {:>9} {:>7}\n", "trajectory", "rmse_cm", "max_cm", "mean_cm", "steps");
    for m in ms {
        s += &format!(
            "{:<w$} {:>9.2} {:>9.2} {:>9.2} {:>7}\n",
            m.trajectory, m.rmse_cm, m.max_err_cm, m.mean_err_cm, m.steps
        );
    }
    let groups: Vec<(&str, Vec<Metrics>)> =
        ["linear", "slope"].into_iter().map(|p| (p, group(ms, p))).filter(|(_, g)| g.len() > 1).collect();
    let groups = if groups.is_empty() && ms.len() > 1 { vec![("all", ms.to_vec())] } else { groups };
    for (name, g) in groups {
        let (rmse, max) = summarize(&g);
        s += &format!("{:<w$} {:>9.2} {:>9.2}\n", format!("{name} (mean)"), rmse, max);
    }
    s
}

/// The trajectories whose name starts with `prefix` (e.g. `linear`: all its levels).
pub fn group(ms: &[Metrics], prefix: &str) -> Vec<Metrics> {
    ms.iter().filter(|m| m.trajectory.starts_with(prefix)).cloned().collect()
}

/// Mean of the trajectories' rmse and the largest max error, cm.
pub fn summarize(ms: &[Metrics]) -> (f64, f64) {
    let n = ms.len().max(1) as f64;
    (ms.iter().map(|m| m.rmse_cm).sum::<f64>() / n, ms.iter().map(|m| m.max_err_cm).fold(0.0, f64::max))
}

/// The control steps of a rollout along `traj` at period `dt`: step k starts at t = k·dt,
/// from the settle phase (negative k, holding the path's first point, unscored) to the path's end.
pub fn rollout_steps(traj: &Trajectory, p: &EvalParams, dt: f64) -> std::ops::Range<i64> {
    -((p.settle_s / dt).round() as i64)..(traj.duration_s() / dt).ceil() as i64
}

/// Where step `k` ends: t_next, the target there and the path's velocity there (zero while
/// holding the first point).
pub fn step_end(traj: &Trajectory, k: i64, dt: f64) -> (f64, Vector3<f64>, Vector3<f64>) {
    let t_next = k as f64 * dt + dt;
    let vel =
        if t_next < 0.0 { Vector3::zeros() } else { (traj.at(t_next + 0.5 * dt) - traj.at(t_next - 0.5 * dt)) / dt };
    (t_next, traj.at(t_next), vel)
}

/// Roll out `ctl` along `traj` and return every step; the env's own machine is used.
pub fn rollout(env: &mut ExcavatorEnv, ctl: &mut dyn Controller, traj: &Trajectory, p: &EvalParams) -> Vec<StepRecord> {
    rollout_observed(env, ctl, traj, p, |_| {})
}

/// `rollout`, handing `seen` each observation the controller acts on, in step order.
pub fn rollout_observed(
    env: &mut ExcavatorEnv,
    ctl: &mut dyn Controller,
    traj: &Trajectory,
    p: &EvalParams,
    mut seen: impl FnMut(&[f32]),
) -> Vec<StepRecord> {
    let dt = env.params.control_dt_s;
    let home = Vector3::from(p.home_tip_m);
    let q0 = env.machine().params.inverse_vertical(&home).expect("home pose is reachable (validated)");
    let mut obs = vec![0.0f32; env.params.obs.obs_dim()];
    env.reset_to(q0, traj.at(0.0), &mut obs);
    let steps = rollout_steps(traj, p, dt);
    let mut out = Vec::with_capacity((steps.end - steps.start) as usize);
    ctl.reset();
    for k in steps {
        seen(&obs);
        let u = ctl.act(env, &obs, traj, k as f64 * dt);
        let (t_next, target, vel) = step_end(traj, k, dt);
        env.set_ahead(&|s| traj.at(t_next + s));
        env.step_driven(&u, target, vel, &mut obs);
        let m = env.machine();
        let (tip, q) = (m.pose().tip, m.q());
        out.push(StepRecord {
            t_s: t_next,
            target_x_m: target.x,
            target_y_m: target.y,
            target_z_m: target.z,
            tip_x_m: tip.x,
            tip_y_m: tip.y,
            tip_z_m: tip.z,
            q_swing_rad: q[0],
            q_boom_rad: q[1],
            q_arm_rad: q[2],
            q_bucket_rad: q[3],
            u_swing: m.u[0],
            u_boom: m.u[1],
            u_arm: m.u[2],
            u_bucket: m.u[3],
            action_0: env.action()[0] as f32,
            action_1: env.action()[1] as f32,
            action_2: env.action()[2] as f32,
            action_3: env.action()[3] as f32,
            err_m: (target - tip).norm(),
            scored: t_next >= -1e-9,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ActuatorParams, ExcavatorParams, Machine};
    use crate::task::env::EnvParams;
    use crate::task::reward::RewardParams;

    fn env() -> ExcavatorEnv {
        ExcavatorEnv::new(Machine::default(), EnvParams::default(), RewardParams::default())
    }

    fn rec(t: f64, err: f64, scored: bool) -> StepRecord {
        StepRecord {
            t_s: t,
            target_x_m: 0.0,
            target_y_m: 0.0,
            target_z_m: 0.0,
            tip_x_m: 0.0,
            tip_y_m: 0.0,
            tip_z_m: 0.0,
            q_swing_rad: 0.0,
            q_boom_rad: 0.0,
            q_arm_rad: 0.0,
            q_bucket_rad: 0.0,
            u_swing: 0.0,
            u_boom: 0.0,
            u_arm: 0.0,
            u_bucket: 0.0,
            action_0: 0.0,
            action_1: 0.0,
            action_2: 0.0,
            action_3: 0.0,
            err_m: err,
            scored,
        }
    }

    #[test]
    fn metrics_by_hand_and_settle_unscored() {
        let r = [rec(-0.1, 5.0, false), rec(0.0, 0.03, true), rec(0.05, 0.04, true)];
        let m = Metrics::from_records("x", &r);
        assert_eq!(m.steps, 2);
        assert!((m.rmse_cm - (0.5f64 * (9.0 + 16.0)).sqrt()).abs() < 1e-9);
        assert!((m.max_err_cm - 4.0).abs() < 1e-12);
        assert!((m.mean_err_cm - 3.5).abs() < 1e-9);
        assert_eq!(m.worst_t_s, 0.05);
    }

    #[test]
    fn ik_controller_tracks_every_shipped_path_closely() {
        let mut e = env();
        let p = EvalParams::default();
        for tr in Trajectory::resolve("all", &ExcavatorParams::default()).unwrap() {
            let r = rollout(&mut e, &mut IkController::new(p.ik_gain_per_s), &tr, &p);
            let m = Metrics::from_records(&tr.name, &r);
            // measured: rmse 0.36 cm, max 2.85 cm (the stop at the end of the path) on every file
            assert!(m.rmse_cm < 1.0 && m.max_err_cm < 4.0, "{m:?}");
            // scored: t = 0, dt, ..., ceil(T/dt)·dt
            assert_eq!(m.steps as f64, (tr.duration_s() / 0.05).ceil() + 1.0);
        }
    }

    /// A residual env whose actor adds nothing drives as the IK controller designed on the
    /// same model: on the nominal machine and on one the model is wrong about.
    #[test]
    fn a_zero_residual_is_the_ik_reference() {
        struct Zero;
        impl Controller for Zero {
            fn act(&mut self, _: &ExcavatorEnv, _: &[f32], _: &Trajectory, _: f64) -> [f32; 4] {
                [0.0; 4]
            }
        }
        let p = EvalParams::default();
        let (exc, nominal) = (ExcavatorParams::default(), ActuatorParams::default());
        let slow = ActuatorParams { dead_time_s: 0.3.into(), lag_s: 0.25.into(), ..nominal.clone() };
        let trajs: Vec<Trajectory> =
            ["linear_lv3", "slope_lv0"].iter().flat_map(|n| Trajectory::resolve(n, &exc).unwrap()).collect();
        let model = Machine { excavator: exc.clone(), actuator: nominal.clone(), ..Default::default() };
        for plant in [nominal.clone(), slow] {
            let envp = EnvParams { residual: true, ..Default::default() };
            let plant = Machine { excavator: exc.clone(), actuator: plant, ..Default::default() };
            let mut res = ExcavatorEnv::new(plant.clone(), envp, RewardParams::default());
            res.assume(model.clone());
            let mut ik_env = ExcavatorEnv::new(plant, EnvParams::default(), RewardParams::default());
            ik_env.assume(model.clone());
            let mut ik = IkController::new(p.ik_gain_per_s);
            for (a, b) in scores(&mut Zero, &trajs, &mut res, &p).iter().zip(scores(&mut ik, &trajs, &mut ik_env, &p)) {
                assert!(
                    (a.rmse_cm - b.rmse_cm).abs() < 1e-6 && (a.max_err_cm - b.max_err_cm).abs() < 1e-6,
                    "{a:?} {b:?}"
                );
            }
        }
    }

    #[test]
    fn doing_nothing_scores_badly() {
        struct Idle;
        impl Controller for Idle {
            fn act(&mut self, _: &ExcavatorEnv, _: &[f32], _: &Trajectory, _: f64) -> [f32; 4] {
                [0.0; 4]
            }
        }
        let mut e = env();
        let tr = &Trajectory::resolve("linear_lv0", &ExcavatorParams::default()).unwrap()[0];
        let m = Metrics::from_records("x", &rollout(&mut e, &mut Idle, tr, &EvalParams::default()));
        assert!(m.rmse_cm > 100.0, "{m:?}");
    }
}
