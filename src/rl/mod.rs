//! Reinforcement learning: replay, exploration noise, TD3/DDPG, the training loop.
//! Generic over `env::Env`; nothing here knows about excavators.

pub mod agent;
mod ahead;
pub mod net;
pub mod noise;
pub mod parallel;
pub mod replay;
mod spinner;
pub mod trainer;

pub use agent::{Agent, AgentParams, Algo, UpdateStats};
pub use parallel::{cores, with_threads};
pub use trainer::{TrainParams, Trainer};
