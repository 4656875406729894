//! Where the update's tasks run: a rayon pool of one or two threads, and an `Exec` that
//! says whether an update's independent tasks (`Exec::join`, `Exec::each`) go side by side
//! on it, one after the other, or beside on a spinning helper thread.

use super::spinner::Spinner;
use crate::nn::par::Par;

/// Run `f` inside a rayon pool of `threads` threads. Every thread of the pool allocates its
/// matrix-product buffer here, before `f`.
pub fn with_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> Result<R, String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| format!("cannot start {threads} threads: {e}"))?;
    pool.broadcast(|_| crate::nn::gemm::warm_up());
    Ok(pool.install(f))
}

/// Cores this process may use (1 if the system does not say): the default of `train
/// --threads` (at most 2) and of `compare --jobs`.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// FLOP per update from which an update's tasks go side by side on rayon's two threads:
/// for 2 x 64 nets at batch 128 (21 MFLOP) its wake-ups cost what the split saves, Table I's
/// (400 MFLOP) gain from it (docs/performance.md, "Two threads").
const SIDE_BY_SIDE_MIN_FLOP: f64 = 1e8;

/// How an update's independent tasks run, passed to `Agent::update`: side by side on the
/// pool's threads, or in order on the calling thread with the pairs of `each` / `sum`
/// offered to a spinning helper. Each task touches only its own buffers: the same numbers
/// either way.
#[derive(Clone, Copy)]
pub struct Exec<'a> {
    /// `join`s, `each` and the networks' passes side by side on the pool (else in order).
    pub side_by_side: bool,
    /// In order: the thread that takes the second task of each `each` / `sum` pair.
    pub helper: Option<&'a Spinner>,
}

impl Exec<'static> {
    /// Every task in order on the calling thread: the plain run.
    pub const IN_ORDER: Self = Self { side_by_side: false, helper: None };

    /// Side by side for an update of `flop` (the pool may still have one thread).
    pub fn for_flop(flop: f64) -> Self {
        Self { side_by_side: flop >= SIDE_BY_SIDE_MIN_FLOP, helper: None }
    }
}

impl<'a> Exec<'a> {
    /// This, with `each` / `sum` pairs offered to `helper`.
    pub fn with_helper(self, helper: Option<&'a Spinner>) -> Self {
        Self { helper, ..self }
    }

    /// How the networks' passes inside a task run their two products.
    pub fn par(self) -> Par {
        if self.side_by_side { Par::Pool } else { Par::InOrder }
    }

    /// `a` ‖ `b`.
    pub fn join<A: Send, B: Send>(self, a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
        self.par().join(a, b)
    }

    /// `a` ‖ `b` on the helper if there is one, else as `join`.
    fn pair<A: Send, B: Send>(self, a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
        match self.helper {
            Some(sp) if !self.side_by_side => sp.join(a, b),
            _ => self.join(a, b),
        }
    }

    /// `f` on every item, side by side when there are two (TD3's twin critics, the halves
    /// of a batch).
    pub fn each<T: Send>(self, items: &mut [T], f: impl Fn(&mut T) + Sync) {
        match items {
            [a, b] => {
                self.pair(|| f(a), || f(b));
            }
            _ => items.iter_mut().for_each(f),
        }
    }

    /// `each`, summing `f`'s values.
    pub fn sum<T: Send>(self, items: &mut [T], f: impl Fn(&mut T) -> f64 + Sync) -> f64 {
        match items {
            [a, b] => {
                let (x, y) = self.pair(|| f(a), || f(b));
                x + y
            }
            _ => items.iter_mut().map(f).sum(),
        }
    }
}
