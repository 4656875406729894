//! The simulator: kinematics, hydraulic actuators and the machine that combines them.
//! It knows nothing of learning.

pub mod actuator;
pub mod angle_gain;
pub mod excavator;
pub mod kinematics;
pub mod learned;
pub mod machine;
pub mod randomize;
pub mod sensor;
pub mod valve;

pub use actuator::ActuatorParams;
pub use excavator::{Excavator, LearnedMotion, Motion};
pub use kinematics::{ExcavatorParams, N_JOINTS, Pose};
pub use machine::Machine;
pub use randomize::RandomizeParams;
pub use sensor::{Reading, SensorParams, SensorState, Sensors};
pub use valve::PerJoint;
