//! `excavator-rl paths`: random paths in the default working region, as CSV files: straight
//! lines (the `unseen` set's kind) or the shapes of `task::shapes`.

use crate::error::Error;
use crate::limits;
use crate::task::region::WorkRegion;
use crate::task::shapes::Shape;
use crate::task::traj;
use std::path::Path;

/// `shape`: `line`, another of `Shape`'s names, or `mixed` (the eight in turn).
pub fn paths(seed: u64, n: usize, vmin: f64, vmax: f64, shape: &str, out: &Path) -> Result<(), Error> {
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
    let kinds: Vec<Shape> = match (shape, Shape::from_name(shape)) {
        ("mixed", _) => Shape::ALL.into_iter().cycle().take(n).collect(),
        (_, Some(k)) => vec![k; n],
        (_, None) => {
            let names: Vec<&str> = Shape::ALL.iter().map(|k| k.name()).collect();
            let s = limits::quote(shape);
            return Err(Error::Input(format!("--shape `{s}`: not one of mixed, {}", names.join(", "))));
        }
    };
    std::fs::create_dir_all(out).map_err(|e| Error::Input(format!("{}: cannot create: {e}", out.display())))?;
    let region = WorkRegion::default();
    // straight lines keep their own generator: its default seed gives eval's `unseen` set
    let set = match shape {
        "line" => traj::random_lines(&region, seed, n, vmin, vmax, 1.5),
        _ => traj::random_shape_paths(&region, seed, &kinds, vmin, vmax),
    };
    for (i, tr) in set.iter().enumerate() {
        let p = out.join(format!("{}.csv", tr.name));
        let what = if shape == "line" { "straight path" } else { kinds[i].name() };
        let comment = format!("random {what} {i} (seed {seed}, {vmin}-{vmax} m/s) in the default working region");
        std::fs::write(&p, tr.to_csv(&comment)).map_err(|e| Error::io("write", &p, e))?;
    }
    super::note(&format!("{n} paths written to {}", out.display()))
}
