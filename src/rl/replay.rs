//! Fixed-capacity ring replay buffer with uniform sampling from a seeded RNG.
//! `terminated` and `truncated` are stored apart: a time-out is bootstrapped, a true end is not.

use nalgebra::DMatrix;
use rand::Rng;

pub struct Replay {
    pub capacity: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Transitions stored (≤ capacity).
    pub len: usize,
    /// Next slot to write.
    pub head: usize,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
}

/// A sampled mini-batch, batch as rows (column-major, like the networks' inputs).
pub struct Batch {
    pub obs: DMatrix<f32>,      // (B, obs_dim)
    pub act: DMatrix<f32>,      // (B, act_dim)
    pub rew: Vec<f32>,          // (B)
    pub next_obs: DMatrix<f32>, // (B, obs_dim)
    /// 1 - terminated: 0 stops the bootstrap at a true end, a truncation keeps it.
    pub not_done: Vec<f32>, // (B)
    /// Buffer slots of the rows.
    pub idx: Vec<usize>,
}

impl Batch {
    pub fn new(batch: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs: DMatrix::zeros(batch, obs_dim),
            act: DMatrix::zeros(batch, act_dim),
            rew: vec![0.0; batch],
            next_obs: DMatrix::zeros(batch, obs_dim),
            not_done: vec![0.0; batch],
            idx: vec![0; batch],
        }
    }
}

impl Replay {
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            capacity,
            obs_dim,
            act_dim,
            len: 0,
            head: 0,
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            rew: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![false; capacity],
            truncated: vec![false; capacity],
        }
    }

    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, next_obs: &[f32], terminated: bool, truncated: bool) {
        let (i, o, a) = (self.head, self.obs_dim, self.act_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.act[i * a..(i + 1) * a].copy_from_slice(act);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.rew[i] = rew;
        self.terminated[i] = terminated;
        self.truncated[i] = truncated;
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Fill `b` with `b.rew.len()` transitions drawn uniformly with replacement.
    pub fn sample(&self, rng: &mut impl Rng, b: &mut Batch) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let (o, a) = (self.obs_dim, self.act_dim);
        for r in 0..b.rew.len() {
            let i = rng.random_range(0..self.len);
            b.idx[r] = i;
            for j in 0..o {
                b.obs[(r, j)] = self.obs[i * o + j];
                b.next_obs[(r, j)] = self.next_obs[i * o + j];
            }
            for j in 0..a {
                b.act[(r, j)] = self.act[i * a + j];
            }
            b.rew[r] = self.rew[i];
            b.not_done[r] = if self.terminated[i] { 0.0 } else { 1.0 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn wraps_around_and_samples_what_was_stored() {
        let mut r = Replay::new(3, 2, 1);
        for k in 0..5 {
            let x = k as f32;
            r.push(&[x, -x], &[x * 0.1], x, &[x + 1.0, 0.0], k == 3, k == 4);
        }
        assert_eq!((r.len, r.head), (3, 2));
        // slots hold transitions 3, 4, 2
        assert_eq!(r.rew, vec![3.0, 4.0, 2.0]);
        let mut b = Batch::new(64, 2, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        r.sample(&mut rng, &mut b);
        let mut seen = [false; 3];
        for row in 0..64 {
            let x = b.rew[row];
            assert!([2.0, 3.0, 4.0].contains(&x));
            assert_eq!(b.obs[(row, 0)], x);
            assert_eq!(b.obs[(row, 1)], -x);
            assert_eq!(b.next_obs[(row, 0)], x + 1.0);
            assert!((b.act[(row, 0)] - x * 0.1).abs() < 1e-6);
            // transition 3 terminated (not bootstrapped); 4 was only truncated (bootstrapped)
            assert_eq!(b.not_done[row], if x == 3.0 { 0.0 } else { 1.0 });
            seen[b.idx[row]] = true;
        }
        assert_eq!(seen, [true; 3]);
    }
}
