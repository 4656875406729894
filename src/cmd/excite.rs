//! `excavator-rl excite`: an excitation sequence sized on a config's machine, and that
//! machine's answer as its sensors read it, as a log `identify` reads.

use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::ident::excite;
use std::path::Path;

pub fn excite(config: &Path, sets: &[String], seed: u64, out: &Path) -> Result<(), Error> {
    super::check_output(out, &[config])?;
    let cfg = Config::load(config)?.with_overrides(sets)?;
    let dt = cfg.env.control_dt_s;
    let home = nalgebra::Vector3::from(cfg.eval.home_tip_m);
    let q0 = cfg.excavator.inverse_vertical(&home).map_err(|e| Error::Input(format!("eval.home_tip_m: {e}")))?;
    let u = excite::commands(&cfg.excavator, &cfg.actuator, dt);
    let log = excite::answer(&cfg.excavator, &cfg.actuator, &cfg.sensor, dt, q0, &u, seed);
    excavator_rl::files::write_atomic(out, log.to_csv().as_bytes()).map_err(|e| Error::io("write", out, e))?;
    let seg = &log.segments[0];
    let mut s = format!(
        "{}: {} rows, {:.1} s at {dt} s, from rest at the eval home pose; largest excursion from it, rad:",
        out.display(),
        seg.len(),
        u.len() as f64 * dt
    );
    for (j, name) in excavator_rl::sim::kinematics::JOINT_NAMES.iter().enumerate() {
        let dev = seg.q.iter().map(|q| (q[j] - q0[j]).abs()).fold(0.0, f64::max);
        s += &format!(" {name} {dev:.3}");
    }
    super::note(&s)
}
