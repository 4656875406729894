//! excavator-rl: TD3/DDPG controllers for a 4-DOF hydraulic excavator, with the per-joint
//! independent reward of Yoo, Jung & Kim. Layers, bottom up (docs/architecture.md):
//! `sim` (the machine; knows nothing of learning), `nn` and `rl` (the learner; it sees the
//! `rl::Env` trait and vectors, nothing of excavators), `task` (the excavator's env,
//! observation and reward), `eval`, `store` (model files and checkpoints), `run` (a training
//! run) and `evaluate` (an evaluation). The command line, the terminal and Ctrl-C belong to
//! the binary (`main.rs`, `cli.rs`, `cmd/`).

pub mod config;
pub mod deploy;
pub mod error;
pub mod eval;
pub mod evaluate;
pub mod files;
pub mod ident;
pub mod limits;
pub mod nn;
pub mod perf;
pub mod rl;
pub mod run;
pub mod setup;
pub mod sim;
pub mod simd;
pub mod store;
pub mod task;
pub mod tensors;

pub use error::Error;
