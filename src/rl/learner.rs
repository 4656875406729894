//! The engineering around `Agent::update`: its batch and smoothing noise, drawn from one
//! RNG in the update's order (the batch's rows, then ε), the next update's rows gathered
//! beside the current update, and the `Exec` that runs the update's tasks.
//!
//! Gathering ahead: the rows the next update will draw are known once this update has drawn
//! its ε, from a copy of the RNG. They are gathered ‖ this update, so a large replay's cache
//! misses cost no update time. The next update draws its rows for real; where they are the
//! ones gathered (same replay length), it gathers again only the rows that read a slot
//! written in between. The batches are those of a plain sample, bit for bit, and nothing of
//! this needs saving: after a resume the first batch is gathered in line.
//!
//! Whether a second thread gathering ahead pays depends on the CPU (on some 2-vCPU VMs the
//! helper's spinning costs the loop more than the gather it hides), so with tasks in order the
//! learner times both ways over its first updates, in alternating blocks from one update's
//! start to the next (the loop's env steps included), and keeps the faster.

use super::agent::{Agent, UpdateStats};
use super::parallel::Exec;
use super::replay::{Batch, Replay, draw};
use super::spinner::Spinner;
use crate::error::Error;
use crate::tensors::{Loaded, State, TensorBag};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::time::Instant;

/// Updates per timed block, and blocks per way, of the gather probe.
const PROBE_BLOCK: u32 = 100;
const PROBE_ROUNDS: u32 = 5;
/// How much faster in line must be to be kept over gathering ahead.
const PROBE_MARGIN: f64 = 0.03;

/// How the next batch is gathered when the pool has two threads and the update runs its tasks
/// in order.
#[derive(Clone, Copy, Debug, PartialEq)]
enum GatherMode {
    /// Timing both: update `n` of the probe, and each way's block times, s.
    Probe {
        n: u32,
        blocks: [[f64; PROBE_ROUNDS as usize]; 2],
    },
    Ahead,
    InLine,
}

pub struct Learner {
    /// Batches' rows and the smoothing noise.
    rng: ChaCha8Rng,
    batch: Batch,
    /// ε ~ N(0, 1) of target smoothing (B, act_dim); (0, 0) without smoothing (DDPG).
    eps: DMatrix<f32>,
    /// The next update's rows, gathered beside this one, and (replay length, ring head)
    /// when they were gathered.
    ahead: Batch,
    ahead_at: Option<(usize, usize)>,
    /// Gathers ahead when the update runs its tasks in order and the pool has two threads;
    /// spins between updates.
    spinner: Option<Spinner>,
    gather: GatherMode,
    /// When the last update started and whether it gathered ahead (the probe's clock).
    last: Option<(Instant, bool)>,
    /// How the update's tasks run (without the helper, which is added per update).
    exec: Exec<'static>,
}

impl Learner {
    /// For `agent` (its batch size, widths and settings); sampling and noise from `seed`.
    pub fn new(agent: &Agent, seed: u64) -> Self {
        let (p, o, a, k) = (&agent.params, agent.obs_dim, agent.act_dim, agent.rew_dim);
        let b = p.batch_size;
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            batch: Batch::new(b, o, a, k),
            eps: if p.smoothing() { DMatrix::zeros(b, a) } else { DMatrix::zeros(0, 0) },
            ahead: Batch::new(b, o, a, k),
            ahead_at: None,
            spinner: None,
            gather: GatherMode::Probe { n: 0, blocks: [[0.0; PROBE_ROUNDS as usize]; 2] },
            last: None,
            exec: Exec::for_flop(agent.flops_per_update()),
        }
    }

    /// One update of `agent` on a batch of `replay`. With `next_len`, the replay's length at
    /// the next update, that update's rows are gathered beside this one.
    pub fn update(&mut self, agent: &mut Agent, replay: &Replay, next_len: Option<usize>) -> UpdateStats {
        // the n-step return's horizon and discount, as the agent learns with them
        let (n, gamma) = (agent.params.n_step, agent.params.gamma as f32);
        self.draw(replay, n, gamma);
        let side_by_side = self.exec.side_by_side;
        let in_order_on_two = !side_by_side && rayon::current_num_threads() > 1;
        let ahead = next_len.is_some() && (!in_order_on_two || self.gather_ahead());
        // tasks in order on two threads: a spinning helper takes one twin critic's passes
        // (`Exec::each`) and the gather ahead, unless the probe's block or verdict is in line
        let helper = in_order_on_two && (ahead || next_len.is_none());
        if helper && self.spinner.is_none() {
            self.spinner = Some(Spinner::new());
        }
        let sp = self.spinner.as_ref().filter(|_| helper);
        let x = self.exec.with_helper(sp);
        let Some(len) = next_len.filter(|_| ahead).map(|n| n.clamp(1, replay.capacity)) else {
            return agent.update(&self.batch, &self.eps, x);
        };
        draw(&mut self.rng.clone(), &mut self.ahead.idx, len);
        self.ahead_at = Some((len, replay.head));
        let (batch, eps, ahead) = (&self.batch, &self.eps, &mut self.ahead);
        let update = || agent.update(batch, eps, x);
        match sp {
            Some(sp) => sp.gather(replay, ahead, n, gamma, update),
            None => rayon::join(update, || replay.gather(ahead, n, gamma, |_| true)).0,
        }
    }

    /// Whether this update gathers the next one's rows on the helper thread: the probe's way
    /// for its block, then the faster (by the median block; in line by a margin).
    fn gather_ahead(&mut self) -> bool {
        let now = Instant::now();
        if let (GatherMode::Probe { n, blocks }, Some((t, was_ahead))) = (&mut self.gather, self.last) {
            // the interval since the last update's start is that update's way
            let block = (*n - 1) / PROBE_BLOCK;
            blocks[usize::from(!was_ahead)][(block / 2) as usize] += (now - t).as_secs_f64();
            if *n == 2 * PROBE_BLOCK * PROBE_ROUNDS {
                let median = |b: &[f64; PROBE_ROUNDS as usize]| {
                    let mut b = *b;
                    b.sort_by(f64::total_cmp);
                    b[b.len() / 2]
                };
                // in line only when clearly faster: blocks' noise here is a few per cent
                let in_line = median(&blocks[1]) < (1.0 - PROBE_MARGIN) * median(&blocks[0]);
                self.gather = if in_line { GatherMode::InLine } else { GatherMode::Ahead };
            }
        }
        let ahead = match &mut self.gather {
            GatherMode::Probe { n, .. } => {
                *n += 1;
                ((*n - 1) / PROBE_BLOCK).is_multiple_of(2)
            }
            GatherMode::Ahead => true,
            GatherMode::InLine => false,
        };
        if !ahead {
            // in line: no helper spinning beside the loop
            self.spinner = None;
        }
        self.last = Some((now, ahead));
        ahead
    }

    /// This update's rows (those gathered ahead where they are the ones drawn), then ε.
    fn draw(&mut self, replay: &Replay, n: usize, gamma: f32) {
        draw(&mut self.rng, &mut self.batch.idx, replay.len);
        match self.ahead_at.take() {
            Some((len, head)) if len == replay.len && self.ahead.idx == self.batch.idx => {
                std::mem::swap(&mut self.batch, &mut self.ahead);
                replay.gather(&mut self.batch, n, gamma, |i| replay.changed_since(i, head, n));
            }
            _ => replay.gather(&mut self.batch, n, gamma, |_| true),
        }
        for e in self.eps.iter_mut() {
            *e = self.rng.sample(StandardNormal);
        }
    }

    /// Run the update's tasks side by side or in order, whatever its size (for tests).
    #[cfg(test)]
    pub fn set_side_by_side(&mut self, on: bool) {
        self.exec.side_by_side = on;
    }

    /// Whether the gather probe has decided (for tests).
    #[cfg(test)]
    pub fn probed(&self) -> bool {
        !matches!(self.gather, GatherMode::Probe { .. })
    }

    /// The last update's batch (for tests).
    #[cfg(test)]
    pub fn batch(&self) -> &Batch {
        &self.batch
    }
}

/// The learner saves its RNG (`learner`); the rows gathered ahead are a cache.
impl State for Learner {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        bag.put_json(&format!("{prefix}learner"), &self.rng);
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        self.rng = f.json(&format!("{prefix}learner"))?;
        self.ahead_at = None;
        Ok(())
    }
}
