//! Where the update's tasks run: a rayon pool of one or two threads. With two, the
//! independent tasks of an update (`Agent::update`, marked ‖ there) run side by side; with
//! one, in order. Each task touches only its own buffers, so the numbers are the same.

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

pub use crate::nn::par::{in_order, join};

/// `f` on every critic (or on a part of each); TD3's twins side by side. Returns the sum of
/// `f`'s values.
pub fn each_critic<T: Send>(critics: &mut [T], f: impl Fn(&mut T) -> f64 + Sync) -> f64 {
    match critics {
        [a, b] => {
            let (x, y) = join(|| f(a), || f(b));
            x + y
        }
        _ => critics.iter_mut().map(f).sum(),
    }
}

/// `f` on the halves of a batch (one part when the batch has one row), side by side.
pub fn on_halves<T: Send>(parts: &mut [T], f: impl Fn(&mut T) + Sync) {
    match parts {
        [x, y] => {
            join(|| f(x), || f(y));
        }
        parts => parts.iter_mut().for_each(f),
    }
}
