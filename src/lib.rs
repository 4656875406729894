//! excavator-rl: TD3/DDPG controllers for a 4-DOF hydraulic excavator, with the per-joint
//! independent reward of Yoo, Jung & Kim. The simulator (`sim`) knows nothing of learning;
//! the learner (`nn`, `rl`) knows nothing of excavators — it sees the `env::Env` trait.

pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod compare;
pub mod config;
pub mod env;
pub mod eval;
pub mod model;
pub mod nn;
pub mod plot;
pub mod reward;
pub mod rl;
pub mod run;
pub mod sim;
pub mod traj;
