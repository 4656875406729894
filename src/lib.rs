//! excavator-rl: TD3/DDPG controllers for a 4-DOF hydraulic excavator, with the per-joint
//! independent reward of Yoo, Jung & Kim. Layers, bottom up (docs/architecture.md):
//! `sim` (the machine; knows nothing of learning), `nn` and `rl` (the learner; it sees the
//! `env::Env` trait and vectors, nothing of excavators), `task` (the excavator's env,
//! observation and reward), `eval`, `store` (model files and checkpoints), `run` (a training
//! run) and `cmd` (one module per subcommand). The command line itself lives in the binary.

pub mod cmd;
pub mod config;
pub mod env;
pub mod error;
pub mod eval;
pub mod files;
pub mod interrupt;
pub mod limits;
pub mod nn;
pub mod rl;
pub mod run;
pub mod setup;
pub mod sim;
pub mod store;
pub mod task;
pub mod tensors;

pub use error::Error;
