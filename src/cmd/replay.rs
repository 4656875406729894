//! `excavator-rl replay`: a log's commands free-run on a machine's model, scored per joint
//! (the NRMSE fit and the rmse), optionally the free run beside the log as CSV.

use super::Format;
use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::ident::{log::Log, replay};
use std::path::Path;

pub fn replay(machine: &Path, log_path: &Path, out: Option<&Path>, format: Format) -> Result<(), Error> {
    if let Some(o) = out {
        super::check_output(o, &[log_path, machine])?;
    }
    let m = Config::load(machine)?.machine();
    let log = Log::load(log_path)?;
    let r = replay::replay(&m, &log);
    if let Some(o) = out {
        excavator_rl::files::write_atomic(o, r.to_csv(&log).as_bytes()).map_err(|e| Error::io("write", o, e))?;
    }
    match format {
        Format::Table => super::out(&r.table()),
        Format::Json => super::out(&(serde_json::to_string_pretty(&r).expect("json") + "\n")),
    }
}
