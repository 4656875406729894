//! Heap allocations in steady state, counted with a global allocator wrapper.
//!
//! Nothing is allocated per environment step or per training step with its update, on one
//! thread or two: the buffers (workspaces, replay, each thread's matrix-product buffer) are
//! all allocated before the steady state.
//!
//! Only the threads doing the measured work count (the test's own thread and the threads of
//! the training pool). Counting every thread, a CI run once saw 4 allocations inside the
//! environment's window that 30 local runs never showed; other threads of the process
//! (libtest's own, most likely) allocate at moments of their choosing.

use excavator_rl::config::Config;
use excavator_rl::nn::gemm;
use excavator_rl::rl::env::Env;
use excavator_rl::setup;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // const-initialised, no destructor: safe to read inside the allocator
    static TRACKED: Cell<bool> = const { Cell::new(false) };
}

/// Count this thread's allocations from now on.
fn track_this_thread() {
    TRACKED.with(|t| t.set(true));
}

fn count() {
    if TRACKED.with(|t| t.get()) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.load(Ordering::SeqCst)
}

/// One test function: the counter is process-wide and tests run in parallel threads.
#[test]
fn steady_state_allocations() {
    track_this_thread();
    // the counter works: a boxed value on this thread counts
    let a0 = allocs();
    std::hint::black_box(Box::new(1u64));
    assert_eq!(allocs() - a0, 1);
    // the simulator with reward and observation: none
    let mut env = setup::env(&Config::default());
    let mut obs = vec![0.0; 17];
    env.reset(1, &mut obs);
    env.step(&[0.1, 0.2, 0.3, 0.4], &mut obs);
    let before = allocs();
    for k in 0..5_000 {
        let a = (k as f32 * 0.01).sin();
        env.step(&[a, -a, 0.5 * a, 0.2], &mut obs);
    }
    assert_eq!(allocs() - before, 0, "env steps allocate");

    // the training loop with TD3 updates: Table I nets at batch 256 (the default config), and
    // the recommended preset (58 inputs with the IK view, 2 x 64 nets, batch 128)
    let preset =
        Config::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/td3_independent.toml")))
            .expect("preset");
    for (name, mut cfg) in [("default", Config::default()), ("td3_independent.toml", preset)] {
        cfg.train.learning_starts = 300;
        cfg.train.buffer_size = 5_000;
        cfg.env.episode_steps = 100_000; // no episode end inside the measured window
        let mut t = setup::trainer(&cfg);
        for _ in 0..400 {
            t.step();
        }
        // on one thread, then with the update's independent tasks side by side on two
        for threads in [1, 2] {
            excavator_rl::rl::with_threads(threads, || {
                rayon::broadcast(|_| track_this_thread()); // every thread of the pool
                // a new pool's first steps may allocate once per worker (the pool's per-thread
                // state, set up whenever timing first makes a worker steal), and the learner's
                // gather probe (its first 1,000 updates on two threads) starts its helper
                // thread once per block: not steady state
                for _ in 0..if threads == 2 { 1_050 } else { 20 } {
                    t.step();
                }
                let (a0, g0) = (allocs(), gemm::calls());
                for _ in 0..200 {
                    std::hint::black_box(t.step());
                }
                let (n_alloc, n_gemm) = (allocs() - a0, gemm::calls() - g0);
                assert!(n_gemm > 200 * 40, "{n_gemm} products");
                assert_eq!(n_alloc, 0, "{name}, {threads} threads: {n_alloc} allocations in 200 training steps");
                eprintln!("{name}: 200 training steps on {threads} threads, {n_gemm} products: no allocation");
            })
            .expect("pool");
        }
    }
}
