//! Reinforcement learning: replay, exploration noise, TD3/DDPG, the training loop.
//! Generic over `Env`; nothing here knows about excavators.

pub mod agent;
pub mod env;
pub mod learner;
pub mod net;
pub mod noise;
pub mod parallel;
pub mod replay;
mod spinner;
#[cfg(test)]
mod testenv;
pub mod trainer;

pub use agent::{Agent, AgentParams, Algo, UpdateStats};
pub use env::{Env, Step};
pub use learner::Learner;
pub use parallel::{Exec, cores, with_threads};
pub use trainer::{TrainParams, Trainer};
