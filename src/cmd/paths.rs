//! `excavator-rl paths`: random straight paths in the default working region, as CSV files.

use crate::error::Error;
use crate::limits;
use crate::task::traj::{self, WorkRegion};
use std::path::Path;

pub fn paths(seed: u64, n: usize, vmin: f64, vmax: f64, out: &Path) -> Result<(), Error> {
    let (lo, hi) = limits::PATH_SPEED_M_S;
    if !(lo <= vmin && vmin <= vmax && vmax <= hi) {
        return Err(Error::Input(format!(
            "--min-speed-m-s {} and --max-speed-m-s {} must satisfy {lo} <= min <= max <= {hi}",
            limits::num(vmin),
            limits::num(vmax)
        )));
    }
    if !(1..=limits::MAX_PATHS).contains(&n) {
        return Err(Error::Input(format!("--n {n} must be in 1..={}", limits::MAX_PATHS)));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::Input(format!("{}: cannot create: {e}", out.display())))?;
    let region = WorkRegion::default();
    for (i, tr) in traj::random_lines(&region, seed, n, vmin, vmax, 1.5).iter().enumerate() {
        let p = out.join(format!("random_{i:02}.csv"));
        let comment =
            format!("random straight path {i} (seed {seed}, {vmin}-{vmax} m/s) in the default working region");
        std::fs::write(&p, tr.to_csv(&comment)).map_err(|e| Error::io("write", &p, e))?;
    }
    super::note(&format!("{n} paths written to {}", out.display()))
}
