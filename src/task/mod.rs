//! The excavator task: the point-chasing environment, its observation features, the paper's
//! rewards and the term errors they share, the training-target generator and the paths (files, random lines and shapes).
//! The only part of the crate that knows the excavator's observation and reward.

pub mod env;
pub mod obs;
pub mod reference;
pub mod region;
pub mod reward;
pub mod shapes;
pub mod targets;
pub mod terms;
pub mod traj;
