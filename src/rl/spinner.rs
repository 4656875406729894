//! A helper thread for one kind of job, the next batch's gather, that spins between jobs
//! instead of sleeping. Waking a sleeping thread costs the waker tens of µs on a VM (the
//! idle vCPU halts; the wake is an inter-processor interrupt through the hypervisor), as much
//! as the gather it would hide; a spinning thread takes the job within a few hundred ns.
//! When the helper gets no core (more busy threads than cores), the caller takes back the
//! job it has not started and gathers in line: the result is the same either way.

use super::replay::{Batch, Replay};
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::{Duration, Instant};

const IDLE: u8 = 0;
/// A job is posted; the helper or, once done with its own work, the caller claims it.
const READY: u8 = 1;
/// The helper claimed the job and is gathering.
const RUNNING: u8 = 2;
const STOP: u8 = 3;
/// The gather panicked: the batch is not whole.
const FAILED: u8 = 4;

/// The gather to run: pointers valid while `Spinner::gather` runs.
#[derive(Clone, Copy)]
struct Job {
    replay: *const Replay,
    batch: *mut Batch,
    n_step: usize,
    gamma: f32,
}

impl Job {
    /// SAFETY: the pointers are those `Spinner::gather` was given, and it has not returned.
    unsafe fn run(self) {
        unsafe { (*self.replay).gather(&mut *self.batch, self.n_step, self.gamma, |_| true) }
    }
}

struct Shared {
    state: AtomicU8,
    job: std::cell::UnsafeCell<Job>,
}

impl Shared {
    fn idle() -> Arc<Self> {
        let job = Job { replay: std::ptr::null(), batch: std::ptr::null_mut(), n_step: 1, gamma: 0.0 };
        Arc::new(Self { state: AtomicU8::new(IDLE), job: job.into() })
    }
}

// SAFETY: `job` is written by the owner only while the state is IDLE and read only by the
// thread that claimed it (READY → RUNNING, or READY → IDLE by the owner); the state's
// release/acquire orders the accesses.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

pub struct Spinner {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Spinner {
    pub fn new() -> Self {
        let shared = Shared::idle();
        let s = shared.clone();
        let thread = std::thread::spawn(move || {
            let mut idle_since = Instant::now();
            loop {
                match s.state.load(Ordering::Acquire) {
                    READY if s.state.compare_exchange(READY, RUNNING, Ordering::AcqRel, Ordering::Acquire).is_ok() => {
                        // SAFETY: claimed; the owner waits in `gather` until the state leaves RUNNING
                        let j = unsafe { *s.job.get() };
                        let ok = std::panic::catch_unwind(|| unsafe { j.run() }).is_ok();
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

    /// `replay.gather(batch, n_step, gamma, all rows)` on the helper ‖ `f` on this thread (in
    /// line after `f` if the helper has not started it by then).
    pub fn gather<R>(&self, replay: &Replay, batch: &mut Batch, n_step: usize, gamma: f32, f: impl FnOnce() -> R) -> R {
        let s = &self.shared;
        // SAFETY: IDLE: nobody reads the job
        unsafe { *s.job.get() = Job { replay, batch, n_step, gamma } };
        s.state.store(READY, Ordering::Release);
        // waits even if `f` unwinds, so the borrowed replay and batch outlive the job
        struct Wait<'a>(&'a Shared);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                let state = &self.0.state;
                if state.compare_exchange(READY, IDLE, Ordering::AcqRel, Ordering::Acquire).is_ok() {
                    // taken back unstarted; SAFETY: claimed by this thread, pointers still live
                    if !std::thread::panicking() {
                        unsafe { (*self.0.job.get()).run() };
                    }
                    return;
                }
                let t = Instant::now();
                while state.load(Ordering::Acquire) == RUNNING {
                    // the helper may have lost its core mid-gather: give it this one
                    if t.elapsed() > Duration::from_micros(50) {
                        std::thread::yield_now()
                    } else {
                        std::hint::spin_loop()
                    }
                }
            }
        }
        let wait = Wait(s);
        let r = f();
        drop(wait);
        assert_ne!(s.state.load(Ordering::Acquire), FAILED, "the helper thread's gather panicked");
        r
    }
}

#[cfg(test)]
impl Spinner {
    /// A spinner whose helper never runs: every job is taken back by the caller.
    fn without_helper() -> Self {
        Self { shared: Shared::idle(), thread: None }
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
    /// does, job after job; so does a job the caller takes back.
    #[test]
    fn gathers_beside_the_caller_as_in_line() {
        let mut r = Replay::new(50, 3, 1, 2);
        for k in 0..50 {
            let x = k as f32;
            r.push(&[x, -x, 0.5 * x], &[0.1 * x], &[x, 2.0 * x], &[x + 1.0, 0.0, 1.0], k % 9 == 8, false);
        }
        let (sp, idle) = (Spinner::new(), Spinner::without_helper());
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for job in 0..40 {
            // half the jobs on a helper that never runs: taken back and gathered in line
            let sp = if job % 2 == 0 { &sp } else { &idle };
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
