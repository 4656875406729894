//! A helper thread that spins between jobs instead of sleeping, for the update's tasks at
//! sizes too small to pay for waking a sleeping thread: one of the twin critics' passes
//! (jobs) and, between them, the next batch's gather in chunks of rows, so that the critic
//! always runs on the same core as its buffers. Waking a sleeping thread costs the waker
//! tens of µs on a VM (the idle vCPU halts; the wake is an inter-processor interrupt through
//! the hypervisor), as much as the job it would take; a spinning thread takes the job within
//! a few hundred ns.
//! When the helper gets no core (more busy threads than cores) or is busy, the caller runs
//! the job itself: the result is the same either way.

use super::replay::{Batch, Replay};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const IDLE: u8 = 0;
/// A job is posted; the helper or, once done with its own work, the caller claims it.
const READY: u8 = 1;
/// The helper claimed the job and runs it.
const RUNNING: u8 = 2;
const STOP: u8 = 3;
/// The job panicked: its results are not whole.
const FAILED: u8 = 4;

/// The job to run: a closure on the poster's stack, valid while `Spinner::join` runs.
type Job = *mut (dyn FnMut() + Send);

/// The next batch's gather, in chunks of rows the helper runs between jobs.
#[derive(Clone, Copy)]
struct GatherJob {
    replay: *const Replay,
    batch: *mut Batch,
    n_step: usize,
    gamma: f32,
}

/// Rows per chunk of the background gather, one block of its transposes: a job posted
/// meanwhile waits at most one chunk.
const CHUNK_ROWS: usize = crate::nn::kernels::BLOCK_ROWS;

struct Shared {
    state: AtomicU8,
    job: std::cell::UnsafeCell<Option<Job>>,
    /// The background gather's generation (bits 32-63), chunks (16-31) and next chunk
    /// (0-15); its chunks done; its pointers (written by the owner before it publishes a
    /// generation).
    cursor: AtomicU64,
    done: AtomicU32,
    /// A chunk of the current generation panicked: the batch is not whole.
    gather_failed: AtomicBool,
    gather: std::cell::UnsafeCell<Option<GatherJob>>,
}

impl Shared {
    fn idle() -> Arc<Self> {
        Arc::new(Self {
            state: AtomicU8::new(IDLE),
            job: None.into(),
            cursor: AtomicU64::new(0),
            done: AtomicU32::new(0),
            gather_failed: AtomicBool::new(false),
            gather: None.into(),
        })
    }

    /// Claims and runs one chunk of the current background gather; false if none is left.
    fn gather_chunk(&self) -> bool {
        let cur = self.cursor.load(Ordering::Acquire);
        let (chunks, next) = ((cur >> 16) & 0xffff, cur & 0xffff);
        if next >= chunks || self.cursor.compare_exchange(cur, cur + 1, Ordering::AcqRel, Ordering::Acquire).is_err() {
            return false;
        }
        // SAFETY: the claim orders this after the generation's pointers were written, and
        // they are rewritten only once all its chunks, this one too, are done; only the
        // helper writes the batch while a generation runs (the owner waits)
        let g = unsafe { (*self.gather.get()).expect("a posted gather") };
        // SAFETY: as above: the posted pointers outlive the generation, the batch is ours alone
        let (replay, batch) = unsafe { (&*g.replay, &mut *g.batch) };
        let rows = (next as usize * CHUNK_ROWS)..((next as usize + 1) * CHUNK_ROWS).min(batch.idx.len());
        // a panic still counts the chunk done, so the owner's wait ends and reports it
        let gather = || replay.gather_rows(batch, rows, g.n_step, g.gamma, |_| true);
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(gather)).is_err() {
            self.gather_failed.store(true, Ordering::Relaxed);
        }
        self.done.fetch_add(1, Ordering::Release);
        true
    }

    /// SAFETY: the caller claimed the posted job (READY → RUNNING or READY → IDLE), whose
    /// poster is still inside `join`.
    unsafe fn run(&self) {
        // SAFETY: the claimed job is posted and its poster waits in `join` (the caller's contract)
        let job = unsafe { (*self.job.get()).expect("a posted job") };
        // SAFETY: as above: the closure lives on the poster's stack until `join` returns
        unsafe { (&mut *job)() }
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
            // the product buffer is allocated now; the jobs' passes run their products in order
            crate::nn::gemm::warm_up();
            let mut idle_since = Instant::now();
            loop {
                match s.state.load(Ordering::Acquire) {
                    READY if s.state.compare_exchange(READY, RUNNING, Ordering::AcqRel, Ordering::Acquire).is_ok() => {
                        // SAFETY: claimed; the owner waits in `join` until the state leaves RUNNING
                        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| unsafe { s.run() })).is_ok();
                        s.state.store(if ok { IDLE } else { FAILED }, Ordering::Release);
                        idle_since = Instant::now();
                    }
                    STOP => return,
                    IDLE if s.gather_chunk() => idle_since = Instant::now(),
                    // idle for long (an evaluation, a checkpoint): spin politely
                    _ if idle_since.elapsed() > Duration::from_millis(2) => std::thread::yield_now(),
                    _ => std::hint::spin_loop(),
                }
            }
        });
        Self { shared, thread: Some(thread) }
    }

    /// `a` on this thread ‖ `b` on the helper; `b` in line after `a` when the helper is busy
    /// with another job or has not started `b` by then.
    pub fn join<A, B: Send>(&self, a: impl FnOnce() -> A, b: impl FnOnce() -> B + Send) -> (A, B) {
        let s = &self.shared;
        if s.state.load(Ordering::Acquire) != IDLE {
            return (a(), b());
        }
        let (mut b, mut out) = (Some(b), None);
        let mut job = || out = Some((b.take().expect("run once"))());
        let job: &mut (dyn FnMut() + Send + '_) = &mut job;
        // SAFETY: IDLE: nobody reads the slot. The closure outlives its use: `Wait` below
        // returns only once the job is done or taken back, also when `a` unwinds.
        unsafe { *s.job.get() = Some(std::mem::transmute::<*mut (dyn FnMut() + Send + '_), Job>(job)) };
        s.state.store(READY, Ordering::Release);
        struct Wait<'a>(&'a Shared);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                let state = &self.0.state;
                if state.compare_exchange(READY, IDLE, Ordering::AcqRel, Ordering::Acquire).is_ok() {
                    // taken back unstarted; SAFETY: claimed by this thread, the closure still live
                    if !std::thread::panicking() {
                        unsafe { self.0.run() };
                    }
                    return;
                }
                wait_while(|| state.load(Ordering::Acquire) == RUNNING);
            }
        }
        let wait = Wait(s);
        let ra = a();
        drop(wait);
        assert!(
            s.state.compare_exchange(FAILED, IDLE, Ordering::AcqRel, Ordering::Acquire).is_err(),
            "a job on the helper thread panicked"
        );
        (ra, out.expect("the job ran"))
    }

    /// `replay.gather(batch, n_step, gamma, all rows)` on the helper, a chunk of rows at a
    /// time between the jobs `f` gives it, ‖ `f` on this thread; in line if the helper has
    /// not started it by the end of `f`.
    pub fn gather<R>(&self, replay: &Replay, batch: &mut Batch, n_step: usize, gamma: f32, f: impl FnOnce() -> R) -> R {
        let s = &self.shared;
        let chunks = batch.idx.len().div_ceil(CHUNK_ROWS) as u64;
        assert!(chunks < 1 << 16, "a batch of {} rows", batch.idx.len());
        let start = (((s.cursor.load(Ordering::Acquire) >> 32) + 1) << 32) | chunks << 16;
        // SAFETY: no chunk of the previous generation runs (all were done before it ended)
        unsafe { *s.gather.get() = Some(GatherJob { replay, batch, n_step, gamma }) };
        s.done.store(0, Ordering::Relaxed);
        s.cursor.store(start, Ordering::Release);
        // waits even if `f` unwinds, so the borrowed replay and batch outlive the chunks
        struct Wait<'a>(&'a Shared, u64);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                let (s, start) = (self.0, self.1);
                let chunks = (start >> 16) & 0xffff;
                // none started: take them all
                if s.cursor.compare_exchange(start, start | chunks, Ordering::AcqRel, Ordering::Acquire).is_ok() {
                    if !std::thread::panicking() {
                        // SAFETY: every chunk claimed by this thread, the pointers live
                        let g = unsafe { (*s.gather.get()).expect("posted") };
                        unsafe { (*g.replay).gather(&mut *g.batch, g.n_step, g.gamma, |_| true) };
                    }
                    return;
                }
                wait_while(|| (s.done.load(Ordering::Acquire) as u64) < chunks);
            }
        }
        let wait = Wait(s, start);
        let r = f();
        drop(wait);
        assert!(!s.gather_failed.swap(false, Ordering::Relaxed), "the helper thread's gather panicked");
        r
    }
}

/// Spins while `busy()`; after 50 µs yields, since the helper may have lost its core
/// mid-job and this one can give it back.
fn wait_while(busy: impl Fn() -> bool) {
    let t = Instant::now();
    while busy() {
        if t.elapsed() > Duration::from_micros(50) { std::thread::yield_now() } else { std::hint::spin_loop() }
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

    /// A gather that panics on the helper ends the owner's `gather` with a panic, not a hang.
    #[test]
    fn a_gather_panicking_on_the_helper_is_reported() {
        let sp = Spinner::new();
        let empty = Replay::new(10, 3, 1, 1); // gathering from it asserts
        let mut b = Batch::new(32, 3, 1, 1);
        let shared = sp.shared.clone();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            // wait in `f` until the helper has run a chunk, so none is taken back
            sp.gather(&empty, &mut b, 1, 0.9, || wait_while(|| shared.done.load(Ordering::Acquire) == 0))
        }));
        let msg = r.expect_err("must panic");
        assert_eq!(msg.downcast_ref::<&str>(), Some(&"the helper thread's gather panicked"));
        // and the helper still serves
        assert_eq!(sp.join(|| 1, || 2), (1, 2));
    }

    /// `join` gives both results whether the helper runs the job, is busy with another or
    /// never runs.
    #[test]
    fn joins_give_both_results_on_any_thread() {
        let (sp, idle) = (Spinner::new(), Spinner::without_helper());
        let work = |k: u64| (0..1_000 + k).fold(k, |h, i| h.wrapping_mul(31).wrapping_add(i));
        for k in 0..200u64 {
            let want = (work(k), work(k + 1));
            assert_eq!(sp.join(|| work(k), || work(k + 1)), want);
            assert_eq!(idle.join(|| work(k), || work(k + 1)), want);
            // the helper busy with the outer job: the inner one runs in line
            let (inner, outer) = sp.join(|| sp.join(|| work(k), || work(k + 1)), || work(k + 2));
            assert_eq!((inner, outer), (want, work(k + 2)));
        }
    }
}
