//! `excavator-rl eval`: a policy (or the IK reference) along paths, on the machine it was
//! trained for or on another (`--config`); thresholds make it a regression gate.

use super::Format;
use excavator_rl::error::Error;
use excavator_rl::eval::{self, Metrics};
use excavator_rl::evaluate::{EvalOptions, evaluate};

/// `eval`'s options: the evaluation, and how its results are printed and gated.
pub struct EvalCommand {
    pub eval: EvalOptions,
    pub format: Format,
    pub max_rmse_cm: Option<f64>,
    pub max_err_cm: Option<f64>,
}

pub fn eval(a: EvalCommand) -> Result<(), Error> {
    let (who, metrics) = evaluate(&a.eval)?;
    if let Some(dir) = &a.eval.out {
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
