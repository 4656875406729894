//! `excavator-rl paths`: random paths in the default working region, as CSV files: straight
//! lines (the `unseen` set's kind) or the shapes of `task::shapes`.

use excavator_rl::error::Error;
use excavator_rl::limits;
use excavator_rl::task::region::WorkRegion;
use excavator_rl::task::shapes::Shape;
use excavator_rl::task::traj;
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
    // None: straight lines, whose own generator's default seed gives eval's `unseen` set
    let kinds = match (shape, Shape::from_name(shape)) {
        ("line", _) => None,
        ("mixed", _) => Some(Shape::in_turn(n)),
        (_, Some(k)) => Some(vec![k; n]),
        (_, None) => {
            let names: Vec<&str> = Shape::ALL.iter().map(|k| k.name()).collect();
            let s = limits::quote(shape);
            return Err(Error::Input(format!("--shape `{s}`: not one of mixed, {}", names.join(", "))));
        }
    };
    std::fs::create_dir_all(out).map_err(|e| Error::Input(format!("{}: cannot create: {e}", out.display())))?;
    let region = WorkRegion::default();
    let set = match &kinds {
        None => traj::random_lines(&region, seed, n, vmin, vmax, 1.5),
        Some(k) => traj::random_shape_paths(&region, seed, k, vmin, vmax),
    };
    for (i, tr) in set.iter().enumerate() {
        let p = out.join(format!("{}.csv", tr.name));
        let what = kinds.as_ref().map_or("straight path", |k| k[i].name());
        let comment = format!("random {what} {i} (seed {seed}, {vmin}-{vmax} m/s) in the default working region");
        std::fs::write(&p, tr.to_csv(&comment)).map_err(|e| Error::io("write", &p, e))?;
    }
    super::note(&format!("{n} paths written to {}", out.display()))
}
