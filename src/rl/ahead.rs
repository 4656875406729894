//! The next update's batch, drawn as soon as the current update has drawn its smoothing
//! noise (the draws, in their order, of the next update's own sample) and gathered beside
//! the rest of the update: a large replay's cache misses then cost no update time. The next
//! update gathers again the rows that read a slot written in between, so its batch is the
//! one it would have sampled, bit for bit.

use super::parallel::join;
use super::replay::{Batch, Replay, draw};
use super::spinner::Spinner;
use rand_chacha::ChaCha8Rng;

pub struct Ahead {
    /// The buffer the next batch is gathered into.
    spare: Batch,
    /// Set when the agent's batch holds rows drawn ahead: the replay length they were drawn
    /// from and the ring's next slot when they were gathered (none: not yet, after a resume).
    pending: Option<(usize, Option<usize>)>,
    /// Gathers when the update runs on one thread of a pool of two; spins between updates.
    spinner: Option<Spinner>,
}

impl Ahead {
    pub fn new(spare: Batch) -> Self {
        Self { spare, pending: None, spinner: None }
    }

    /// This update's batch into `b`: the rows drawn ahead for this replay length, gathered
    /// again where a slot changed; else a fresh sample (none drawn, or drawn for another
    /// length because the caller's `next_len` was wrong).
    pub fn fill(&mut self, replay: &Replay, rng: &mut ChaCha8Rng, b: &mut Batch, n_step: usize, gamma: f32) {
        match self.pending.take() {
            Some((len, Some(head))) if len == replay.len => {
                replay.gather(b, n_step, gamma, |i| replay.changed_since(i, head, n_step))
            }
            Some((len, None)) if len == replay.len => replay.gather(b, n_step, gamma, |_| true),
            _ => replay.sample(rng, b, n_step, gamma),
        }
    }

    /// Draw the next update's rows from the first `len` slots (the replay's length then).
    pub fn draw(&mut self, rng: &mut ChaCha8Rng, len: usize) {
        draw(rng, &mut self.spare.idx, len);
        self.pending = Some((len, None));
    }

    /// Gather the rows drawn by `draw` ‖ `f`: on the spinning helper when `f` runs its tasks
    /// in order (`serial`) and the pool has two threads, else as a task beside `f`.
    pub fn beside<R: Send>(
        &mut self,
        replay: &Replay,
        (n_step, gamma): (usize, f32),
        serial: bool,
        f: impl FnOnce() -> R + Send,
    ) -> R {
        if serial && self.spinner.is_none() && rayon::current_num_threads() > 1 {
            self.spinner = Some(Spinner::new());
        }
        let len = self.pending_len().expect("rows drawn");
        self.pending = Some((len, Some(replay.head)));
        let next = &mut self.spare;
        match &self.spinner {
            Some(sp) => sp.gather(replay, next, n_step, gamma, f),
            None => join(f, || replay.gather(next, n_step, gamma, |_| true)).0,
        }
    }

    /// After `beside`: the gathered rows become the agent's batch `b`, its buffer the spare.
    pub fn swap_in(&mut self, b: &mut Batch) {
        std::mem::swap(b, &mut self.spare);
    }

    /// The replay length the rows drawn ahead expect, if any.
    pub fn pending_len(&self) -> Option<usize> {
        self.pending.map(|(len, _)| len)
    }

    /// For a checkpoint: the replay length and the slots of the rows drawn ahead (in `b`).
    pub fn saved<'a>(&self, b: &'a Batch) -> Option<(usize, &'a [usize])> {
        self.pending.map(|(len, _)| (len, &b.idx[..]))
    }

    /// From a checkpoint: rows drawn ahead for a replay of `len`, gathered at the next update.
    pub fn restore(&mut self, saved: Option<(usize, Vec<usize>)>, b: &mut Batch) -> Result<(), String> {
        self.pending = None;
        if let Some((len, idx)) = saved {
            if idx.len() != b.idx.len() || idx.iter().any(|&i| i >= len) {
                return Err("the batch drawn ahead does not fit the config".into());
            }
            b.idx.copy_from_slice(&idx);
            self.pending = Some((len, None));
        }
        Ok(())
    }
}
