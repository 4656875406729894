//! `excavator-rl identify`: a machine file from a log of commands and joint angles, and the
//! fit report (each parameter with its standard error, the held-out prediction error).

use super::Format;
use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::ident::{self, log::Log};
use excavator_rl::sim::Machine;
use std::path::{Path, PathBuf};

pub fn identify(
    logs: &[PathBuf],
    out: &Path,
    sensor_delay_s: f64,
    base: Option<&Path>,
    format: Format,
) -> Result<(), Error> {
    let file = super::logs_name(logs);
    let inputs: Vec<&Path> = logs.iter().map(PathBuf::as_path).chain(base).collect();
    super::check_output(out, &inputs)?;
    // the bound the machine file's [sensor] delay_s will be read against, before any work
    let max = excavator_rl::limits::MAX_SENSOR_DELAY_S;
    if sensor_delay_s > max {
        let got = excavator_rl::limits::num(sensor_delay_s);
        return Err(Error::Input(format!("--sensor-delay-s {got}: must be at most {max} s")));
    }
    let (base_name, base) = match base {
        Some(p) => (format!("the base machine {}", p.display()), Config::load_machine(p)?),
        None => ("the nominal machine".to_string(), Machine::default()),
    };
    let raw = Log::load_all(logs)?;
    // the machine file serves controllers at the default control period: fit at that period
    let dt = excavator_rl::task::env::EnvParams::default().control_dt_s;
    let log = raw.resampled(&file, dt)?;
    if log.dt_s != raw.dt_s {
        super::note(&format!("{file}: resampled from {} s to the control period {dt} s", raw.dt_s))?;
    }
    let report = ident::identify(&file, &log, sensor_delay_s, &base, &base_name)?;
    let name = match logs {
        [one] => one.file_name().map_or(file.clone(), |n| n.to_string_lossy().into_owned()),
        _ => file.clone(),
    };
    let toml = report.machine_toml(&excavator_rl::limits::quote(&name));
    excavator_rl::files::write_atomic(out, toml.as_bytes()).map_err(|e| Error::io("write", out, e))?;
    match format {
        Format::Table => super::out(&report.table())?,
        Format::Json => super::out(&(serde_json::to_string_pretty(&report).expect("json") + "\n"))?,
    }
    super::note(&format!("machine file written to {} (use it as --config or --controller-machine)", out.display()))
}
