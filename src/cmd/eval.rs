//! `excavator-rl eval`: a policy (or the IK reference) along paths, on the machine it was
//! trained for or on another (`--config`); thresholds make it a regression gate.

use super::Format;
use crate::config::Config;
use crate::error::Error;
use crate::eval::{self, Controller, IkController, Metrics, PolicyController};
use crate::setup;
use crate::store::policy;
use crate::task::traj::{self, Trajectory};
use std::path::PathBuf;

/// Who drives the machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControllerKind {
    /// The trained actor of `model`.
    Policy,
    /// The model-based reference: analytic IK + feed-forward + feedback.
    Ik,
}

pub struct EvalOptions {
    pub model: Option<PathBuf>,
    pub controller: ControllerKind,
    pub traj: String,
    pub config: Option<PathBuf>,
    pub format: Format,
    pub out: Option<PathBuf>,
    pub max_rmse_cm: Option<f64>,
    pub max_err_cm: Option<f64>,
}

pub fn eval(a: EvalOptions) -> Result<(), Error> {
    let over = a.config.as_deref().map(Config::load).transpose()?;
    let (mut cfg, mut ctl, who): (Config, Box<dyn Controller>, String) = match (a.controller, &a.model) {
        (ControllerKind::Policy, Some(path)) => {
            let p = policy::load_policy(path)?;
            (p.config, Box::new(PolicyController::new(p.actor)), path.display().to_string())
        }
        (ControllerKind::Policy, None) => {
            return Err(Error::Input("eval needs --model FILE or --controller ik".into()));
        }
        (ControllerKind::Ik, Some(_)) => {
            return Err(Error::Input("give either --model FILE or --controller ik, not both".into()));
        }
        (ControllerKind::Ik, None) => {
            let c = over.clone().unwrap_or_default();
            let g = c.eval.ik_gain_per_s;
            (c, Box::new(IkController::new(g)), "ik".to_string())
        }
    };
    // the geometry the policy was trained on: its IK view keeps it on another machine
    let trained_geometry = cfg.excavator.clone();
    if let Some(o) = over {
        // another machine: geometry, hydraulics and evaluation protocol; the policy's own
        // observation and reward settings stay those it was trained with
        cfg.excavator = o.excavator;
        cfg.actuator = o.actuator;
        cfg.eval = o.eval;
        cfg.env.control_dt_s = o.env.control_dt_s;
    }
    let trajs = match a.traj.as_str() {
        // the default working region, whatever region the policy trained in: one fixed set
        "unseen" => traj::unseen_set(&traj::WorkRegion::default()),
        spec => Trajectory::resolve(spec, &cfg.excavator)?,
    };
    eval::check_budget(&trajs, cfg.env.control_dt_s, &cfg.eval)?;
    let home = nalgebra::Vector3::from(cfg.eval.home_tip_m);
    cfg.excavator
        .inverse_vertical(&home)
        .map_err(|e| Error::Input(format!("eval.home_tip_m unreachable on this machine: {e}")))?;
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).map_err(|e| Error::Input(format!("{}: cannot create: {e}", dir.display())))?;
    }
    let mut env = setup::env(&cfg);
    env.set_ik_geometry(trained_geometry);
    let results = eval::evaluate(ctl.as_mut(), &trajs, &mut env, &cfg.eval);
    let metrics: Vec<Metrics> = results.iter().map(|r| r.0.clone()).collect();
    if let Some(dir) = &a.out {
        for (m, rec) in &results {
            let p = dir.join(format!("{}.csv", m.trajectory));
            let fail = |e: csv::Error| Error::io("write", &p, e);
            let mut w = csv::Writer::from_path(&p).map_err(fail)?;
            for r in rec {
                w.serialize(r).map_err(fail)?;
            }
            w.flush().map_err(|e| Error::io("write", &p, e))?;
            eval::plot::tracking(dir, &m.trajectory, rec).map_err(Error::Io)?;
        }
        super::note(&format!("per-step CSV and SVG plots written to {}", dir.display()))?;
    }
    match a.format {
        Format::Table => super::out(&eval::table(&format!("controller: {who}"), &metrics))?,
        Format::Json => {
            let json = serde_json::json!({ "controller": who, "results": metrics });
            super::out(&(serde_json::to_string_pretty(&json).expect("json") + "\n"))?;
        }
    }
    check_thresholds(&metrics, a.max_rmse_cm, a.max_err_cm)
}

fn check_thresholds(ms: &[Metrics], max_rmse: Option<f64>, max_err: Option<f64>) -> Result<(), Error> {
    let mut failed = Vec::new();
    for m in ms {
        if let Some(x) = max_rmse.filter(|&x| m.rmse_cm > x) {
            failed.push(format!("{}: rmse {:.2} cm > {x} cm", m.trajectory, m.rmse_cm));
        }
        if let Some(y) = max_err.filter(|&y| m.max_err_cm > y) {
            failed.push(format!("{}: max error {:.2} cm > {y} cm", m.trajectory, m.max_err_cm));
        }
    }
    if failed.is_empty() { Ok(()) } else { Err(Error::Threshold(format!("threshold exceeded: {}", failed.join("; ")))) }
}
