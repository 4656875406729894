//! `excavator-rl identify`: a machine file from a log of commands and joint angles, and the
//! fit report (each parameter with its standard error, the held-out prediction error).

use super::Format;
use excavator_rl::error::Error;
use excavator_rl::ident::{self, log::Log};
use std::path::Path;

pub fn identify(log_path: &Path, out: &Path, sensor_delay_s: f64, format: Format) -> Result<(), Error> {
    let file = log_path.display().to_string();
    super::check_output(out, &[log_path])?;
    let log = Log::load(log_path)?;
    let report = ident::identify(&file, &log, sensor_delay_s)?;
    let name = log_path.file_name().map_or(file.clone(), |n| n.to_string_lossy().into_owned());
    let toml = report.machine_toml(&excavator_rl::limits::quote(&name));
    excavator_rl::files::write_atomic(out, toml.as_bytes()).map_err(|e| Error::io("write", out, e))?;
    match format {
        Format::Table => super::out(&report.table())?,
        Format::Json => super::out(&(serde_json::to_string_pretty(&report).expect("json") + "\n"))?,
    }
    super::note(&format!("machine file written to {} (use it as --config or --controller-machine)", out.display()))
}
