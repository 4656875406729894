//! `excavator-rl identify`: a machine file from a log of commands and joint angles, and the
//! fit report (each parameter with its standard error, the held-out prediction error).

use super::Format;
use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::ident::{self, log::Log};
use excavator_rl::sim::Machine;
use excavator_rl::sim::learned::Learned;
use std::path::{Path, PathBuf};

pub fn identify(
    logs: &[PathBuf],
    out: &Path,
    sensor_delay_s: f64,
    base: Option<&Path>,
    learned: bool,
    format: Format,
) -> Result<(), Error> {
    let file = super::logs_name(logs);
    let inputs: Vec<&Path> = logs.iter().map(PathBuf::as_path).chain(base).collect();
    super::check_output(out, &inputs)?;
    let net_file = learned.then(|| learned_path(out)).transpose()?;
    if let Some(p) = &net_file {
        super::check_output(p, &inputs)?;
    }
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
    // a base's learned networks are fitted to its own class, not to this one
    let base = base.parametric();
    let raw = Log::load_all(logs)?;
    // the machine file serves controllers at the default control period: fit at that period
    let dt = excavator_rl::task::env::EnvParams::default().control_dt_s;
    let log = raw.resampled(&file, dt)?;
    if log.dt_s != raw.dt_s {
        super::note(&format!("{file}: resampled from {} s to the control period {dt} s", raw.dt_s))?;
    }
    let mut report = ident::identify(&file, &log, sensor_delay_s, &base, &base_name, learned)?;
    // the networks first, then the file that names them: each written whole
    if let (Some(p), Some(model)) = (&net_file, &report.learned)
        && model.nets.iter().any(Option::is_some)
    {
        model.write(p).map_err(|e| Error::io("write", p, e))?;
        let name = p.file_name().expect("a file name").to_string_lossy().into_owned();
        report.actuator.learned = Some(Learned { path: name, model: None });
    }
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
    if let Some(l) = &report.actuator.learned {
        super::note(&format!("learned actuator model written to {}", out.with_file_name(&l.path).display()))?;
    }
    super::note(&format!("machine file written to {} (use it as --config or --controller-machine)", out.display()))
}

/// `OUT`'s learned actuator file: STEM.learned.safetensors beside it.
fn learned_path(out: &Path) -> Result<PathBuf, Error> {
    let stem = out.file_stem().filter(|s| !s.is_empty()).ok_or_else(|| {
        Error::Input(format!("--out {}: a file name is needed for the learned model's file beside it", out.display()))
    })?;
    Ok(out.with_file_name(format!("{}.learned.safetensors", stem.to_string_lossy())))
}
