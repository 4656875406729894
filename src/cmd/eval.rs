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
    let excavator_rl::evaluate::Evaluation { who, metrics, notes } = evaluate(&a.eval, &mut || Ok(()))?;
    for n in &notes {
        super::note(n)?;
    }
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
    if max_rmse.is_some() || max_err.is_some() {
        if ms.is_empty() {
            failed.push("no path was scored".to_string());
        }
        // a score that is not a number fails the gate (NaN > x is false)
        for m in ms.iter().filter(|m| !(m.rmse_cm.is_finite() && m.max_err_cm.is_finite())) {
            failed
                .push(format!("{}: rmse {} cm, max error {} cm: not a number", m.trajectory, m.rmse_cm, m.max_err_cm));
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rmse_cm: f64) -> Metrics {
        let max_err_cm = rmse_cm * 2.0;
        Metrics { trajectory: "p".into(), rmse_cm, max_err_cm, mean_err_cm: rmse_cm, worst_t_s: 0.0, steps: 1 }
    }

    /// A score that is not a number, or no score at all, fails a gate; without one it passes.
    #[test]
    fn gates_fail_on_scores_that_are_not_numbers() {
        assert!(check_thresholds(&[m(1.0)], Some(2.0), None).is_ok());
        assert!(check_thresholds(&[m(3.0)], Some(2.0), None).is_err());
        for bad in [f64::NAN, f64::INFINITY] {
            let e = check_thresholds(&[m(bad)], Some(2.0), None).unwrap_err().to_string();
            assert!(e.contains("not a number"), "{e}");
            assert!(check_thresholds(&[m(bad)], None, Some(5.0)).is_err());
            assert!(check_thresholds(&[m(bad)], None, None).is_ok());
        }
        assert!(check_thresholds(&[], Some(2.0), None).unwrap_err().to_string().contains("no path was scored"));
    }
}
