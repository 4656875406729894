//! `excavator-rl excite`: an excitation sequence sized on a config's machine, and that
//! machine's answer as its sensors read it, as a log `identify` reads.

use excavator_rl::config::Config;
use excavator_rl::error::Error;
use excavator_rl::ident::excite;
use excavator_rl::sim::kinematics::JOINT_NAMES;
use std::path::Path;

pub fn excite(config: &Path, sets: &[String], seed: u64, out: &Path) -> Result<(), Error> {
    super::check_output(out, &[config])?;
    let cfg = Config::load(config)?.with_overrides(sets)?;
    let dt = cfg.env.control_dt_s;
    let home = nalgebra::Vector3::from(cfg.eval.home_tip_m);
    let q0 = cfg.excavator.inverse_vertical(&home).map_err(|e| Error::Input(format!("eval.home_tip_m: {e}")))?;
    let file = config.display();
    let u = excite::commands(&cfg.excavator, &cfg.actuator, dt, seed).map_err(|(j, ratio)| {
        let (vp, vn) = cfg.excavator.speed_limits(j);
        Error::Input(format!(
            "{file}: {}: speed limits {vp:.4e} / {vn:.4e} rad/s (ratio {ratio:.3e}); excite needs both positive and within \
             {}x of each other (each piece's return lasts v+/v- as long)",
            JOINT_NAMES[j],
            excite::MAX_SPEED_RATIO
        ))
    })?;
    let log = excite::answer(&cfg.excavator, &cfg.actuator, &cfg.sensor, dt, q0, &u, seed);
    // a machine or sensor whose answer overflows (noise of 1e308 m) writes no log
    let seg = &log.segments[0];
    let bad = (0..seg.len()).find(|&r| !seg.q[r].iter().chain(&seg.tip[r]).all(|x| x.is_finite()));
    if let Some(r) = bad {
        return Err(Error::Input(format!(
            "{file}: the machine's answer is not finite at t = {:.3} s (a joint angle or the tip): check the \
             [sensor] noise and the machine's keys",
            seg.t_s[r]
        )));
    }
    excavator_rl::files::write_atomic(out, log.to_csv().as_bytes()).map_err(|e| Error::io("write", out, e))?;
    let mut s = format!(
        "{}: {} rows, {:.1} s at {dt} s, from rest at the eval home pose; largest excursion from it, rad:",
        out.display(),
        seg.len(),
        u.len() as f64 * dt
    );
    for (j, name) in JOINT_NAMES.iter().enumerate() {
        let dev = seg.q.iter().map(|q| (q[j] - q0[j]).abs()).fold(0.0, f64::max);
        s += &format!(" {name} {dev:.3}");
    }
    super::note(&s)
}
