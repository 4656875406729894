//! `excavator-rl act`: the policy as a filter, for programs that drive it without Rust (a ROS
//! node, a PLC bridge). One observation per stdin line, a JSON array of `obs_dim` numbers laid
//! out as the model's `obs_layout`; one action per stdout line, a JSON array of 4 numbers in
//! [-1, 1] (swing, boom, arm, bucket), flushed at once. A residual policy's action is its
//! correction added to the observation's `reference_action` (`env.residual`).
//!
//! With `--traj`, the machine's readings instead: one per control period, `[t_s, q_swing_rad,
//! q_boom_rad, q_arm_rad, q_bucket_rad]` (and `tip_x_m, tip_y_m, tip_z_m` where read); the
//! observation is built from them, the commands sent and the path (`deploy::Deployment`), and
//! each answer is the valve commands to hold until the next reading.

use excavator_rl::config::Config;
use excavator_rl::deploy::{Deployment, MachineReading};
use excavator_rl::error::Error;
use excavator_rl::nn::Workspace;
use excavator_rl::store::policy;
use excavator_rl::task::traj::Trajectory;
use nalgebra::Vector3;
use std::io::Write;
use std::path::Path;

pub fn act(model: &Path, traj: Option<&str>, machine: Option<&Path>) -> Result<(), Error> {
    let p = policy::load_policy(model)?;
    let stdout = std::io::stdout();
    let mut output = stdout.lock();
    let mut answer = |row: String| {
        writeln!(output, "{row}")
            .and_then(|()| output.flush())
            .map_err(|e| Error::Io(format!("stdout: cannot write: {e}")))
    };
    let Some(spec) = traj else {
        let obs_dim = p.actor.sizes[0];
        let mut ws: Workspace = p.actor.workspace(1);
        return super::json_rows(&[obs_dim], "the model's obs_layout", |n, obs: &[f32]| {
            let Some(action) = p.act(&mut ws, obs) else {
                return Err(Error::NonFinite(format!(
                    "stdin line {n}: the policy's action is not finite (an input far outside the observation's scale \
                     overflows the network); nothing written for it"
                )));
            };
            answer(serde_json::to_string(&action).expect("numbers serialise")).map(|()| true)
        });
    };
    let assumed = match machine {
        Some(file) => Config::load_machine(file)?,
        None => p.config.assumed_machine(),
    };
    let mut paths = Trajectory::resolve(spec, &assumed.excavator)?;
    if paths.len() != 1 {
        return Err(Error::Input(format!("--traj {spec}: {} paths; act drives one", paths.len())));
    }
    let path = paths.remove(0);
    excavator_rl::eval::check_budget(std::slice::from_ref(&path), p.config.env.control_dt_s, &p.config.eval)?;
    let mut d = Deployment::new(&p.config, p.actor, assumed, path)?;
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
            Some(u) => answer(serde_json::to_string(&u).expect("numbers serialise")).map(|()| true),
            None => Ok(false),
        }
    })
}
