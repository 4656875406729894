//! Reinforcement learning: replay, exploration noise, TD3/DDPG, the training loop.
//! Generic over `env::Env`; nothing here knows about excavators.

pub mod agent;
pub mod noise;
pub mod replay;
pub mod trainer;

pub use agent::{Agent, AgentParams, Algo, UpdateStats};
pub use trainer::{TrainParams, Trainer};

/// Run `f` inside a rayon pool of `threads` threads: with two, the independent tasks of every
/// update run side by side (`Agent::update`). The results do not depend on the count.
/// Every thread of the pool allocates its matrix-product buffer here, before `f`.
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
