//! The world process plays reality in simulation. In this build it hosts the simulated robot:
//! two PSM joint models served over UDP in the sawSocketStreamer format, so arm_proc talks to it
//! exactly as to a dVRK, and a killed arm_proc leaves it holding its last setpoint. The cable
//! physics, knots, grasping and ground truth join it in step 3.

pub mod sim_robot;

pub use sim_robot::{RobotSnapshot, SimRobot};
