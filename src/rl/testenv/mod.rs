//! Small environments with known answers that test the learner: gymnasium's Pendulum-v1
//! (an exact port, its golden file) and a point driven to a goal.

pub mod pendulum;
pub mod point;
