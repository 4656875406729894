//! `identify --learned`: the learned actuator model's networks (sim/learned.rs) fitted on the
//! free run of the parametric class.
//!
//! The class free-runs each segment of the fit rows from its first reading, as `replay` runs
//! it; its angles θ^c and speeds v^c and the commands give each step's input x_j, which does
//! not depend on the network. On a window of W steps from reading θ(t0) the model predicts
//! θ̂(t) = θ(t0) + θ^c(t) - θ^c(t0) + h Σ_{t0 ≤ s < t} r_j(s) (multiple shooting), and the
//! loss is the mean of (θ̂ - θ)² over the window, whose gradient on r_j(s) is the reverse
//! cumulative sum 2h/N Σ_{t > s} (θ̂(t) - θ(t)): exact, as nothing feeds back. Every
//! `CHECK_EVERY` updates the same loss is taken on the held-out rows' windows, and the weights
//! where it was lowest are the fit (early stopping).

use super::log::Log;
use crate::nn::{Adam, AdamParams, Mlp, OutAct, par::Par};
use crate::sim::learned::{self, JointNet, LearnedActuator};
use crate::sim::{Machine, N_JOINTS};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// Steps of a free-run window: 10 s at 0.05 s, the horizon over which a drift must stay small.
const WINDOW: usize = 200;
/// Windows per update, and updates.
const BATCH: usize = 8;
const UPDATES: usize = 2000;
const ADAM: AdamParams = AdamParams { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 };
/// Shortest segment a window is drawn from, steps.
const MIN_STEPS: usize = 20;
/// Updates between two scores on the held-out rows.
const CHECK_EVERY: usize = 100;

/// One segment's free run of the class: per step the inputs, per state the class's angle and
/// the reading it is compared with (a sensor delay of d rows apart).
struct Run {
    /// (steps, n_in) row-major.
    x: Vec<f32>,
    /// Per state (steps + 1): θ^c_j and θ_j read.
    qc: Vec<f64>,
    qr: Vec<f64>,
}

impl Run {
    fn steps(&self) -> usize {
        self.qc.len() - 1
    }

    /// θ̂(t) - θ(t) on the window from reading t0, `c` the correction integrated since, rad.
    fn error(&self, t0: usize, t: usize, c: f64) -> f64 {
        self.qr[t0] + self.qc[t] - self.qc[t0] + c - self.qr[t]
    }
}

/// The rows of `log` from `from` on (a row count over the whole log), each segment's part a
/// segment of its own.
fn tail(log: &Log, from: usize) -> Log {
    let mut first = 0;
    let mut segments = Vec::new();
    for s in &log.segments {
        let a = from.saturating_sub(first).min(s.len());
        first += s.len();
        let mut t = s.clone();
        t.t_s.drain(..a);
        t.u.drain(..a);
        t.q.drain(..a);
        t.tip.drain(..a.min(t.tip.len()));
        segments.push(t);
    }
    Log { segments, ..log.clone() }
}

/// The class `m` free-run over each segment's rows before `holdout_from`, joint `j`'s inputs
/// and angles (what `replay` does with the same plant, row for row).
fn runs(m: &Machine, log: &Log, holdout_from: usize, j: usize) -> Vec<Run> {
    let n_in = learned::n_inputs(&log.joints);
    let delay = m.sensor.delay_steps(log.dt_s);
    let on = |k: usize| log.joints[k];
    let mut first = 0;
    let mut out = Vec::new();
    for s in &log.segments {
        let len = s.len().min(holdout_from.saturating_sub(first));
        first += s.len();
        if len < MIN_STEPS + delay + 1 {
            continue;
        }
        let mut plant = m.plant(log.dt_s);
        plant.reset(std::array::from_fn(|k| if on(k) { s.q[0][k] } else { super::replay::rest_angle(m, k) }));
        let u =
            |r: usize| -> [f64; N_JOINTS] { std::array::from_fn(|k| if on(k) && r >= 1 { s.u[r][k] } else { 0.0 }) };
        let states = len - delay;
        let mut run = Run { x: vec![0.0; (states - 1) * n_in], qc: vec![plant.q()[j]], qr: vec![s.q[delay][j]] };
        for i in 0..states - 1 {
            // step i applies row i + 1's command, the history the plant keeps before it
            let (q, v) = (plant.q()[j], plant.qdot()[j]);
            learned::features(
                &log.joints,
                |l| u((i + 1).saturating_sub(l)),
                q,
                v,
                &mut run.x[i * n_in..(i + 1) * n_in],
            );
            plant.step(&u(i + 1));
            run.qc.push(plant.q()[j]);
            run.qr.push(s.q[i + 1 + delay][j]);
        }
        out.push(run);
    }
    out
}

/// The networks of the joints of `log` fitted over the class `m`'s free run on the rows
/// before `holdout_from`; a joint without enough rows gets none. Deterministic in `seed`.
pub fn fit(m: &Machine, log: &Log, holdout_from: usize, seed: u64) -> LearnedActuator {
    let held_out = tail(log, holdout_from);
    let nets: Vec<Option<JointNet>> = (0..N_JOINTS)
        .into_par_iter()
        .map(|j| {
            let fit = if log.joints[j] { runs(m, log, holdout_from, j) } else { Vec::new() };
            (!fit.is_empty()).then(|| {
                let held = runs(m, &held_out, usize::MAX, j);
                let (pos, neg) = m.excavator.speed_limits(j);
                let scale = pos.max(neg) as f32;
                fit_joint((&fit, &held), learned::n_inputs(&log.joints), log.dt_s, scale, seed + j as u64)
            })
        })
        .collect();
    LearnedActuator { inputs: log.joints, nets: std::array::from_fn(|j| nets[j].clone()) }
}

/// The mean squared angle error of `net` over `runs` tiled in windows from a reading, rad².
fn window_loss(net: &JointNet, runs: &[Run], n_in: usize, h: f64) -> f64 {
    let mut buf = vec![0.0; n_in];
    let (mut sse, mut n) = (0.0, 0usize);
    for r in runs {
        for t0 in (0..r.steps()).step_by(WINDOW) {
            let mut c = 0.0;
            for s in 0..WINDOW.min(r.steps() - t0) {
                c += h * net.correction(&r.x[(t0 + s) * n_in..(t0 + s + 1) * n_in], &mut buf);
                sse += r.error(t0, t0 + s + 1, c).powi(2);
                n += 1;
            }
        }
    }
    sse / n.max(1) as f64
}

/// Joint `j`'s network fitted on the `fit` runs, stopped where the `held` runs score best.
fn fit_joint((runs, held): (&[Run], &[Run]), n_in: usize, h: f64, out_scale: f32, seed: u64) -> JointNet {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    // inputs standardised over every step of the fit
    let n: usize = runs.iter().map(Run::steps).sum();
    let col = |i: usize| runs.iter().flat_map(move |r| r.x.chunks_exact(n_in).map(move |x| x[i] as f64));
    let in_mean: Vec<f32> = (0..n_in).map(|i| (col(i).sum::<f64>() / n as f64) as f32).collect();
    let in_std: Vec<f32> = (0..n_in)
        .map(|i| {
            let m = in_mean[i] as f64;
            ((col(i).map(|x| (x - m).powi(2)).sum::<f64>() / n as f64).sqrt().max(1e-2)) as f32
        })
        .collect();
    let mut net = Mlp::<f32>::new(&learned::sizes(n_in), OutAct::Linear, &mut rng);
    // the last layer at zero: the fit starts at the class
    let (w_last, _) = net.layer_offsets(net.n_layers() - 1);
    net.params[w_last..].iter_mut().for_each(|p| *p = 0.0);
    let mut adam = Adam::new(ADAM, net.params.len());
    let rows = BATCH * WINDOW;
    // rows [0, rows) the inputs, [rows, 2 rows) the same at no command and no speed
    let mut ws = net.workspace(2 * rows);
    let mut d_out = DMatrix::<f32>::zeros(2 * rows, 1);
    let mut grads = vec![0.0f32; net.params.len()];
    let weights: Vec<usize> = runs.iter().map(|r| r.steps().saturating_sub(WINDOW) + 1).collect();
    let total: usize = weights.iter().sum();
    let mut windows = Vec::with_capacity(BATCH);
    let mut e = vec![0.0; WINDOW];
    let as_net = |p: &[f32]| JointNet::new(p.to_vec(), in_mean.clone(), in_std.clone(), out_scale);
    let mut best = (f64::INFINITY, net.params.clone());
    for update in 0..=UPDATES {
        if update % CHECK_EVERY == 0 && !held.is_empty() {
            let loss = window_loss(&as_net(&net.params), held, n_in, h);
            if loss < best.0 {
                best = (loss, net.params.clone());
            }
        }
        if update == UPDATES {
            break;
        }
        windows.clear();
        for _ in 0..BATCH {
            let mut pick = rng.random_range(0..total);
            let k = weights
                .iter()
                .position(|&w| {
                    pick < w || {
                        pick -= w;
                        false
                    }
                })
                .expect("within the total");
            windows.push((k, pick, WINDOW.min(runs[k].steps())));
        }
        let x = ws.input_mut();
        x.fill(0.0);
        let mut row = 0;
        for &(k, t0, w) in &windows {
            for s in 0..w {
                let xs = &runs[k].x[(t0 + s) * n_in..(t0 + s + 1) * n_in];
                for (i, v) in xs.iter().enumerate() {
                    let z = (v - in_mean[i]) / in_std[i];
                    x[(row + s, i)] = z;
                    // commands and speed at zero: only the angle stays
                    let rest = if i == learned::angle_input(n_in) { z } else { -in_mean[i] / in_std[i] };
                    x[(rows + row + s, i)] = rest;
                }
            }
            row += w;
        }
        net.forward(&mut ws);
        let y = ws.output();
        d_out.fill(0.0);
        let n_rows = row as f64;
        let mut row = 0;
        for &(k, t0, w) in &windows {
            let r = &runs[k];
            // e(s) = θ̂(t0+s+1) - θ(t0+s+1), then its reverse cumulative sum
            let mut c = 0.0;
            for s in 0..w {
                c += h * out_scale as f64 * (y[(row + s, 0)] - y[(rows + row + s, 0)]) as f64;
                e[s] = r.error(t0, t0 + s + 1, c);
            }
            let mut tail = 0.0;
            for s in (0..w).rev() {
                tail += e[s];
                let g = (2.0 * h * out_scale as f64 * tail / n_rows) as f32;
                d_out[(row + s, 0)] = g;
                d_out[(rows + row + s, 0)] = -g;
            }
            row += w;
        }
        net.backward(&mut ws, &d_out, Some(&mut grads), None, Par::InOrder);
        adam.step(&mut net.params, &grads);
    }
    let params = if held.is_empty() { net.params } else { best.1 };
    JointNet::new(params, in_mean, in_std, out_scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// The plant's pass (sim/learned.rs) is the MLP the fit trains, on the same flat weights.
    #[test]
    fn plant_pass_is_the_fitted_mlp() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let n_in = 12;
        let mlp = Mlp::<f32>::new(&learned::sizes(n_in), OutAct::Linear, &mut rng);
        let (mean, std): (Vec<f32>, Vec<f32>) =
            (0..n_in).map(|_| (rng.random_range(-0.2..0.2), rng.random_range(0.3..2.0))).unzip();
        let net = JointNet::new(mlp.params.clone(), mean.clone(), std.clone(), 0.3);
        let mut ws = mlp.workspace(1);
        for k in 0..5 {
            let x: Vec<f32> = (0..n_in).map(|i| ((i + 7 * k) as f32 * 0.37).sin()).collect();
            let mut rest = x.clone();
            rest[..n_in - 2].iter_mut().for_each(|u| *u = 0.0);
            rest[n_in - 1] = 0.0;
            let z = |x: &[f32]| -> Vec<f32> { x.iter().zip(&mean).zip(&std).map(|((x, m), s)| (x - m) / s).collect() };
            let want = 0.3 * (mlp.forward_row(&mut ws, &z(&x))[0] - mlp.forward_row(&mut ws, &z(&rest))[0]);
            let got = net.correction(&x, &mut [0.0; 24]) as f32;
            assert!((want - got).abs() <= 1e-5 * want.abs().max(1.0), "{want} {got}");
        }
    }
}
