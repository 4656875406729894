//! Tip trajectories: CSV `t,x,y,z` (s, m, world frame), `#` comments, linear interpolation.
//! The shipped files are compiled into the binary so `--traj linear` works from anywhere.

use crate::error::Error;
use crate::limits::{self, quote};
use crate::sim::ExcavatorParams;
use nalgebra::Vector3;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

pub use super::region::WorkRegion;
use super::shapes::{self, Shape};

/// A time-stamped tip path.
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub name: String,
    /// Strictly increasing, starting at 0, s.
    pub t: Vec<f64>,
    /// Tip targets, m.
    pub p: Vec<Vector3<f64>>,
}

/// Shipped trajectories, in evaluation order.
pub const SHIPPED: [(&str, &str); 7] = [
    ("linear_lv0", include_str!("../../trajectories/linear_lv0.csv")),
    ("linear_lv1", include_str!("../../trajectories/linear_lv1.csv")),
    ("linear_lv2", include_str!("../../trajectories/linear_lv2.csv")),
    ("linear_lv3", include_str!("../../trajectories/linear_lv3.csv")),
    ("slope_lv0", include_str!("../../trajectories/slope_lv0.csv")),
    ("slope_lv1", include_str!("../../trajectories/slope_lv1.csv")),
    ("slope_lv2", include_str!("../../trajectories/slope_lv2.csv")),
];

impl Trajectory {
    /// Parse CSV text; `file` names the source in errors. Every point must be reachable by
    /// `exc` with the bucket vertical.
    pub fn parse(file: &str, text: &str, exc: &ExcavatorParams) -> Result<Self, Error> {
        let bad = |line: u64, reason: String| Error::Input(format!("{file}: line {line}: {reason}"));
        let mut rdr = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let header = rdr.headers().map_err(|e| bad(e.position().map_or(1, |p| p.line()), e.to_string()))?.clone();
        let names: Vec<&str> = header.iter().collect();
        if names != ["t", "x", "y", "z"] {
            let line = header.position().map_or(1, |p| p.line());
            return Err(bad(line, format!("header must be `t,x,y,z`, found `{}`", quote(&names.join(",")))));
        }
        let (mut t, mut p) = (Vec::new(), Vec::new());
        for rec in rdr.records() {
            let rec = rec.map_err(|e| bad(e.position().map_or(0, |p| p.line()), e.to_string()))?;
            let line = rec.position().map_or(0, |p| p.line());
            if t.len() == limits::MAX_TRAJECTORY_ROWS {
                return Err(bad(line, format!("more than {} rows", limits::MAX_TRAJECTORY_ROWS)));
            }
            if rec.len() != 4 {
                return Err(bad(line, format!("expected 4 columns t,x,y,z, found {}", rec.len())));
            }
            let mut v = [0.0; 4];
            for (i, (field, col)) in rec.iter().zip(["t", "x", "y", "z"]).enumerate() {
                v[i] = limits::finite_field(field, col).map_err(|r| bad(line, r))?;
            }
            match t.last() {
                None if v[0] != 0.0 => {
                    return Err(bad(line, format!("time must start at 0, found {}", v[0])));
                }
                Some(&last) if v[0] <= last => {
                    return Err(bad(line, format!("time must increase strictly: {} after {last}", v[0])));
                }
                _ => {}
            }
            let pt = Vector3::new(v[1], v[2], v[3]);
            exc.inverse_vertical(&pt)
                .map_err(|e| bad(line, format!("point ({}, {}, {}) m is unreachable: {e}", v[1], v[2], v[3])))?;
            t.push(v[0]);
            p.push(pt);
        }
        if t.len() < 2 {
            return Err(Error::Input(format!("{file}: needs at least 2 rows, found {}", t.len())));
        }
        let name = Path::new(file).file_stem().map_or(file.to_string(), |s| s.to_string_lossy().into_owned());
        t.shrink_to_fit();
        p.shrink_to_fit();
        Ok(Self { name, t, p })
    }

    pub fn load(path: &Path, exc: &ExcavatorParams) -> Result<Self, Error> {
        let file = path.display().to_string();
        let text = limits::read_text_bounded(path, limits::MAX_TRAJECTORY_BYTES, "trajectory file")?;
        Self::parse(&file, &text, exc)
    }

    /// Resolve a `--traj` argument: a CSV file, a folder of them (every `*.csv`, by name),
    /// or a name: `linear`, `slope`, `all`, `unseen`, `fast`, `reversed`, `shapes`, `family`,
    /// a shipped path (`linear_lv0`). A file wins over a name.
    pub fn resolve(spec: &str, exc: &ExcavatorParams) -> Result<Vec<Self>, Error> {
        let path = Path::new(spec);
        if path.is_dir() {
            return Self::load_dir(path, exc);
        }
        if crate::files::on_disk(path) {
            // a file, or a broken link or loop that reading names
            return Ok(vec![Self::load(path, exc)?]);
        }
        let pick = |prefix: &str| -> Result<Vec<Self>, Error> {
            SHIPPED
                .iter()
                .filter(|(n, _)| n.starts_with(prefix))
                .map(|(n, text)| Self::parse(&format!("{n}.csv"), text, exc))
                .collect()
        };
        match spec {
            "linear" | "slope" => pick(spec),
            "all" => pick(""),
            // the default working region, whatever region a policy trained in: one fixed set
            "unseen" => Ok(unseen_set(&WorkRegion::default())),
            "fast" => fast_set(exc),
            "reversed" => Ok(pick("")?.into_iter().map(Self::reversed).collect()),
            "shapes" => Ok(shapes_set(&WorkRegion::default())),
            "family" => Ok(family_set(&WorkRegion::default())),
            s => match SHIPPED.iter().find(|(n, _)| *n == s) {
                Some((n, text)) => Ok(vec![Self::parse(&format!("{n}.csv"), text, exc)?]),
                None => {
                    let sets = ["linear", "slope", "all", "unseen", "fast", "reversed", "shapes", "family"];
                    let names: Vec<&str> = sets.into_iter().chain(SHIPPED.iter().map(|(n, _)| *n)).collect();
                    let hint = crate::files::no_such_name(Path::new(s), ".csv", &names);
                    Err(Error::Input(format!("--traj `{}`: no such file or folder, and not a name: {hint}", quote(s))))
                }
            },
        }
    }

    /// Every `*.csv` file of a folder, in name order. Each must be a regular file (a link to
    /// one is), and the paths parsed must fit the memory available, estimated from the
    /// files' sizes before any is read.
    fn load_dir(dir: &Path, exc: &ExcavatorParams) -> Result<Vec<Self>, Error> {
        let d = dir.display();
        let entries = std::fs::read_dir(dir).map_err(|e| Error::Input(format!("{d}: cannot read: {e}")))?;
        let mut files: Vec<std::path::PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "csv"))
            .collect();
        if files.is_empty() {
            return Err(Error::Input(format!("{d}: no .csv trajectory files in this folder")));
        }
        if files.len() > limits::MAX_TRAJECTORY_FILES {
            let n = files.len();
            return Err(Error::Input(format!("{d}: {n} trajectory files, at most {}", limits::MAX_TRAJECTORY_FILES)));
        }
        files.sort();
        // a row is at least 8 bytes of text (`0,0,0,0\n`) and 32 of memory (t and a point)
        let mut rows = 0.0;
        for f in &files {
            let m = std::fs::metadata(f).map_err(|e| Error::Input(format!("{}: cannot read: {e}", f.display())))?;
            if !m.is_file() {
                return Err(Error::Input(format!("{}: not a regular file (a pipe, device or folder)", f.display())));
            }
            rows += (m.len() as f64 / 8.0).min(limits::MAX_TRAJECTORY_ROWS as f64);
        }
        let need = rows * 32.0;
        if let Some(have) = limits::available_memory_bytes().filter(|&have| need > 0.5 * have) {
            let gib = |b: f64| b / 2f64.powi(30);
            return Err(Error::Input(format!(
                "{d}: its {} paths may hold up to {:.1} GiB in memory, more than half the {:.1} GiB available; \
                 evaluate fewer at a time",
                files.len(),
                gib(need),
                gib(have)
            )));
        }
        files.iter().map(|p| Self::load(p, exc)).collect()
    }

    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        *self.t.last().expect("at least two rows")
    }

    /// Target at time `time` (s), linear between rows, held before 0 and after the end.
    pub fn at(&self, time: f64) -> Vector3<f64> {
        if time <= 0.0 {
            return self.p[0];
        }
        let i = self.t.partition_point(|&ti| ti <= time);
        if i >= self.t.len() {
            return *self.p.last().expect("non-empty");
        }
        let (t0, t1) = (self.t[i - 1], self.t[i]);
        let s = (time - t0) / (t1 - t0);
        self.p[i - 1] + (self.p[i] - self.p[i - 1]) * s
    }

    /// A straight path from `a` to `b` at `speed_m_s`, sampled every `dt_s`.
    pub fn line(name: &str, a: Vector3<f64>, b: Vector3<f64>, speed_m_s: f64, dt_s: f64) -> Self {
        let dur = (b - a).norm() / speed_m_s;
        let n = (dur / dt_s).ceil().max(1.0) as usize;
        let t: Vec<f64> = (0..=n).map(|i| dur * i as f64 / n as f64).collect();
        let p = t.iter().map(|&ti| a + (b - a) * (ti / dur)).collect();
        Self { name: name.to_string(), t, p }
    }

    /// Through `pts` at `speed_m_s`, holding `holds[i]` s at `pts[i]`: a row per vertex and
    /// one more at the end of each hold (linear interpolation does the rest).
    pub fn polyline(name: &str, pts: &[Vector3<f64>], holds: &[f64], speed_m_s: f64) -> Self {
        let (mut t, mut p) = (vec![0.0], vec![pts[0]]);
        for (i, &pt) in pts.iter().enumerate() {
            if i > 0 {
                t.push(t[t.len() - 1] + (pt - pts[i - 1]).norm() / speed_m_s);
                p.push(pt);
            }
            if holds[i] > 0.0 {
                t.push(t[t.len() - 1] + holds[i]);
                p.push(pt);
            }
        }
        Self { name: name.to_string(), t, p }
    }

    /// Write as CSV with a comment header.
    pub fn to_csv(&self, comment: &str) -> String {
        let mut s = format!("# {comment}\nt,x,y,z\n");
        for (t, p) in self.t.iter().zip(&self.p) {
            s += &format!("{t:.4},{:.5},{:.5},{:.5}\n", p.x, p.y, p.z);
        }
        s
    }
}

/// `n` random straight paths in the region at random speeds in `[v_min, v_max]` m/s, at
/// least `min_len_m` long: the unseen evaluation set (seeded, so reproducible).
pub fn random_lines(
    region: &WorkRegion,
    seed: u64,
    n: usize,
    v_min: f64,
    v_max: f64,
    min_len_m: f64,
) -> Vec<Trajectory> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            loop {
                let (a, b) = (region.sample(&mut rng), region.sample(&mut rng));
                if (b - a).norm() >= min_len_m && region.contains_segment(&a, &b) {
                    let v = rng.random_range(v_min..=v_max);
                    break Trajectory::line(&format!("random_{i:02}"), a, b, v, 0.25);
                }
            }
        })
        .collect()
}

/// Seed of the validation set (model selection during training).
pub const VALIDATION_SEED: u64 = 1;
/// Seed of the unseen test set of docs/results.md (never used in training).
pub const UNSEEN_SEED: u64 = 2026;

/// The 8 paths that pick the best model during training, drawn like the training targets
/// (`family`: the task family, as `env.targets.paths = "task"` trains; else random lines at
/// 0.1-0.4 m/s) but never the shipped evaluation paths, so model selection never sees them.
pub fn validation_set(region: &WorkRegion, family: bool) -> Vec<Trajectory> {
    let mut v = match family {
        true => family_paths(region, VALIDATION_SEED, 8),
        false => random_lines(region, VALIDATION_SEED, 8, 0.1, 0.4, 1.5),
    };
    v.iter_mut().enumerate().for_each(|(i, t)| t.name = format!("val_{i:02}"));
    v
}

/// 20 random lines at 0.1-0.4 m/s: paths no training run has seen.
pub fn unseen_set(region: &WorkRegion) -> Vec<Trajectory> {
    let mut v = random_lines(region, UNSEEN_SEED, 20, 0.1, 0.4, 1.5);
    v.iter_mut().enumerate().for_each(|(i, t)| t.name = format!("unseen_{i:02}"));
    v
}

impl Trajectory {
    /// The path run backwards (`NAME_rev`): the `reversed` set pushes where the shipped paths
    /// pull, a direction the task family of training (`env.targets.paths = "task"`) never draws.
    pub fn reversed(self) -> Trajectory {
        let end = *self.t.last().expect("a path has points");
        let t = self.t.iter().rev().map(|t| end - t).collect();
        Trajectory { name: format!("{}_rev", self.name), t, p: self.p.into_iter().rev().collect() }
    }
}

/// Speeds of the `fast` set, m/s (the shipped paths move at 0.3; training targets at most 0.5).
pub const FAST_SPEEDS_M_S: [f64; 3] = [0.4, 0.45, 0.5];

/// The `fast` set: `linear_lv1` and `slope_lv1` with time scaled so that they move at each
/// of `FAST_SPEEDS_M_S`, named `linear_lv1_v040` etc.
pub fn fast_set(exc: &ExcavatorParams) -> Result<Vec<Trajectory>, Error> {
    let mut out = Vec::new();
    for base in ["linear_lv1", "slope_lv1"] {
        let text = SHIPPED.iter().find(|(n, _)| *n == base).expect("a shipped path").1;
        let tr = Trajectory::parse(&format!("{base}.csv"), text, exc)?;
        for v in FAST_SPEEDS_M_S {
            let f = SHIPPED_SPEED_M_S / v;
            let name = format!("{base}_v{:03}", (v * 100.0).round() as u32);
            out.push(Trajectory { name, t: tr.t.iter().map(|t| t * f).collect(), p: tr.p.clone() });
        }
    }
    Ok(out)
}

/// One path per entry of `kinds` (`task::shapes`), at a speed drawn in `[v_min, v_max]` m/s
/// each, named `random_NN_shape`. Seeded: the same arguments give the same paths.
pub fn random_shape_paths(region: &WorkRegion, seed: u64, kinds: &[Shape], v_min: f64, v_max: f64) -> Vec<Trajectory> {
    let lines = shapes::random_shapes(region, seed, kinds, v_min, v_max);
    let name = |i: usize, k: Shape| format!("random_{i:02}_{}", k.name());
    lines
        .iter()
        .enumerate()
        .map(|(i, l)| Trajectory::polyline(&name(i, l.shape), &l.points, &l.holds, l.speed_m_s))
        .collect()
}

/// Seed of the `shapes` set of docs/results.md (never used in training).
const SHAPES_SEED: u64 = 2027;
/// Paths of each shape in the `shapes` set.
const SHAPES_PER_KIND: usize = 5;
/// Speeds of the `shapes` set, m/s (the paths a user brings: 0.1-0.45).
const SHAPES_SPEED_M_S: (f64, f64) = (0.1, 0.45);

/// The `shapes` set: 5 paths of each shape at 0.1-0.45 m/s, named `shapes_00_line`, ...
pub fn shapes_set(region: &WorkRegion) -> Vec<Trajectory> {
    let kinds = Shape::in_turn(Shape::ALL.len() * SHAPES_PER_KIND);
    let (lo, hi) = SHAPES_SPEED_M_S;
    let mut v = random_shape_paths(region, SHAPES_SEED, &kinds, lo, hi);
    v.iter_mut().zip(&kinds).enumerate().for_each(|(i, (t, k))| t.name = format!("shapes_{i:02}_{}", k.name()));
    v
}

/// A path of the task's family: start and end each within ±0.4 m of the shipped pull's
/// (`shipped_pulls`, one start and one end in the horizontal plane) in x and y, the start's
/// level in [-1, 0.7] m, flat (linear) or rising 0.5-1.2 m (slope) with even odds, at 0.2-0.4
/// m/s (the shipped: levels -0.9..0.6 m, rise 0 or 1 m, 0.3 m/s); the whole pull inside
/// `region`. (start, end, speed m/s).
pub fn task_path(region: &WorkRegion, rng: &mut ChaCha8Rng) -> (Vector3<f64>, Vector3<f64>, f64) {
    let (from, to) = shipped_pulls()[0];
    let jitter = |rng: &mut ChaCha8Rng| rng.random_range(-0.4..=0.4);
    for _ in 0..64 {
        let z0 = rng.random_range(-1.0..=0.7);
        let rise = if rng.random_bool(0.5) { 0.0 } else { rng.random_range(0.5..=1.2) };
        let start = Vector3::new(from.x + jitter(rng), from.y + jitter(rng), z0);
        let end = Vector3::new(to.x + jitter(rng), to.y + jitter(rng), z0 + rise);
        let speed = rng.random_range(0.2..=0.4);
        if region.contains_segment(&start, &end) {
            return (start, end, speed);
        }
    }
    // a region that holds none of the family: its centre, still
    let c = region.sample(rng);
    (c, c, SHIPPED_SPEED_M_S)
}

/// Seed of the `family` set (never used in training).
const FAMILY_SEED: u64 = 2028;

/// The `family` set: 10 seeded draws of the task family (`task_path`: the shipped
/// pull moved, raised, tilted, sped up or slowed down), `family_00` ...: paths like those a
/// run trained with `env.targets.paths = "task"` saw, but not those.
pub fn family_set(region: &WorkRegion) -> Vec<Trajectory> {
    family_paths(region, FAMILY_SEED, 10)
}

/// `n` seeded draws of `task_path`, named `family_NN`.
fn family_paths(region: &WorkRegion, seed: u64, n: usize) -> Vec<Trajectory> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let (a, b, v) = task_path(region, &mut rng);
            Trajectory::line(&format!("family_{i:02}"), a, b, v, 0.25)
        })
        .collect()
}

/// The speed of the shipped paths, m/s.
pub const SHIPPED_SPEED_M_S: f64 = 0.3;

/// The shipped paths' (first, last) points, m, in `SHIPPED` order: each is one straight pull.
pub fn shipped_pulls() -> &'static [(Vector3<f64>, Vector3<f64>)] {
    static PULLS: std::sync::OnceLock<Vec<(Vector3<f64>, Vector3<f64>)>> = std::sync::OnceLock::new();
    PULLS.get_or_init(|| {
        let exc = ExcavatorParams::default();
        let parse = |(n, text): &(&str, &str)| Trajectory::parse(n, text, &exc).expect("the shipped paths parse");
        SHIPPED.iter().map(parse).map(|t| (t.p[0], *t.p.last().unwrap())).collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exc() -> ExcavatorParams {
        ExcavatorParams::default()
    }

    fn err(text: &str) -> String {
        Trajectory::parse("x.csv", text, &exc()).unwrap_err().to_string()
    }

    #[test]
    fn every_shipped_file_loads_is_reachable_non_radial_and_realistic() {
        let all = Trajectory::resolve("all", &exc()).unwrap();
        assert_eq!(all.len(), 7);
        for tr in &all {
            let speed = (tr.p[tr.p.len() - 1] - tr.p[0]).norm() / tr.duration_s();
            assert!((0.2..=0.5).contains(&speed), "{}: {speed} m/s", tr.name);
            let az0 = tr.p[0].y.atan2(tr.p[0].x);
            let az1 = tr.p.last().unwrap().y.atan2(tr.p.last().unwrap().x);
            assert!((az0 - az1).abs() > 10f64.to_radians(), "{} must need swing", tr.name);
            assert!(tr.p.iter().all(|p| WorkRegion::default().contains(p)), "{} in region", tr.name);
        }
        assert_eq!(Trajectory::resolve("linear", &exc()).unwrap().len(), 4);
        assert_eq!(Trajectory::resolve("slope", &exc()).unwrap().len(), 3);
        // the fast set: the same points, time scaled to the speed in the name
        let fast = Trajectory::resolve("fast", &exc()).unwrap();
        assert_eq!(fast.len(), 6);
        let base = &Trajectory::resolve("linear_lv1", &exc()).unwrap()[0];
        let f040 = fast.iter().find(|t| t.name == "linear_lv1_v040").unwrap();
        assert_eq!(f040.p, base.p);
        assert!((f040.duration_s() * 0.4 - base.duration_s() * 0.3).abs() < 1e-9);
        // the reversed set: each path backwards, same duration, its end first
        let rev = Trajectory::resolve("reversed", &exc()).unwrap();
        assert_eq!(rev.len(), 7);
        let r = rev.iter().find(|t| t.name == "linear_lv1_rev").unwrap();
        assert_eq!((r.p[0], *r.p.last().unwrap()), (*base.p.last().unwrap(), base.p[0]));
        assert!((r.duration_s() - base.duration_s()).abs() < 1e-12 && r.t.windows(2).all(|w| w[1] > w[0]));
        assert!((r.at(r.duration_s() - 1.0) - base.at(1.0)).norm() < 1e-9);
    }

    #[test]
    fn interpolates_linearly_and_holds_ends() {
        let tr = Trajectory::parse("a.csv", "t,x,y,z\n0,5,0,0\n2,7,0,1\n", &exc()).unwrap();
        assert_eq!(tr.at(1.0), Vector3::new(6.0, 0.0, 0.5));
        assert_eq!(tr.at(-3.0), Vector3::new(5.0, 0.0, 0.0));
        assert_eq!(tr.at(9.0), Vector3::new(7.0, 0.0, 1.0));
        assert_eq!(tr.name, "a");
    }

    #[test]
    fn rejects_bad_files_with_line_and_reason() {
        assert!(err("").contains("header"), "{}", err(""));
        assert!(err("t,x,y\n0,5,0\n").contains("line 1: header"));
        assert!(err("t,x,y,z\n0,5,0,0\n1,5,0\n").contains("line 3: expected 4 columns"));
        assert!(err("t,x,y,z\n0,5,0,0\n1,5,0,0,0\n").contains("line 3: expected 4 columns"));
        assert!(err("t,x,y,z\n0,5,0,0\n1,abc,0,0\n").contains("line 3: column x: `abc` is not a number"));
        assert!(err("t,x,y,z\n0,5,0,0\n1,NaN,0,0\n").contains("line 3: column x: `NaN` is not finite"));
        assert!(err("t,x,y,z\n0,5,0,0\n1,5,inf,0\n").contains("not finite"));
        assert!(err("t,x,y,z\n0,5,0,0\n0,5,0,0\n").contains("line 3: time must increase"));
        assert!(err("t,x,y,z\n1,5,0,0\n2,5,0,0\n").contains("line 2: time must start at 0"));
        assert!(err("# c\nt,x,y,z\n0,5,0,0\n1,30,0,0\n").contains("line 4: point (30, 0, 0) m is unreachable"));
        assert!(err("t,x,y,z\n0,5,0,0\n").contains("at least 2 rows"));
    }

    /// The shipped paths share one pull in the horizontal plane, the family's centre.
    #[test]
    fn the_shipped_paths_share_one_pull() {
        let (from, to) = shipped_pulls()[0];
        for (n, (s, e)) in SHIPPED.iter().map(|(n, _)| n).zip(shipped_pulls()) {
            assert_eq!([s.x, s.y, e.x, e.y], [from.x, from.y, to.x, to.y], "{n}");
        }
        assert_eq!([from.x, from.y, to.x, to.y], [7.5, 2.0, 4.5, -1.0]);
    }

    /// The family set: reproducible straight pulls inside and reachable, flat and rising ones,
    /// none a shipped path.
    #[test]
    fn the_family_set_is_reproducible_pulls_not_the_shipped() {
        let r = WorkRegion::default();
        let (a, b) = (family_set(&r), family_set(&r));
        assert_eq!(a.len(), 10);
        let pulls = shipped_pulls();
        let mut flat = 0;
        for (x, y) in a.iter().zip(&b) {
            assert_eq!((&x.name, &x.p, &x.t), (&y.name, &y.p, &y.t));
            let (s, e) = (x.p[0], *x.p.last().unwrap());
            assert!(r.contains_segment(&s, &e) && x.p.iter().all(|p| exc().inverse_vertical(p).is_ok()), "{}", x.name);
            assert!(e.x < s.x && e.y < s.y && e.z >= s.z, "{}: a pull", x.name);
            assert!(pulls.iter().all(|(ps, pe)| (ps - s).norm() > 0.05 || (pe - e).norm() > 0.05), "{}", x.name);
            flat += usize::from(e.z == s.z);
        }
        assert!((1..10).contains(&flat), "{flat} flat of 10");
    }

    /// Validation follows the training targets: task-family pulls for a task-trained run,
    /// random lines otherwise; never a path of the `family` set it is reported beside.
    #[test]
    fn validation_is_drawn_like_the_training_targets_and_held_out() {
        let r = WorkRegion::default();
        let (fam, lines, held) = (validation_set(&r, true), validation_set(&r, false), family_set(&r));
        assert_eq!((fam.len(), lines.len()), (8, 8));
        let (from, to) = shipped_pulls()[0];
        for v in &fam {
            let (s, e) = (v.p[0], *v.p.last().unwrap());
            assert!(v.name.starts_with("val_") && r.contains_segment(&s, &e), "{}", v.name);
            // within the family's ±0.4 m of the shipped pull in x and y
            assert!([s.x - from.x, s.y - from.y, e.x - to.x, e.y - to.y].iter().all(|d| d.abs() <= 0.4), "{}", v.name);
            assert!(held.iter().all(|h| h.p != v.p), "{} is a family path", v.name);
        }
        // random lines range over the region, far beyond the family's pull
        assert!(lines.iter().any(|v| (v.p[0] - from).norm() > 1.0), "random lines");
    }

    #[test]
    fn the_shapes_set_is_reproducible_inside_and_at_one_speed_per_path() {
        let r = WorkRegion::default();
        let (a, b) = (shapes_set(&r), shapes_set(&r));
        assert_eq!(a.len(), 40);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!((&x.name, &x.p, &x.t), (&y.name, &y.p, &y.t));
            assert!(x.p.windows(2).all(|w| r.contains_segment(&w[0], &w[1])), "{} inside", x.name);
            assert!(x.p.iter().all(|p| exc().inverse_vertical(p).is_ok()), "{} reachable", x.name);
            // every moving segment at one speed in the set's range; holds do not move
            let speeds: Vec<f64> = (1..x.t.len())
                .map(|i| (x.p[i] - x.p[i - 1]).norm() / (x.t[i] - x.t[i - 1]))
                .filter(|&v| v > 1e-9)
                .collect();
            let v = speeds[0];
            let (lo, hi) = SHAPES_SPEED_M_S;
            assert!((lo..=hi).contains(&v), "{}: {v} m/s", x.name);
            assert!(speeds.iter().all(|s| (s - v).abs() < 1e-9 * v), "{}: one speed", x.name);
        }
        for (i, k) in Shape::ALL.iter().enumerate() {
            assert!(a[i].name.ends_with(k.name()), "{} is a {}", a[i].name, k.name());
        }
        // stop-and-go holds twice: two rows at the same point, 1-2 s apart
        let sg = &a[4];
        let holds: Vec<f64> =
            (1..sg.t.len()).filter(|&i| sg.p[i] == sg.p[i - 1]).map(|i| sg.t[i] - sg.t[i - 1]).collect();
        assert!(holds.len() == 2 && holds.iter().all(|h| (1.0..=2.0).contains(h)), "{holds:?}");
    }

    #[test]
    fn random_lines_are_reproducible_and_inside() {
        let r = WorkRegion::default();
        let a = random_lines(&r, 7, 20, 0.1, 0.4, 1.0);
        let b = random_lines(&r, 7, 20, 0.1, 0.4, 1.0);
        assert_eq!(a.len(), 20);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.p, y.p);
            assert!(x.p.iter().all(|p| exc().inverse_vertical(p).is_ok()));
        }
    }
}
