//! An evaluation as `eval` and the Python binding run it: the controller, the machine it
//! runs on (which config sections belong to the machine and which to the policy), the
//! paths, and the per-step logs when asked for.

use crate::config::Config;
use crate::error::Error;
use crate::eval;
use crate::eval::{Controller, IkController, Metrics, PolicyController};
use crate::setup;
use crate::store::policy;
use crate::task::traj::Trajectory;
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
    /// `--traj` arguments: files, folders or names (`Trajectory::resolve`).
    pub traj: Vec<String>,
    pub config: Option<PathBuf>,
    /// A folder for the per-step CSVs and plots, one per path.
    pub out: Option<PathBuf>,
    /// With `out`: the per-step CSVs also hold the observation, `obs_0 .. obs_{n-1}`.
    pub log_obs: bool,
    /// `--set` overrides of the machine and protocol: [excavator], [actuator], [sensor],
    /// [eval], env.control_dt_s.
    pub sets: Vec<String>,
    /// The config whose [excavator], [actuator] and [sensor] the controller assumes (`None`:
    /// the policy's `controller` or trained machine; for IK the config's `controller` or the
    /// plant's own, the truth).
    pub controller_machine: Option<PathBuf>,
}

/// What an evaluation gives: who drove, each path's metrics, and what the user should know
/// of how it ran (a line each, for stderr).
pub struct Evaluation {
    pub who: String,
    pub metrics: Vec<Metrics>,
    pub notes: Vec<String>,
}

/// The evaluation `a` asks for (and, with `out`, the per-step CSVs and plots written).
///
/// `between` runs before each path's rollout; its error ends the evaluation (the Python
/// binding checks for Ctrl-C there).
pub fn evaluate(a: &EvalOptions, between: &mut dyn FnMut() -> Result<(), Error>) -> Result<Evaluation, Error> {
    let over = a.config.as_deref().map(Config::load).transpose()?;
    let (trained, mut ctl, who) = controller(a, over.as_ref())?;
    let cfg = on_plant(&trained, over.as_ref(), &a.sets)?;
    let assumed = match (a.controller_machine.as_deref(), a.controller) {
        // an identified machine, say
        (Some(file), _) => Config::load_machine(file)?.parametric(),
        // a policy keeps the machine it was trained to assume (its plant or its `controller`)
        (None, ControllerKind::Policy) => trained.assumed_machine(),
        // the reference is designed on the config's `controller`, else on the plant itself
        (None, ControllerKind::Ik) => cfg.assumed_machine(),
    };
    let mut notes = Vec::new();
    // a residual's reference is a model of the machine: the trained one is wrong on another
    if a.controller == ControllerKind::Policy
        && trained.env.residual
        && a.controller_machine.is_none()
        && cfg.machine() != trained.machine()
    {
        notes.push(format!(
            "note: {who} is a residual on a reference that assumes the machine it was trained on, not this one: \
             give --controller-machine FILE (identify's output for this machine) for its reference to match it"
        ));
    }
    let who = match &a.controller_machine {
        Some(file) => format!("{who} assuming {}", file.display()),
        None => who,
    };
    let trajs = paths(a, &cfg)?;
    let mut env = setup::env(&cfg);
    env.assume(assumed);
    // one rollout at a time: only its records are held
    let mut metrics: Vec<Metrics> = Vec::with_capacity(trajs.len());
    for tr in &trajs {
        between()?;
        let mut observed: Vec<f32> = Vec::new();
        let keep = a.out.is_some() && a.log_obs;
        let rec = eval::rollout_observed(&mut env, ctl.as_mut(), tr, &cfg.eval, |o| {
            if keep {
                observed.extend_from_slice(o);
            }
        });
        metrics.push(Metrics::from_records(&tr.name, &rec));
        if let Some(dir) = &a.out {
            let p = dir.join(format!("{}.csv", tr.name));
            write_steps(&p, &rec, &observed, cfg.env.obs.obs_dim())?;
            eval::plot::tracking(dir, &tr.name, &rec).map_err(Error::Io)?;
        }
    }
    Ok(Evaluation { who, metrics, notes })
}

/// Who drives, the config it was trained with (IK: `over`'s, or the defaults) and its name.
fn controller(a: &EvalOptions, over: Option<&Config>) -> Result<(Config, Box<dyn Controller>, String), Error> {
    if a.controller == ControllerKind::Ik {
        if a.model.is_some() {
            return Err(Error::Input("give either --model FILE or --controller ik, not both".into()));
        }
        let mut c = over.cloned().unwrap_or_default();
        // the reference drives alone: a residual preset's actions are not added to its own
        c.env.residual = false;
        c.env.obs.features.retain(|&f| f != crate::task::obs::FeatureId::REFERENCE_ACTION);
        let g = c.eval.ik_gain_per_s;
        return Ok((c, Box::new(IkController::new(g)), "ik".to_string()));
    }
    // no --model: the recommended shipped policy, embedded in the binary
    let path = a.model.clone().unwrap_or_else(|| PathBuf::from(policy::SHIPPED_MODELS[0].0));
    let p = policy::load_policy(&path)?;
    Ok((p.config, Box::new(PolicyController::new(p.actor)), path.display().to_string()))
}

/// `trained` on the plant evaluated: `over`'s machine and protocol, then `--set`'s. The
/// policy's own observation and reward settings stay those it was trained with.
fn on_plant(trained: &Config, over: Option<&Config>, sets: &[String]) -> Result<Config, Error> {
    let mut cfg = trained.clone();
    if let Some(o) = over {
        cfg.set_machine(o.machine());
        cfg.eval = o.eval.clone();
        cfg.env.control_dt_s = o.env.control_dt_s;
    }
    if sets.is_empty() {
        return Ok(cfg);
    }
    let new = cfg.with_overrides(sets)?;
    let mut rest = new.clone();
    rest.set_machine(cfg.machine());
    rest.eval = cfg.eval.clone();
    rest.env.control_dt_s = cfg.env.control_dt_s;
    if rest != cfg {
        return Err(Error::Input(
            "eval --set changes the machine and the protocol only: [excavator], [actuator], [sensor], [eval] \
             and env.control_dt_s (a policy keeps the settings it was trained with)"
                .into(),
        ));
    }
    Ok(new)
}

/// The paths of `--traj`, reachable by the plant and within the step budget; with `--out`,
/// their per-step files checked to overwrite neither each other nor a run's, and the folder made.
fn paths(a: &EvalOptions, cfg: &Config) -> Result<Vec<Trajectory>, Error> {
    let mut trajs = Vec::new();
    for spec in &a.traj {
        trajs.extend(Trajectory::resolve(spec, &cfg.excavator)?);
    }
    eval::check_budget(&trajs, cfg.env.control_dt_s, &cfg.eval)?;
    // eval.home_tip_m is reachable: [excavator] and [eval] come from one validated config
    let Some(dir) = &a.out else { return Ok(trajs) };
    let mut seen = std::collections::HashSet::new();
    for tr in &trajs {
        if !seen.insert(tr.name.as_str()) {
            return Err(Error::Input(format!(
                "--out: two paths are named `{}`: their per-step files would overwrite each other",
                crate::limits::quote(&tr.name)
            )));
        }
        // its plots end in _top/_side/_error.svg, which no run file does
        let csv = format!("{}.csv", tr.name);
        if crate::run::RUN_FILES.contains(&csv.as_str()) {
            let name = crate::limits::quote(&tr.name);
            return Err(Error::Input(format!("--out: a path named `{name}` would overwrite a run's {csv}")));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::Input(format!("{}: cannot create: {e}", dir.display())))?;
    Ok(trajs)
}

/// The per-step CSV: the records' columns, then `obs_0..` when observations were kept
/// (`obs` holds `obs_dim` values per record, or nothing).
fn write_steps(path: &std::path::Path, rec: &[eval::StepRecord], obs: &[f32], obs_dim: usize) -> Result<(), Error> {
    let fail = |e: csv::Error| Error::io("write", path, e);
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rec {
        w.serialize(r).map_err(fail)?;
    }
    let text = String::from_utf8(w.into_inner().map_err(|e| Error::io("write", path, e))?).expect("CSV of numbers");
    let mut out = String::with_capacity(text.len() + obs.len() * 12);
    for (i, line) in text.lines().enumerate() {
        out += line;
        if !obs.is_empty() {
            if i == 0 {
                (0..obs_dim).for_each(|j| out += &format!(",obs_{j}"));
            } else {
                obs[(i - 1) * obs_dim..i * obs_dim].iter().for_each(|v| out += &format!(",{v}"));
            }
        }
        out += "\n";
    }
    crate::files::write_atomic(path, out.as_bytes()).map_err(|e| Error::io("write", path, e))
}
