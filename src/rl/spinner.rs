//! A helper thread for one kind of job, the next batch's gather, that spins between jobs
//! instead of sleeping. Waking a sleeping thread costs the waker tens of µs on a VM (the
//! idle vCPU halts; the wake is an inter-processor interrupt through the hypervisor), as much
//! as the gather it would hide; a spinning thread takes the job within a few hundred ns.

use super::replay::{Batch, Replay};
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::{Duration, Instant};

const IDLE: u8 = 0;
const READY: u8 = 1;
const STOP: u8 = 2;
/// The gather panicked: the batch is not whole.
const FAILED: u8 = 3;

/// The gather to run: pointers valid from `submit` until `wait` returns.
#[derive(Clone, Copy)]
struct Job {
    replay: *const Replay,
    batch: *mut Batch,
    n_step: usize,
    gamma: f32,
}

struct Shared {
    state: AtomicU8,
    job: std::cell::UnsafeCell<Job>,
}

// SAFETY: `job` is written by the owner only while the state is IDLE and read by the helper
// only while it is READY; the state's release/acquire orders the two.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

pub struct Spinner {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Spinner {
    pub fn new() -> Self {
        let job = Job { replay: std::ptr::null(), batch: std::ptr::null_mut(), n_step: 1, gamma: 0.0 };
        let shared = Arc::new(Shared { state: AtomicU8::new(IDLE), job: job.into() });
        let s = shared.clone();
        let thread = std::thread::spawn(move || {
            let mut idle_since = Instant::now();
            loop {
                match s.state.load(Ordering::Acquire) {
                    READY => {
                        // SAFETY: READY: the owner waits in `gather` and touches neither the
                        // replay nor the batch until the state is IDLE again
                        let j = unsafe { *s.job.get() };
                        let run = || unsafe { (*j.replay).gather(&mut *j.batch, j.n_step, j.gamma, |_| true) };
                        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)).is_ok();
                        s.state.store(if ok { IDLE } else { FAILED }, Ordering::Release);
                        idle_since = Instant::now();
                    }
                    STOP => return,
                    // idle for long (an evaluation, a checkpoint): spin politely
                    _ if idle_since.elapsed() > Duration::from_millis(2) => std::thread::yield_now(),
                    _ => std::hint::spin_loop(),
                }
            }
        });
        Self { shared, thread: Some(thread) }
    }

    /// `replay.gather(batch, n_step, gamma, all rows)` on the helper ‖ `f` on this thread.
    pub fn gather<R>(&self, replay: &Replay, batch: &mut Batch, n_step: usize, gamma: f32, f: impl FnOnce() -> R) -> R {
        let s = &self.shared;
        // SAFETY: IDLE: the helper does not read the job
        unsafe { *s.job.get() = Job { replay, batch, n_step, gamma } };
        s.state.store(READY, Ordering::Release);
        // waits even if `f` unwinds, so the borrowed replay and batch outlive the job
        struct Wait<'a>(&'a AtomicU8);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                while self.0.load(Ordering::Acquire) == READY {
                    std::hint::spin_loop();
                }
            }
        }
        let wait = Wait(&s.state);
        let r = f();
        drop(wait);
        assert_ne!(s.state.load(Ordering::Acquire), FAILED, "the helper thread's gather panicked");
        r
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        self.shared.state.store(STOP, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The helper's gather, beside work on this thread, fills the batch as a gather here
    /// does, job after job.
    #[test]
    fn gathers_beside_the_caller_as_in_line() {
        let mut r = Replay::new(50, 3, 1, 2);
        for k in 0..50 {
            let x = k as f32;
            r.push(&[x, -x, 0.5 * x], &[0.1 * x], &[x, 2.0 * x], &[x + 1.0, 0.0, 1.0], k % 9 == 8, false);
        }
        let sp = Spinner::new();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for job in 0..20 {
            let (mut a, mut b) = (Batch::new(16, 3, 1, 2), Batch::new(16, 3, 1, 2));
            super::super::replay::draw(&mut rng, &mut a.idx, r.len);
            b.idx.copy_from_slice(&a.idx);
            let got = sp.gather(&r, &mut a, 3, 0.9, || job * 2);
            r.gather(&mut b, 3, 0.9, |_| true);
            assert_eq!(got, job * 2);
            assert_eq!(
                (&a.obs, &a.act, &a.rew, &a.next_obs, &a.discount),
                (&b.obs, &b.act, &b.rew, &b.next_obs, &b.discount)
            );
        }
    }
}
