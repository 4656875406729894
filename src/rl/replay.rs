//! Fixed-capacity ring replay buffer with uniform sampling from a seeded RNG.
//! `terminated` and `truncated` are stored apart: a time-out is bootstrapped, a true end is not.
//! A reward is `rew_dim` values: one, or the terms of a decomposed reward (one per critic output).
//! Samples are n-step returns (n = 1: the plain transition): R = Σ_{k<m} γ^k r_{t+k} along
//! the stored episode, m ≤ n steps, cut at the episode's end; bootstrap factor γ^m, 0 after a
//! true end.

use crate::error::Error;
use crate::nn::kernels::{BLOCK_ROWS, rows_to_columns};
use crate::tensors::{Loaded, State, TensorBag};
use nalgebra::DMatrix;
use rand::Rng;
use std::ops::Range;

pub struct Replay {
    pub capacity: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Values per reward (1, or the number of reward terms).
    pub rew_dim: usize,
    /// Transitions stored (≤ capacity).
    pub len: usize,
    /// Next slot to write.
    pub head: usize,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    /// Row-major (capacity, rew_dim).
    pub rew: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
}

/// A sampled mini-batch, batch as rows (column-major, like the networks' inputs).
pub struct Batch {
    pub obs: DMatrix<f32>, // (B, obs_dim)
    pub act: DMatrix<f32>, // (B, act_dim)
    pub rew: DMatrix<f32>, // (B, rew_dim)
    /// The observation m steps on, after the last summed reward.
    pub next_obs: DMatrix<f32>, // (B, obs_dim)
    /// γ^m·(1 - terminated): 0 stops the bootstrap at a true end, a truncation keeps it.
    pub discount: Vec<f32>, // (B)
    /// Buffer slots of the rows.
    pub idx: Vec<usize>,
}

impl Batch {
    pub fn new(batch: usize, obs_dim: usize, act_dim: usize, rew_dim: usize) -> Self {
        Self {
            obs: DMatrix::zeros(batch, obs_dim),
            act: DMatrix::zeros(batch, act_dim),
            rew: DMatrix::zeros(batch, rew_dim),
            next_obs: DMatrix::zeros(batch, obs_dim),
            discount: vec![0.0; batch],
            idx: vec![0; batch],
        }
    }
}

impl Replay {
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize, rew_dim: usize) -> Self {
        Self {
            capacity,
            obs_dim,
            act_dim,
            rew_dim,
            len: 0,
            head: 0,
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            rew: vec![0.0; capacity * rew_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![false; capacity],
            truncated: vec![false; capacity],
        }
    }

    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: &[f32], next_obs: &[f32], terminated: bool, truncated: bool) {
        let (i, o, a, k) = (self.head, self.obs_dim, self.act_dim, self.rew_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.act[i * a..(i + 1) * a].copy_from_slice(act);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.rew[i * k..(i + 1) * k].copy_from_slice(rew);
        self.terminated[i] = terminated;
        self.truncated[i] = truncated;
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// The number of transitions stored after one more push.
    pub fn len_after_push(&self) -> usize {
        (self.len + 1).min(self.capacity)
    }

    /// Fill `b` with `b.idx.len()` n-step samples whose first transitions are drawn
    /// uniformly with replacement.
    pub fn sample(&self, rng: &mut impl Rng, b: &mut Batch, n_step: usize, gamma: f32) {
        draw(rng, &mut b.idx, self.len);
        self.gather(b, n_step, gamma, |_| true);
    }

    /// Copy the n-step samples starting at the slots `b.idx` into `b`, the rows whose slot
    /// `i` has `take(i)`.
    pub fn gather(&self, b: &mut Batch, n_step: usize, gamma: f32, take: impl Fn(usize) -> bool) {
        self.gather_rows(b, 0..b.idx.len(), n_step, gamma, take);
    }

    /// `gather` of the batch's rows `part` only.
    pub fn gather_rows(
        &self,
        b: &mut Batch,
        part: Range<usize>,
        n_step: usize,
        gamma: f32,
        take: impl Fn(usize) -> bool,
    ) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let (o, a, k) = (self.obs_dim, self.act_dim, self.rew_dim);
        let newest = (self.head + self.capacity - 1) % self.capacity;
        let n = n_step.max(1);
        let rows = b.idx.len();
        // every row's cache lines requested at once before the copies: a large buffer does
        // not fit the caches, and copying row by row waited on one miss after another
        for &i in b.idx[part.clone()].iter().filter(|&&i| take(i)) {
            prefetch(&self.obs[i * o..(i + 1) * o]);
            let last = (i + n - 1).min(self.capacity - 1);
            prefetch(&self.next_obs[last * o..(last + 1) * o]);
        }
        let (obs, act, rew, next) =
            (b.obs.as_mut_slice(), b.act.as_mut_slice(), b.rew.as_mut_slice(), b.next_obs.as_mut_slice());
        // column-major batches: element (r, j) is at j·rows + r; a block of rows at a time
        for start in part.clone().step_by(BLOCK_ROWS) {
            let block = start..(start + BLOCK_ROWS).min(part.end);
            let (mut obs_rows, mut act_rows, mut next_rows) =
                ([None; BLOCK_ROWS], [None; BLOCK_ROWS], [None; BLOCK_ROWS]);
            for (t, (r, &i)) in block.clone().zip(&b.idx[block.clone()]).enumerate().filter(|(_, (_, i))| take(**i)) {
                obs_rows[t] = Some(&self.obs[i * o..(i + 1) * o]);
                act_rows[t] = Some(&self.act[i * a..(i + 1) * a]);
                // walk the episode forward from slot i: R = Σ γ^m r, until n steps, its end or
                // the newest transition
                let (mut slot, mut g) = (i, 1.0f32);
                for j in 0..k {
                    rew[j * rows + r] = 0.0;
                }
                for m in 0..n {
                    for j in 0..k {
                        rew[j * rows + r] += g * self.rew[slot * k + j];
                    }
                    g *= gamma;
                    let end = self.terminated[slot] || self.truncated[slot];
                    if end || m + 1 == n || slot == newest {
                        break;
                    }
                    slot = (slot + 1) % self.capacity;
                }
                next_rows[t] = Some(&self.next_obs[slot * o..(slot + 1) * o]);
                b.discount[r] = if self.terminated[slot] { 0.0 } else { g };
            }
            let n_rows = block.len();
            rows_to_columns(obs, rows, start, &obs_rows[..n_rows]);
            rows_to_columns(act, rows, start, &act_rows[..n_rows]);
            rows_to_columns(next, rows, start, &next_rows[..n_rows]);
        }
    }

    /// Whether the n-step sample from slot `i`, gathered when the ring's next slot was
    /// `head_then`, may differ now: its slots i..i+n-1 meet the slots written since
    /// (head_then..head) or the newest one of then, where its walk stopped.
    pub fn changed_since(&self, i: usize, head_then: usize, n_step: usize) -> bool {
        let cap = self.capacity;
        let start = (head_then + cap - 1) % cap;
        let span = (self.head + cap - head_then) % cap + 1;
        let offset = (i + cap - start) % cap;
        offset < span || offset + n_step.max(1) > cap
    }
}

/// The first slots of a batch's rows, uniform over the first `len` slots, with replacement
/// (the same draws in the same order as the rows).
pub fn draw(rng: &mut impl Rng, idx: &mut [usize], len: usize) {
    for i in idx {
        *i = rng.random_range(0..len);
    }
}

/// Ask for the cache lines of `row` ahead of their use (a hint; no effect on results).
#[inline]
fn prefetch(row: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    for line in row.chunks(16) {
        // SAFETY: a prefetch of a valid address; it neither reads nor faults
        unsafe { std::arch::x86_64::_mm_prefetch(line.as_ptr() as *const i8, std::arch::x86_64::_MM_HINT_T0) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = row;
}

/// The stored transitions as tensors `{prefix}.obs` [len, obs_dim], `.act`, `.rew` ([len]
/// for one value per transition, else [len, rew_dim]), `.next_obs`, `.terminated` and
/// `.truncated` (u8), with the ring position in the metadata.
impl State for Replay {
    fn save_state(&self, prefix: &str, bag: &mut TensorBag) {
        let (len, o, a, k) = (self.len, self.obs_dim, self.act_dim, self.rew_dim);
        bag.put_f32(&format!("{prefix}.obs"), vec![len, o], &self.obs[..len * o]);
        bag.put_f32(&format!("{prefix}.act"), vec![len, a], &self.act[..len * a]);
        bag.put_f32(&format!("{prefix}.rew"), rew_shape(len, k), &self.rew[..len * k]);
        bag.put_f32(&format!("{prefix}.next_obs"), vec![len, o], &self.next_obs[..len * o]);
        bag.put_u8(&format!("{prefix}.terminated"), self.terminated[..len].iter().map(|&b| b as u8).collect());
        bag.put_u8(&format!("{prefix}.truncated"), self.truncated[..len].iter().map(|&b| b as u8).collect());
        bag.put_json(&format!("{prefix}.ring"), &(self.head, self.len));
    }

    fn load_state(&mut self, prefix: &str, f: &Loaded) -> Result<(), Error> {
        let (head, len): (usize, usize) = f.json(&format!("{prefix}.ring"))?;
        if len > self.capacity || head >= self.capacity.max(1) {
            return Err(f.content_err("replay buffer larger than the configured capacity"));
        }
        let (o, a, k) = (self.obs_dim, self.act_dim, self.rew_dim);
        let name = |n: &str| format!("{prefix}.{n}");
        self.obs[..len * o].copy_from_slice(&f.f32s(&name("obs"), &[len, o])?);
        self.act[..len * a].copy_from_slice(&f.f32s(&name("act"), &[len, a])?);
        self.rew[..len * k].copy_from_slice(&f.f32s(&name("rew"), &rew_shape(len, k))?);
        self.next_obs[..len * o].copy_from_slice(&f.f32s(&name("next_obs"), &[len, o])?);
        for (n, dst) in [("terminated", &mut self.terminated), ("truncated", &mut self.truncated)] {
            let bytes = f.u8s(&name(n), len)?;
            dst[..len].iter_mut().zip(bytes).for_each(|(d, b)| *d = b != 0);
        }
        (self.head, self.len) = (head, len);
        Ok(())
    }
}

fn rew_shape(len: usize, k: usize) -> Vec<usize> {
    if k == 1 { vec![len] } else { vec![len, k] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn wraps_around_and_samples_what_was_stored() {
        let mut r = Replay::new(3, 2, 1, 2);
        for k in 0..5 {
            let x = k as f32;
            r.push(&[x, -x], &[x * 0.1], &[x, 10.0 * x], &[x + 1.0, 0.0], k == 3, k == 4);
        }
        assert_eq!((r.len, r.head), (3, 2));
        // slots hold transitions 3, 4, 2, each with its two reward terms
        assert_eq!(r.rew, vec![3.0, 30.0, 4.0, 40.0, 2.0, 20.0]);
        let mut b = Batch::new(64, 2, 1, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        r.sample(&mut rng, &mut b, 1, 0.5);
        let mut seen = [false; 3];
        for row in 0..64 {
            let x = b.rew[(row, 0)];
            assert!([2.0, 3.0, 4.0].contains(&x));
            assert_eq!(b.rew[(row, 1)], 10.0 * x);
            assert_eq!(b.obs[(row, 0)], x);
            assert_eq!(b.obs[(row, 1)], -x);
            assert_eq!(b.next_obs[(row, 0)], x + 1.0);
            assert!((b.act[(row, 0)] - x * 0.1).abs() < 1e-6);
            // transition 3 terminated (not bootstrapped); 4 was only truncated (bootstrapped)
            assert_eq!(b.discount[row], if x == 3.0 { 0.0 } else { 0.5 });
            seen[b.idx[row]] = true;
        }
        assert_eq!(seen, [true; 3]);
    }

    /// n-step samples: rewards summed with γ^k along the episode, cut at a truncation
    /// (bootstrapped), a termination (not) and the newest transition (the rest is unwritten).
    #[test]
    fn n_step_sums_along_the_episode_and_stops_at_its_end() {
        let mut r = Replay::new(8, 1, 1, 1);
        // episode A: slots 0-4 (rewards 1..5, truncated at 4); B: 5-6 (terminated at 6); 7: newest
        for k in 0..8 {
            r.push(&[k as f32], &[0.0], &[k as f32 + 1.0], &[k as f32 + 0.5], k == 6, k == 4);
        }
        let (g, n) = (0.5f32, 3);
        // slot -> (R, next_obs, discount)
        let want = |i: usize| match i {
            0..=2 => {
                let rs: f32 = (0..3).map(|m| g.powi(m) * (i as f32 + 1.0 + m as f32)).sum();
                (rs, i as f32 + 2.5, g.powi(3))
            }
            3 => (4.0 + g * 5.0, 4.5, g * g),
            4 => (5.0, 4.5, g),
            5 => (6.0 + g * 7.0, 6.5, 0.0),
            6 => (7.0, 6.5, 0.0),
            _ => (8.0, 7.5, g),
        };
        let mut b = Batch::new(200, 1, 1, 1);
        r.sample(&mut ChaCha8Rng::seed_from_u64(1), &mut b, n, g);
        let mut seen = [false; 8];
        for row in 0..200 {
            let i = b.idx[row];
            assert_eq!(b.obs[(row, 0)], i as f32);
            let (rs, next, disc) = want(i);
            assert!((b.rew[(row, 0)] - rs).abs() < 1e-6, "slot {i}: {} vs {rs}", b.rew[(row, 0)]);
            assert_eq!((b.next_obs[(row, 0)], b.discount[row]), (next, disc), "slot {i}");
            seen[i] = true;
        }
        assert_eq!(seen, [true; 8]);
    }
}
