//! Fitting one joint of the hydraulic class: its own dead time d and lag τ, and a valve curve
//! tabulated per direction (speed against |u|, linear between knots).
//!
//! A piecewise-linear curve is a sum of hat functions φ_k(|u|) weighted by the speeds c_k at
//! the knots, and dead time and lag are linear, so for fixed (d, τ) the increments are linear
//! in the c_k: one least-squares solve gives the whole curve (variable projection), and only
//! (d, τ) are searched: d on the sub-step grid (coarse, then around the best), τ by golden
//! section. The curve is then projected onto the non-decreasing ones (isotonic regression).
//! Where motion starts falls between two knots of the grid: each direction's start is
//! searched there (golden section) at the found (d, τ), the curve 0 up to it.
//!
//! The pump and the boom's load that couple the joints are factors on each row's target
//! (coupling.rs); a joint's angle gain, one on each row's increment (angle.rs).

use super::fit::{JointData, LAG_RANGE_S, MAX_DEAD_TIME_S, Role, golden};
use nalgebra::{DMatrix, DVector};

/// Spacing of the knot grid in |u|.
const KNOT_STEP: f64 = 0.05;
/// A knot is kept when the commands near it add up to this long at it, s (a hat function's
/// weight summed over the fit rows, times the period); the curve is linear across the others.
const MIN_SUPPORT_S: f64 = 0.5;
/// Golden-section iterations over ln τ, and over a start of motion (within 0.1: to 3e-4).
const GOLDEN_ITERS: usize = 24;
const START_ITERS: usize = 12;
/// A start is searched below the first knot beyond this fraction of the limit, and knots
/// closer than `START_GAP` above it are dropped (the file's 4 digits keep them apart).
const START_FRACTION: f64 = 0.005;
const START_GAP: f64 = 1e-3;
/// Fit rows the (d, τ) search uses at most (the first ones); the final solve uses all.
pub const SEARCH_ROWS: usize = 8_000;

/// One direction's curve: 0 up to |u| = `start`, then linear to the knots |u| (all beyond
/// it) and the speed there, rad/s (non-decreasing).
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub start: f64,
    pub u: Vec<f64>,
    pub speed: Vec<f64>,
}

impl Curve {
    /// The fraction of the speed limit at |u| = `a`.
    pub fn fraction(&self, a: f64) -> f64 {
        let top = self.limit();
        if top.is_nan() || top <= 0.0 {
            return 0.0;
        }
        hats(self.start, &self.u, a.min(1.0)).into_iter().flatten().map(|(k, w)| w * self.speed[k]).sum::<f64>() / top
    }

    /// The speed limit: the speed at the last knot (the curve is flat beyond it), rad/s.
    pub fn limit(&self) -> f64 {
        self.speed.last().copied().unwrap_or(0.0)
    }

    /// The valve table: (|u|, fraction of the limit) from where motion starts to where it
    /// saturates; None when the joint does not move this way.
    pub fn table(&self) -> Option<Vec<[f64; 2]>> {
        let top = self.limit();
        if top.is_nan() || top <= 0.0 {
            return None;
        }
        let pts: Vec<[f64; 2]> = std::iter::once([self.start, 0.0])
            .chain(self.u.iter().zip(&self.speed).map(|(&u, &v)| [u, v / top]))
            .collect();
        // from the last point at 0 to the first at 1
        let start = pts.iter().rposition(|p| p[1] == 0.0).unwrap_or(0);
        let end = pts.iter().position(|p| p[1] >= 1.0).unwrap_or(pts.len() - 1);
        let mut t = pts[start..=end].to_vec();
        if let Some(last) = t.last_mut() {
            last[1] = 1.0;
        }
        Some(t)
    }
}

/// A fitted joint: dead time (sub-steps), lag, the curve each way, and the residual sum of
/// squares over the fit rows with the number of rows and of parameters.
#[derive(Clone, Debug)]
pub struct ChannelFit {
    pub delay: usize,
    pub lag_s: f64,
    pub pos: Curve,
    pub neg: Curve,
    pub ssr: f64,
    pub n: usize,
    pub params: usize,
}

impl ChannelFit {
    /// The channel's increments on `data` with the target's `gains`, per segment and row,
    /// before the angle gain.
    pub fn increments(&self, data: &JointData, gains: Option<&Gains>) -> Vec<Vec<f64>> {
        let rows: Vec<usize> = data.segments.iter().map(|(_, y, _)| y.len()).collect();
        let input = inputs(data, (self.pos.start, &self.pos.u), (self.neg.start, &self.neg.u), gains, &rows);
        let c: Vec<f64> = self.pos.speed.iter().chain(&self.neg.speed).copied().collect();
        predict(data, &input, &c, (self.delay, self.lag_s))
    }
}

/// The knots kept in one direction (`sign` ±1): those of the grid the fit rows' commands
/// support (see `MIN_SUPPORT_S`).
fn knots(data: &JointData, sign: f64) -> Vec<f64> {
    let steps = (1.0 / KNOT_STEP).round() as usize;
    let grid: Vec<f64> = (1..=steps).map(|k| k as f64 * KNOT_STEP).collect();
    let mut support = vec![0.0; grid.len()];
    for (u, _, roles) in &data.segments {
        for (u, _) in u.iter().zip(roles).filter(|(_, r)| **r == Role::Fit) {
            for (k, w) in hats(0.0, &grid, (sign * u).clamp(0.0, 1.0)).into_iter().flatten() {
                support[k] += w;
            }
        }
    }
    let dt = data.h * data.substeps as f64;
    grid.iter().zip(&support).filter(|(_, s)| **s * dt >= MIN_SUPPORT_S).map(|(k, _)| *k).collect()
}

/// The (at most two) knots whose hat functions are non-zero at `a` and their weights; below
/// the first knot the curve falls linearly to 0 at a = `start`, beyond the last it is flat.
fn hats(start: f64, knots: &[f64], a: f64) -> Row {
    if a <= start || knots.is_empty() {
        return [None, None];
    }
    let i = knots.partition_point(|&k| k <= a);
    if i == 0 {
        [Some((0, (a - start) / (knots[0] - start))), None]
    } else if i == knots.len() {
        [Some((i - 1, 1.0)), None]
    } else {
        let w = (a - knots[i - 1]) / (knots[i] - knots[i - 1]);
        [Some((i - 1, 1.0 - w)), Some((i, w))]
    }
}

/// A row's command as at most two (column, weight) pairs: the hat functions it falls between.
type Row = [Option<(usize, f64)>; 2];

/// One direction's basis: where motion starts and the knots beyond it.
type Basis<'a> = (f64, &'a [f64]);

/// A channel's timing and starts held fixed: dead time (sub-steps), lag, start each way.
pub type Held = (usize, f64, [f64; 2]);

/// Per segment, per row: the factor on the speed target toward larger and smaller angles (the
/// pump's share and the load; 1 when neutral).
pub type Gains = Vec<Vec<[f64; 2]>>;

/// The rows of each segment `normal` reads for its first `max_rows` fit rows: it stops at the
/// row that would be one more, and reads no row after the one it is at.
pub fn rows_read(data: &JointData, max_rows: usize) -> Vec<usize> {
    let mut n = 0;
    data.segments
        .iter()
        .map(|(_, y, roles)| {
            for (r, role) in roles.iter().enumerate().take(y.len()).skip(1) {
                if n >= max_rows {
                    return r;
                }
                n += usize::from(*role == Role::Fit);
            }
            y.len()
        })
        .collect()
}

/// The columns' inputs per segment, its first `rows[i]` rows: per row, the (column, weight)
/// pairs of its command, the positive direction's knots first, then the negative's (input
/// -φ_k(-u)), times the gains; each direction (its start, its knots).
fn inputs(data: &JointData, pos: Basis, neg: Basis, gains: Option<&Gains>, rows: &[usize]) -> Vec<Vec<Row>> {
    data.segments
        .iter()
        .enumerate()
        .map(|(i, (u, _, _))| {
            u[..rows[i]]
                .iter()
                .enumerate()
                .map(|(r, &u)| {
                    let g = gains.map_or([1.0; 2], |g| g[i][r]);
                    if u > 0.0 {
                        hats(pos.0, pos.1, u.min(1.0)).map(|h| h.map(|(k, w)| (k, w * g[0])))
                    } else {
                        hats(neg.0, neg.1, (-u).min(1.0)).map(|h| h.map(|(k, w)| (pos.1.len() + k, -w * g[1])))
                    }
                })
                .collect()
        })
        .collect()
}

/// The normal equations of the increments at (d, τ) over the fit rows (the first `max_rows`):
/// (AᵀA, Aᵀy, yᵀy, n), A's column k the response to column k's input times the row's angle
/// gain (`JointData::out_gain`).
fn normal(
    data: &JointData,
    input: &[Vec<Row>],
    cols: usize,
    delay: usize,
    lag_s: f64,
    max_rows: usize,
) -> (DMatrix<f64>, DVector<f64>, f64, usize) {
    let mut ata = vec![0.0; cols * cols]; // AᵀA's lower triangle, row-major
    let mut aty = DVector::zeros(cols);
    let (mut yy, mut n) = (0.0, 0usize);
    let mut scaled = vec![0.0; cols];
    respond(data, input, cols, (delay, lag_s), |i, r, y, a, nz| {
        if n >= max_rows {
            return false;
        }
        if data.segments[i].2[r] == Role::Fit {
            // the row's responses times its angle gain, once per row
            let a = match &data.out_gain {
                Some(o) => {
                    nz.iter().for_each(|&c| scaled[c] = o[i][r] * a[c]);
                    &scaled[..]
                }
                None => a,
            };
            for (k, &ci) in nz.iter().enumerate() {
                let (ai, row) = (a[ci], &mut ata[ci * cols..(ci + 1) * cols]);
                aty[ci] += ai * y;
                for &cj in &nz[..=k] {
                    row[cj] += ai * a[cj];
                }
            }
            yy += y * y;
            n += 1;
        }
        true
    });
    let ata = DMatrix::from_fn(cols, cols, |i, j| ata[i.max(j) * cols + i.min(j)]);
    (ata, aty, yy, n)
}

/// The channel's increments at (d, τ) with the speeds `c` at the columns, per segment and row,
/// without the angle gain (0 in row 0).
fn predict(data: &JointData, input: &[Vec<Row>], c: &[f64], (delay, lag_s): (usize, f64)) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = data.segments.iter().map(|(_, y, _)| vec![0.0; y.len()]).collect();
    respond(data, input, c.len(), (delay, lag_s), |i, r, _, a, nz| {
        out[i][r] = nz.iter().map(|&k| a[k] * c[k]).sum();
        true
    });
    out
}

/// Each row's response to every column's input at (d, τ): `visit(segment, row, y, a, nz)`
/// with a's non-zero columns nz, rows in order, until it answers false.
fn respond(
    data: &JointData,
    input: &[Vec<Row>],
    cols: usize,
    (delay, lag_s): (usize, f64),
    mut visit: impl FnMut(usize, usize, f64, &[f64], &[usize]) -> bool,
) {
    let s = data.substeps;
    let (m, first) = (delay / s, delay % s); // d = m·S + s₀: s₀ sub-steps of x_{r-m-1}, then x_{r-m}
    let beta = if lag_s > 0.0 { (-data.h / lag_s).exp() } else { 0.0 };
    // Σ_{i=1}^{n} v_i and v_n after n sub-steps of constant x from v: n·x + (v - x)·g(n), x + (v - x)·βⁿ
    let g = |n: usize| if beta == 0.0 { 0.0 } else { beta * (1.0 - beta.powi(n as i32)) / (1.0 - beta) };
    let (g1, g2, b1, b2) = (g(first), g(s - first), beta.powi(first as i32), beta.powi((s - first) as i32));
    let mut v = vec![0.0; cols];
    let mut a = vec![0.0; cols];
    let mut nz: Vec<usize> = Vec::with_capacity(cols);
    let mut live = vec![false; cols];
    // the inputs x_{r-m-1} and x_{r-m} per column, scattered from the rows' (column, weight) pairs
    let mut x = [vec![0.0; cols], vec![0.0; cols]];
    for (i, ((_, y, _), inp)) in data.segments.iter().zip(input).enumerate() {
        v.iter_mut().for_each(|x| *x = 0.0);
        live.iter_mut().for_each(|x| *x = false);
        for (r, &y_r) in y.iter().enumerate().skip(1) {
            let periods = [r as isize - m as isize - 1, r as isize - m as isize];
            // the columns with input in this period become live; live ones stay so until their state decays
            for (x, p) in x.iter_mut().zip(periods) {
                if p >= 1 {
                    for &(k, w) in inp[p as usize].iter().flatten() {
                        x[k] += w;
                        live[k] = true;
                    }
                }
            }
            nz.clear();
            for c in 0..cols {
                if !live[c] {
                    continue;
                }
                let (x0, x1) = (x[0][c], x[1][c]);
                let sum0 = first as f64 * x0 + (v[c] - x0) * g1;
                let v0 = x0 + (v[c] - x0) * b1;
                let sum1 = (s - first) as f64 * x1 + (v0 - x1) * g2;
                v[c] = x1 + (v0 - x1) * b2;
                a[c] = (sum0 + sum1) * data.h;
                if x0 == 0.0 && x1 == 0.0 && v[c].abs() < 1e-13 {
                    live[c] = false; // decayed: its response is 0 until its input returns
                    v[c] = 0.0;
                }
                if a[c] != 0.0 {
                    nz.push(c);
                }
            }
            for (x, p) in x.iter_mut().zip(periods) {
                if p >= 1 {
                    inp[p as usize].iter().flatten().for_each(|&(k, _)| x[k] = 0.0);
                }
            }
            if !visit(i, r, y_r, &a, &nz) {
                return;
            }
        }
    }
}

/// The speeds at the knots that fit best, projected onto non-decreasing curves, and their
/// residual sum of squares.
fn solve(ata: &DMatrix<f64>, aty: &DVector<f64>, yy: f64, n_pos: usize) -> Option<(DVector<f64>, f64)> {
    let cols = aty.len();
    let scale = (0..cols).map(|i| ata[(i, i)]).sum::<f64>() / cols.max(1) as f64;
    if scale.is_nan() || scale <= 0.0 {
        return None;
    }
    // a light ridge keeps knots that only transients reach solvable
    let reg = ata + DMatrix::identity(cols, cols) * (1e-9 * scale);
    let mut c = reg.cholesky()?.solve(aty);
    let w: Vec<f64> = (0..cols).map(|i| ata[(i, i)]).collect();
    isotonic(&mut c.as_mut_slice()[..n_pos], &w[..n_pos]);
    isotonic(&mut c.as_mut_slice()[n_pos..], &w[n_pos..]);
    let ssr = yy - 2.0 * c.dot(aty) + (ata * &c).dot(&c);
    Some((c, ssr.max(0.0)))
}

/// Weighted isotonic regression in place (pool adjacent violators), anchored at 0 before the
/// first value: the non-decreasing, non-negative curve nearest in the weighted norm.
fn isotonic(x: &mut [f64], w: &[f64]) {
    // blocks of (mean, weight, length), the anchor 0 of infinite weight first
    let mut blocks: Vec<(f64, f64, usize)> = vec![(0.0, f64::INFINITY, 0)];
    for (&x, &w) in x.iter().zip(w) {
        blocks.push((x, w.max(1e-300), 1));
        while blocks.len() > 1 && blocks[blocks.len() - 2].0 > blocks[blocks.len() - 1].0 {
            let (b, a) = (blocks.pop().unwrap(), blocks.pop().unwrap());
            let mean = if a.1.is_infinite() { a.0 } else { (a.0 * a.1 + b.0 * b.1) / (a.1 + b.1) };
            blocks.push((mean, a.1 + b.1, a.2 + b.2));
        }
    }
    let mut i = 0;
    for (mean, _, len) in blocks {
        x[i..i + len].iter_mut().for_each(|v| *v = mean);
        i += len;
    }
}

impl JointData {
    /// The hydraulic class's best fit of this joint with the target's `gains` (None: neutral),
    /// its dead time (sub-steps), lag and starts searched, or held at `at`, its curve solved on
    /// the first `max_rows` fit rows; None when the fit rows hold no command that moves it in
    /// one of the directions.
    pub fn fit_channel(&self, gains: Option<&Gains>, at: Option<Held>, max_rows: usize) -> Option<ChannelFit> {
        let grid = self.knots.get_or_init(|| [knots(self, 1.0), knots(self, -1.0)]);
        if grid.iter().any(Vec::is_empty) {
            return None;
        }
        // a long log's rows beyond those the search and the solve read are never built
        let read = rows_read(self, if at.is_none() { max_rows.max(SEARCH_ROWS) } else { max_rows });
        // the curves at (d, τ) with motion from `starts`, on the first `rows` fit rows
        let fit = |(delay, lag_s, starts): Held, rows: usize| -> Option<ChannelFit> {
            let [pos, neg] =
                [0, 1].map(|i| grid[i].iter().copied().filter(|&k| k > starts[i] + START_GAP).collect::<Vec<f64>>());
            let input = inputs(self, (starts[0], &pos), (starts[1], &neg), gains, &read);
            let (ata, aty, yy, n) = normal(self, &input, pos.len() + neg.len(), delay, lag_s, rows);
            let (c, ssr) = solve(&ata, &aty, yy, pos.len())?;
            let curve = |i: usize, u: &[f64], c: &[f64]| Curve { start: starts[i], u: u.to_vec(), speed: c.to_vec() };
            let (cp, cn) = c.as_slice().split_at(pos.len());
            let (pos, neg, params) = (curve(0, &pos, cp), curve(1, &neg, cn), pos.len() + neg.len() + 4);
            Some(ChannelFit { delay, lag_s, pos, neg, ssr, n, params })
        };
        let at = match at {
            Some(at) => at,
            None => {
                let input = inputs(self, (0.0, &grid[0]), (0.0, &grid[1]), gains, &read);
                let (delay, lag_s) = self.search(&input, grid[0].len() + grid[1].len(), grid[0].len())?;
                let mut at = (delay, lag_s, [0.0; 2]);
                for i in 0..2 {
                    // below the first knot that moves beyond 0.5 % of the limit (a ridge's crumbs
                    // and a slow start below it), within two knots
                    let f = fit(at, SEARCH_ROWS)?;
                    let c = if i == 0 { &f.pos } else { &f.neg };
                    let first = c.speed.iter().position(|&v| v > START_FRACTION * c.limit())?;
                    let lo = if first < 2 { 0.0 } else { c.u[first - 2] };
                    let cost = |s: f64| {
                        let mut starts = at.2;
                        starts[i] = s;
                        fit((at.0, at.1, starts), SEARCH_ROWS).map_or(f64::INFINITY, |f| f.ssr)
                    };
                    at.2[i] = golden(cost, lo, c.u[first] - START_GAP, START_ITERS).1;
                }
                at
            }
        };
        let f = fit(at, max_rows)?;
        (f.pos.limit() > 0.0 && f.neg.limit() > 0.0).then_some(f)
    }

    /// The best (dead time in sub-steps, lag): the dead time a control period at a time, then
    /// every sub-step within a period of the best, the lag by golden section at each.
    fn search(&self, input: &[Vec<Row>], cols: usize, n_pos: usize) -> Option<(usize, f64)> {
        let cost = |delay: usize, lag_s: f64| -> f64 {
            let (ata, aty, yy, _) = normal(self, input, cols, delay, lag_s, SEARCH_ROWS);
            solve(&ata, &aty, yy, n_pos).map_or(f64::INFINITY, |(_, ssr)| ssr)
        };
        // golden section over ln τ in [lo, hi] at one dead time: (cost, τ)
        let best_lag = |delay: usize, lo: f64, hi: f64| {
            let (c, x) = golden(|x: f64| cost(delay, x.exp()), lo, hi, GOLDEN_ITERS);
            (c, x.exp())
        };
        let (lo, hi) = (LAG_RANGE_S.0.ln(), LAG_RANGE_S.1.ln());
        let max = (MAX_DEAD_TIME_S / self.h).round() as usize;
        let s = self.substeps;
        let coarse = (0..=max).step_by(s).map(|d| (d, best_lag(d, lo, hi))).min_by(|a, b| a.1.0.total_cmp(&b.1.0))?;
        let around = coarse.0.saturating_sub(s)..=(coarse.0 + s).min(max);
        let l0 = coarse.1.1.ln();
        let (delay, (_, lag_s)) = around
            .map(|d| (d, best_lag(d, (l0 - 1.0).max(lo), (l0 + 1.0).min(hi))))
            .chain(std::iter::once(coarse))
            .min_by(|a, b| a.1.0.total_cmp(&b.1.0))?;
        Some((delay, lag_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isotonic_pools_violators_and_keeps_order() {
        let mut x = [0.1, 0.3, 0.2, 0.5, -0.1];
        isotonic(&mut x, &[1.0; 5]);
        assert!(x.windows(2).all(|w| w[0] <= w[1]), "{x:?}");
        assert_eq!(x[0], 0.1);
        assert!(x[1..].iter().all(|v| (v - 0.225).abs() < 1e-12), "{x:?}");
        let mut neg = [-0.2, -0.1, 0.4];
        isotonic(&mut neg, &[1.0; 3]);
        assert_eq!(neg, [0.0, 0.0, 0.4]);
    }

    #[test]
    fn hats_interpolate_between_knots() {
        let k = [0.4, 0.5, 1.0];
        assert_eq!(hats(0.0, &k, 0.0), [None, None]);
        assert_eq!(hats(0.0, &k, 0.2), [Some((0, 0.5)), None]);
        let h = hats(0.0, &k, 0.75);
        assert_eq!(h[0].unwrap().0, 1);
        assert!((h[0].unwrap().1 - 0.5).abs() < 1e-12 && (h[1].unwrap().1 - 0.5).abs() < 1e-12);
        assert_eq!(hats(0.0, &k, 1.0), [Some((2, 1.0)), None]);
        // motion from 0.3: 0 up to it, then linear to the first knot
        assert_eq!(hats(0.3, &k, 0.3), [None, None]);
        assert_eq!(hats(0.3, &k, 0.35).map(|h| h.map(|(i, w)| (i, (w * 1e9).round() / 1e9))), [Some((0, 0.5)), None]);
    }
}
