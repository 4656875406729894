//! `excavator-rl act`: the policy as a filter, for programs that drive it without Rust (a ROS
//! node, a PLC bridge). One observation per stdin line, a JSON array of `obs_dim` numbers laid
//! out as the model's `obs_layout`; one action per stdout line, a JSON array of 4 numbers in
//! [-1, 1] (swing, boom, arm, bucket), flushed at once. A residual policy's action is its
//! correction added to the observation's `reference_action` (`env.residual`).
//!
//! With `--traj`, the machine's readings instead: one per control period, `[t_s, q_swing_rad,
//! q_boom_rad, q_arm_rad, q_bucket_rad]` (and `tip_x_m, tip_y_m, tip_z_m` where read); the
//! observation is built from them, the commands sent and the path (`deploy::Deployment`), and
//! each answer is the valve commands to hold until the next reading; `--controller ik` drives
//! the IK reference so.

use excavator_rl::config::Config;
use excavator_rl::deploy::{Deployment, MachineReading};
use excavator_rl::error::Error;
use excavator_rl::eval::ik::IkController;
use excavator_rl::eval::{Controller, PolicyController};
use excavator_rl::nn::Workspace;
use excavator_rl::store::policy;
use excavator_rl::task::env::Speeds;
use excavator_rl::task::traj::Trajectory;
use nalgebra::Vector3;
use std::io::Write;
use std::path::Path;

/// `model` (default the recommended one), or with `ik` the IK reference (readings only).
pub fn act(model: Option<&Path>, ik: bool, traj: Option<&str>, machine: Option<&Path>) -> Result<(), Error> {
    if ik {
        if model.is_some() {
            return Err(Error::Input("give either --model FILE or --controller ik, not both".into()));
        }
        let Some(spec) = traj else {
            return Err(Error::Input("--controller ik reads the machine: it needs --traj PATH".into()));
        };
        // the reference alone, its speeds from the readings as a machine gives them
        let mut cfg = Config::default();
        cfg.env.speeds = Speeds::Readings;
        let ik = IkController::new(cfg.eval.ik_gain_per_s);
        return drive(&cfg, Box::new(ik), spec, machine);
    }
    let model = model.unwrap_or(Path::new(policy::SHIPPED_MODELS[0].0));
    let p = policy::load_policy(model)?;
    let Some(spec) = traj else {
        let mut output = std::io::stdout().lock();
        let obs_dim = p.actor.sizes[0];
        let mut ws: Workspace = p.actor.workspace(1);
        return super::json_rows(&[obs_dim], "the model's obs_layout", |n, obs: &[f32]| {
            let Some(action) = p.act(&mut ws, obs) else {
                return Err(Error::NonFinite(format!(
                    "stdin line {n}: the policy's action is not finite (an input far outside the observation's scale \
                     overflows the network); nothing written for it"
                )));
            };
            answer(&mut output, &action).map(|()| true)
        });
    };
    drive(&p.config, Box::new(PolicyController::new(p.actor)), spec, machine)
}

/// `controller` with `cfg`'s settings driving a machine read on stdin along `spec`, assuming
/// `machine` (default `cfg`'s), its valve commands on stdout.
fn drive(cfg: &Config, controller: Box<dyn Controller>, spec: &str, machine: Option<&Path>) -> Result<(), Error> {
    let assumed = match machine {
        Some(file) => Config::load_machine(file)?.parametric(),
        None => cfg.assumed_machine(),
    };
    let mut paths = Trajectory::resolve(spec, &assumed.excavator)?;
    if paths.len() != 1 {
        return Err(Error::Input(format!("--traj {spec}: {} paths; act drives one", paths.len())));
    }
    let path = paths.remove(0);
    excavator_rl::eval::check_budget(std::slice::from_ref(&path), cfg.env.control_dt_s, &cfg.eval)?;
    let mut d = Deployment::new(cfg, controller, assumed, path)?;
    let mut output = std::io::stdout().lock();
    let what = "t_s, the four joint angles in rad, then optionally the tip x, y, z in m";
    super::json_rows(&[5, 8], what, |n, row: &[f64]| {
        let q = [row[1], row[2], row[3], row[4]];
        let tip = (row.len() == 8).then(|| Vector3::new(row[5], row[6], row[7]));
        let r = MachineReading { t_s: row[0], q, tip };
        let on_line = |e| match e {
            Error::NonFinite(why) => Error::NonFinite(format!("stdin line {n}: {why}")),
            Error::Input(why) => Error::Input(format!("stdin line {n}: {why}")),
            other => other,
        };
        match d.commands(&r).map_err(on_line)? {
            Some(u) => answer(&mut output, &u).map(|()| true),
            None => Ok(false),
        }
    })
}

/// One answer line, flushed at once (the peer waits on it).
fn answer(out: &mut impl Write, row: &impl serde::Serialize) -> Result<(), Error> {
    writeln!(out, "{}", serde_json::to_string(row).expect("numbers serialise"))
        .and_then(|()| out.flush())
        .map_err(|e| Error::Io(format!("stdout: cannot write: {e}")))
}
