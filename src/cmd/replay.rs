//! `excavator-rl replay`: a log's commands free-run on a machine's model, scored per joint
//! (the NRMSE fit and the rmse), optionally the free run beside the log as CSV.

use super::Format;
use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::ident::{log::Log, replay};
use std::path::{Path, PathBuf};

pub fn replay(
    machine: &Path,
    logs: &[PathBuf],
    out: Option<&Path>,
    min_fit_percent: Option<f64>,
    format: Format,
) -> Result<(), Error> {
    if let Some(o) = out {
        let inputs: Vec<&Path> = logs.iter().map(PathBuf::as_path).chain([machine]).collect();
        super::check_output(o, &inputs)?;
    }
    let m = Config::load_machine(machine)?;
    let log = Log::load_all(logs)?;
    let r = replay::replay(&m, &log);
    if let Some(o) = out {
        excavator_rl::files::write_atomic(o, r.to_csv(&log).as_bytes()).map_err(|e| Error::io("write", o, e))?;
    }
    match format {
        Format::Table => super::out(&r.table())?,
        Format::Json => super::out(&(serde_json::to_string_pretty(&r).expect("json") + "\n"))?,
    }
    let Some(min) = min_fit_percent else { return Ok(()) };
    let below: Vec<String> = r
        .joints
        .iter()
        // a fit that is not a number (NaN) is below any threshold too
        .filter_map(|j| j.fit_percent.filter(|f| f.is_nan() || *f < min).map(|f| format!("{} {f:.1} %", j.joint)))
        .collect();
    if below.is_empty() { Ok(()) } else { Err(Error::Threshold(format!("fit below {min} %: {}", below.join(", ")))) }
}
