//! A machine log: at the control rate, the commands and the joint angles read, optionally the
//! tip. Row r holds the time t_r, the commands u_r held over the control period that ends at
//! t_r, and the readings at t_r (the convention of `eval --out`; a logger that writes the
//! command it sends at t_r beside the angles it reads then gives a fit one period later).
//! Several logs concatenated, with their header lines repeated, are one log; a `t_s` that
//! does not increase starts a new segment. A joint the logger does not record has neither
//! column (`u_J`, `q_J_rad`): `joints` says which are there, the others read 0.

use crate::error::Error;
use crate::limits::{self, quote};
use crate::sim::N_JOINTS;

/// Columns a log must have, and the optional tip.
pub const TIME: &str = "t_s";
pub const COMMANDS: [&str; N_JOINTS] = ["u_swing", "u_boom", "u_arm", "u_bucket"];
pub const ANGLES: [&str; N_JOINTS] = ["q_swing_rad", "q_boom_rad", "q_arm_rad", "q_bucket_rad"];
pub const TIP: [&str; 3] = ["tip_x_m", "tip_y_m", "tip_z_m"];

/// Largest |angle| of boom, arm and bucket a log may read, rad (one revolution).
pub const MAX_ANGLE_RAD: f64 = std::f64::consts::TAU;
/// Largest |coordinate| of the tip a log may read, m (the longest reach of any excavator is
/// under 40 m).
pub const MAX_TIP_M: f64 = 100.0;
/// Largest |t_s|, s: a Unix time in seconds fits (317 years), and steps of 1 ms stay exact to
/// 1e-6 s; a clock in ms or ns beyond it is refused, not read as steps of 0.
pub const MAX_TIME_S: f64 = 1e10;

/// A stretch of rows at one constant control period.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Segment {
    pub t_s: Vec<f64>,
    /// Commands, normalised [-1, 1].
    pub u: Vec<[f64; N_JOINTS]>,
    /// Joint angles read, rad.
    pub q: Vec<[f64; N_JOINTS]>,
    /// Tip read, m (empty when the log has no tip columns).
    pub tip: Vec<[f64; 3]>,
}

impl Segment {
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    pub fn push(&mut self, t_s: f64, u: [f64; N_JOINTS], q: [f64; N_JOINTS], tip: Option<[f64; 3]>) {
        self.t_s.push(t_s);
        self.u.push(u);
        self.q.push(q);
        self.tip.extend(tip);
    }

    /// The smallest and largest reading of joint `j`, rad.
    pub fn extremes(&self, j: usize) -> (f64, f64) {
        self.q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| (lo.min(q[j]), hi.max(q[j])))
    }
}

/// A log: its segments and their common control period.
#[derive(Clone, Debug, PartialEq)]
pub struct Log {
    pub segments: Vec<Segment>,
    /// Control period, s.
    pub dt_s: f64,
    /// The joints the log records (swing, boom, arm, bucket).
    pub joints: [bool; N_JOINTS],
    /// The largest deviation of a sample step from the period, % of it, where the
    /// timestamps jittered by more than `EXACT_STEP` and the rows were put on the period's
    /// grid (`retime`); 0 for a log on its grid.
    pub jitter_percent: f64,
}

impl Log {
    pub fn has_tip(&self) -> bool {
        self.segments.iter().all(|s| s.tip.len() == s.len())
    }

    /// The smallest and largest reading of joint `j` over every segment, rad.
    pub fn extremes(&self, j: usize) -> (f64, f64) {
        let each = self.segments.iter().map(|s| s.extremes(j));
        each.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| (lo.min(a), hi.max(b)))
    }

    pub fn rows(&self) -> usize {
        self.segments.iter().map(Segment::len).sum()
    }

    /// The log at `dt_s`, a whole multiple k of its period: every k-th row's readings, the
    /// commands averaged over the k periods that make up the new one (a valve command held
    /// for part of a period counts for that part); the rows before a segment's first whole
    /// period are dropped. The log as it is when its period is `dt_s` or longer.
    pub fn resampled(&self, file: &str, dt_s: f64) -> Result<Self, Error> {
        let ratio = dt_s / self.dt_s;
        if ratio <= 1.0 + 1e-9 {
            return Ok(self.clone());
        }
        let k = ratio.round();
        if (ratio - k).abs() > CLOCK_TOLERANCE * k || k > 1e6 {
            return Err(Error::Input(format!(
                "{file}: a sample period of {} s, not a whole fraction of the control period {dt_s} s: resample the \
                 log to a divisor of it (0.01, 0.025, 0.05 s, ...)",
                self.dt_s
            )));
        }
        let k = k as usize;
        let segments = self
            .segments
            .iter()
            .map(|s| {
                let mut out = Segment::default();
                for r in (0..s.len()).step_by(k) {
                    let u = if r == 0 {
                        s.u[0]
                    } else {
                        let sum = s.u[r + 1 - k..=r]
                            .iter()
                            .fold([0.0; N_JOINTS], |a, u| std::array::from_fn(|j| a[j] + u[j]));
                        sum.map(|x| x / k as f64)
                    };
                    out.push(s.t_s[r], u, s.q[r], s.tip.get(r).copied());
                }
                out
            })
            .filter(|s| s.len() > 1)
            .collect::<Vec<_>>();
        if segments.is_empty() {
            return Err(Error::Input(format!("{file}: no segment spans two control periods of {dt_s} s")));
        }
        Ok(Self { segments, dt_s, ..*self })
    }

    /// The first `rows` rows (whole segments, the last one cut).
    pub fn head(&self, rows: usize) -> Self {
        let mut left = rows;
        let mut segments = Vec::new();
        for s in &self.segments {
            if left < 2 {
                break;
            }
            let n = s.len().min(left);
            left -= n;
            let tip = if s.tip.is_empty() { Vec::new() } else { s.tip[..n].to_vec() };
            segments.push(Segment { t_s: s.t_s[..n].to_vec(), u: s.u[..n].to_vec(), q: s.q[..n].to_vec(), tip });
        }
        Self { segments, ..self.clone() }
    }

    /// The segments in van der Corput order (0, n/2, n/4, 3n/4, … of their index, read in
    /// binary reversed): every head of the result spreads over the whole log.
    pub fn spread(&self) -> Self {
        let n = self.segments.len();
        let bits = usize::BITS - n.saturating_sub(1).leading_zeros();
        let reversed = |i: usize| if bits == 0 { 0 } else { i.reverse_bits() >> (usize::BITS - bits) };
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| reversed(i));
        Self { segments: order.into_iter().map(|i| self.segments[i].clone()).collect(), ..self.clone() }
    }

    /// Whether joint `j` moves at least `travel_rad` each way over the log, counting the
    /// second-long windows that move beyond `MOVE_RAD` (the noise of readings sums to travel
    /// over many rows; a second of it does not reach 10 mrad).
    pub fn moves_both_ways(&self, j: usize, travel_rad: f64) -> bool {
        const MOVE_RAD: f64 = 0.01;
        let w = ((1.0 / self.dt_s).round() as usize).max(1);
        let (mut up, mut down) = (0.0, 0.0);
        for s in &self.segments {
            for r in (w..s.len()).step_by(w) {
                let d = s.q[r][j] - s.q[r - w][j];
                if d > MOVE_RAD {
                    up += d;
                } else if d < -MOVE_RAD {
                    down -= d;
                }
            }
        }
        up >= travel_rad && down >= travel_rad
    }

    /// Read and join the logs at `paths`, files or folders of `*.csv` files (in name order),
    /// as one log of all their segments: each with the same joints and sample period, all
    /// together bounded like one trajectory file (bytes and rows) and a trajectory folder
    /// (files).
    pub fn load_all(paths: &[std::path::PathBuf]) -> Result<Self, Error> {
        let mut files = Vec::new();
        for p in paths {
            if !p.is_dir() {
                files.push(p.clone());
                continue;
            }
            let d = p.display();
            let entries = std::fs::read_dir(p).map_err(|e| Error::Input(format!("{d}: cannot read: {e}")))?;
            let mut csv: Vec<_> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "csv"))
                .collect();
            if csv.is_empty() {
                return Err(Error::Input(format!("{d}: no .csv log files in this folder")));
            }
            csv.sort();
            files.extend(csv);
        }
        if files.len() > limits::MAX_TRAJECTORY_FILES {
            return Err(Error::Input(format!("{} log files, at most {}", files.len(), limits::MAX_TRAJECTORY_FILES)));
        }
        let bytes: u64 = files.iter().map(|f| std::fs::metadata(f).map_or(0, |m| m.len())).sum();
        if bytes > limits::MAX_TRAJECTORY_BYTES {
            return Err(Error::Input(format!(
                "{} log files of {} MiB together, at most {} MiB: identify a part of them",
                files.len(),
                bytes >> 20,
                limits::MAX_TRAJECTORY_BYTES >> 20
            )));
        }
        let mut joined: Option<Self> = None;
        for f in &files {
            let log = Self::load(f)?;
            let Some(first) = &mut joined else {
                joined = Some(log);
                continue;
            };
            let (name, first_name) = (f.display(), files[0].display());
            if log.joints != first.joints {
                let cols =
                    |j: [bool; N_JOINTS]| (0..N_JOINTS).filter(|&i| j[i]).map(|i| COMMANDS[i]).collect::<Vec<_>>();
                return Err(Error::Input(format!(
                    "{name}: its joints ({}) are not those of {first_name} ({})",
                    cols(log.joints).join(", "),
                    cols(first.joints).join(", ")
                )));
            }
            if (log.dt_s - first.dt_s).abs() > CLOCK_TOLERANCE * first.dt_s {
                return Err(Error::Input(format!(
                    "{name}: a sample period of {} s, {first_name}'s is {} s",
                    log.dt_s, first.dt_s
                )));
            }
            first.segments.extend(log.segments);
            first.jitter_percent = first.jitter_percent.max(log.jitter_percent);
            if first.rows() > limits::MAX_TRAJECTORY_ROWS {
                return Err(Error::Input(format!(
                    "{name}: the logs hold more than {} rows",
                    limits::MAX_TRAJECTORY_ROWS
                )));
            }
        }
        joined.ok_or_else(|| Error::Input("no log file given".into()))
    }

    /// Read `path` (bounded like a trajectory file).
    pub fn load(path: &std::path::Path) -> Result<Self, Error> {
        let text = limits::read_text_bounded(path, limits::MAX_TRAJECTORY_BYTES, "log file")?;
        Self::parse(&path.display().to_string(), &text)
    }

    /// Parse CSV text; `file` names the source in errors.
    pub fn parse(file: &str, text: &str) -> Result<Self, Error> {
        let bad = |line: u64, reason: String| Error::Input(format!("{file}: line {line}: {reason}"));
        // the csv reader counts a CRLF file's lines one short: read it as LF
        let text = if text.contains('\r') { std::borrow::Cow::Owned(text.replace("\r\n", "\n")) } else { text.into() };
        let mut rdr = csv::ReaderBuilder::new()
            .comment(Some(b'#'))
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let mut header: Option<(csv::StringRecord, Columns)> = None;
        let mut segments: Vec<Segment> = Vec::new();
        // the line of each non-empty segment's first row, for the messages
        let mut first_lines: Vec<u64> = Vec::new();
        let mut rows = 0usize;
        for rec in rdr.records() {
            let rec = rec.map_err(|e| bad(e.position().map_or(0, |p| p.line()), e.to_string()))?;
            let line = rec.position().map_or(0, |p| p.line());
            match &header {
                Some((h, _)) if *h == rec => {
                    segments.push(Segment::default()); // a repeated header: the next log
                    continue;
                }
                None => {
                    header = Some((rec.clone(), Columns::find(&rec).map_err(|r| bad(line, r))?));
                    segments.push(Segment::default());
                    continue;
                }
                Some(_) => {}
            }
            let cols = &header.as_ref().expect("set above").1;
            if rows == limits::MAX_TRAJECTORY_ROWS {
                return Err(bad(line, format!("more than {} rows", limits::MAX_TRAJECTORY_ROWS)));
            }
            rows += 1;
            let num = |name: &str, i: usize| -> Result<f64, Error> {
                let field = rec.get(i).ok_or_else(|| bad(line, format!("column {name} is missing")))?;
                limits::finite_field(field, name).map_err(|r| bad(line, r))
            };
            let t = num(TIME, cols.t)?;
            if t.abs() > MAX_TIME_S {
                let why = format!(
                    "column {TIME}: {} is beyond ±{MAX_TIME_S:e} s (a clock in ms or ns? t_s is seconds)",
                    limits::num(t)
                );
                return Err(bad(line, why));
            }
            let mut u = [0.0; N_JOINTS];
            let mut q = [0.0; N_JOINTS];
            for j in 0..N_JOINTS {
                let (Some(cu), Some(cq)) = (cols.u[j], cols.q[j]) else { continue };
                u[j] = num(COMMANDS[j], cu)?;
                if u[j].abs() > 1.0 {
                    return Err(bad(
                        line,
                        format!("column {}: {} is outside the command range [-1, 1]", COMMANDS[j], u[j]),
                    ));
                }
                q[j] = num(ANGLES[j], cq)?;
                // boom, arm and bucket turn less than a revolution (a logger may unwrap the swing)
                if j > 0 && q[j].abs() > MAX_ANGLE_RAD {
                    return Err(bad(
                        line,
                        format!(
                            "column {}: {} is beyond ±{MAX_ANGLE_RAD:.3} rad (angles in degrees? radians = degrees·π/180)",
                            ANGLES[j],
                            limits::num(q[j])
                        ),
                    ));
                }
            }
            let tip = match cols.tip {
                Some(c) => Some([num(TIP[0], c[0])?, num(TIP[1], c[1])?, num(TIP[2], c[2])?]),
                None => None,
            };
            if let Some(i) = tip.and_then(|p| p.iter().position(|x| x.abs() > MAX_TIP_M)) {
                let v = tip.expect("found in it")[i];
                let v = limits::num(v);
                return Err(bad(
                    line,
                    format!("column {}: {v} is beyond ±{MAX_TIP_M} m of the boom foot's frame", TIP[i]),
                ));
            }
            let seg = segments.last_mut().expect("a header opened one");
            if seg.t_s.last().is_some_and(|&last| t <= last) {
                segments.push(Segment::default()); // time went back: a new segment
            }
            let seg = segments.last_mut().expect("one is open");
            if seg.is_empty() {
                first_lines.push(line);
            }
            seg.push(t, u, q, tip);
        }
        segments.retain(|s| !s.is_empty());
        if segments.is_empty() {
            return Err(Error::Input(format!("{file}: no rows")));
        }
        let (dt_s, jitter) = control_period(file, &segments, &first_lines)?;
        let joints = header.as_ref().expect("rows follow a header").1.u.map(|c| c.is_some());
        if jitter > EXACT_STEP {
            segments = segments.iter().map(|s| retime(s, dt_s)).filter(|s| s.len() > 1).collect();
        }
        Ok(Self { segments, dt_s, joints, jitter_percent: if jitter > EXACT_STEP { 100.0 * jitter } else { 0.0 } })
    }

    /// The log as CSV (the columns `excite` writes).
    pub fn to_csv(&self) -> String {
        let mut s = String::new();
        let js: Vec<usize> = (0..N_JOINTS).filter(|&j| self.joints[j]).collect();
        for seg in &self.segments {
            let mut cols = vec![TIME];
            cols.extend(js.iter().map(|&j| COMMANDS[j]));
            cols.extend(js.iter().map(|&j| ANGLES[j]));
            if seg.tip.len() == seg.len() {
                cols.extend(TIP);
            }
            s += &cols.join(",");
            s += "\n";
            for r in 0..seg.len() {
                let mut row = vec![seg.t_s[r]];
                row.extend(js.iter().map(|&j| seg.u[r][j]));
                row.extend(js.iter().map(|&j| seg.q[r][j]));
                row.extend(seg.tip.get(r).into_iter().flatten());
                s += &row.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",");
                s += "\n";
            }
        }
        s
    }
}

/// Where the needed columns are in a header.
struct Columns {
    t: usize,
    /// Per joint, its command and angle columns, both or neither.
    u: [Option<usize>; N_JOINTS],
    q: [Option<usize>; N_JOINTS],
    tip: Option<[usize; 3]>,
}

impl Columns {
    fn find(header: &csv::StringRecord) -> Result<Self, String> {
        let at = |name: &str| header.iter().position(|h| h == name);
        let read = std::iter::once(&TIME).chain(&COMMANDS).chain(&ANGLES).chain(&TIP);
        if let Some(name) = read.into_iter().find(|&&n| header.iter().filter(|h| *h == n).count() > 1) {
            return Err(format!("the header names column `{name}` more than once"));
        }
        let need = |name: &str| {
            at(name).ok_or_else(|| {
                let cols: Vec<&str> = header.iter().collect();
                format!("the header has no column `{name}` (found `{}`)", quote(&cols.join(",")))
            })
        };
        let t = need(TIME)?;
        let (u, q) = (COMMANDS.map(at), ANGLES.map(at));
        for j in 0..N_JOINTS {
            match (u[j], q[j]) {
                (Some(_), None) => need(ANGLES[j]).map(|_| ())?,
                (None, Some(_)) => need(COMMANDS[j]).map(|_| ())?,
                _ => {}
            }
        }
        if u.iter().all(Option::is_none) {
            need(COMMANDS[1])?; // no joint at all: name the first a logger usually has
        }
        let tip = match TIP.map(at) {
            [Some(x), Some(y), Some(z)] => Some([x, y, z]),
            [None, None, None] => None,
            _ => return Err("tip columns must be all three of tip_x_m, tip_y_m, tip_z_m or none".into()),
        };
        Ok(Self { t, u, q, tip })
    }
}

/// A log whose every step is within this fraction of its period is on its grid as it is.
const EXACT_STEP: f64 = 0.01;
/// Two sample periods this close (a fraction) are one: a logger's clock runs some ppm off its
/// raster (10 ms rasters logged at 9.99989-9.99994 ms), which no fit can tell from 10 ms.
pub const CLOCK_TOLERANCE: f64 = 1e-3;

/// The timestamp jitter a log may have, a fraction of its period: a longer or shorter step
/// is rows missing or doubled, not jitter.
pub const MAX_JITTER: f64 = 0.25;

/// The one sample period of every segment (the median step) and the largest deviation of a
/// step from it, a fraction of it: at most `MAX_JITTER`. `first_lines[k]` is the line of
/// segment k's first row (rows of a segment are one a line).
fn control_period(file: &str, segments: &[Segment], first_lines: &[u64]) -> Result<(f64, f64), Error> {
    let mut steps: Vec<f64> = segments.iter().flat_map(|s| s.t_s.windows(2).map(|w| w[1] - w[0])).collect();
    if steps.is_empty() {
        return Err(Error::Input(format!("{file}: needs at least 2 rows in a segment to tell its control period")));
    }
    steps.sort_by(f64::total_cmp);
    // the median step, to the nanosecond (times written in decimal are not exact)
    let dt = (steps[steps.len() / 2] * 1e9).round() / 1e9;
    let (lo, hi) = limits::CONTROL_DT_S;
    if !(lo..=hi).contains(&dt) {
        return Err(Error::Input(format!("{file}: a control period of {dt} s, outside {lo}..{hi} s")));
    }
    let mut jitter = 0f64;
    for (k, s) in segments.iter().enumerate() {
        let off = |w: &[f64]| ((w[1] - w[0]) / dt - 1.0).abs();
        if let Some(i) = s.t_s.windows(2).position(|w| off(w) > MAX_JITTER) {
            return Err(Error::Input(format!(
                "{file}: line {}: t_s goes from {} to {} s, the log's sample period is {dt} s; identify takes a \
                 timestamp jitter of up to {:.0} % of it, not rows missing or doubled (split the log there)",
                first_lines[k] + i as u64 + 1,
                s.t_s[i],
                s.t_s[i + 1],
                100.0 * MAX_JITTER
            )));
        }
        jitter = s.t_s.windows(2).map(off).fold(jitter, f64::max);
    }
    Ok((dt, jitter))
}

/// Segment `s` on the grid t_0 + i·dt of its own start: angles and tip linear between the
/// two rows around each grid time, the command the one last set at or before it (a valve
/// command holds until the next is sent).
fn retime(s: &Segment, dt: f64) -> Segment {
    let mut out = Segment::default();
    let (t0, n) = (s.t_s[0], s.len());
    let steps = ((s.t_s[n - 1] - t0) / dt + 1e-9).floor() as usize;
    let mut k = 0;
    for i in 0..=steps {
        let t = t0 + i as f64 * dt;
        while k + 2 < n && s.t_s[k + 1] <= t {
            k += 1;
        }
        let b = (k + 1).min(n - 1);
        let w = if b > k { ((t - s.t_s[k]) / (s.t_s[b] - s.t_s[k])).clamp(0.0, 1.0) } else { 0.0 };
        let u = if w >= 1.0 { s.u[b] } else { s.u[k] };
        let q = std::array::from_fn(|j| s.q[k][j] + w * (s.q[b][j] - s.q[k][j]));
        let tip = (!s.tip.is_empty()).then(|| std::array::from_fn(|c| s.tip[k][c] + w * (s.tip[b][c] - s.tip[k][c])));
        out.push(t, u, q, tip);
    }
    out
}

#[cfg(test)]
mod tests;
