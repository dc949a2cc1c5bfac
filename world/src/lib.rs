//! The world process plays reality in simulation: it hosts the simulated robot (two PSM joint
//! models served over UDP in the sawSocketStreamer format, so arm_proc talks to it exactly as
//! to a dVRK) and steps the simulated cable (`sim::World`) against the robot's tool tips,
//! publishing the ground truth `CableState` for the simulated camera. The `lockstep` crate runs
//! the same world with the arm's real primitive planner and no clock.

pub mod box_walls;
pub mod cable_state;
pub mod front_end;
pub mod realtime;
pub mod safety_monitor;
pub mod saved_state;
pub mod sim_robot;
mod tool_pose;

pub use box_walls::box_walls;
pub use realtime::{WorldStats, run_world};
pub use safety_monitor::{MonitorCounts, SafetyMonitor, Violation};
pub use sim_robot::{RobotOptions, RobotSnapshot, SimRobot};
pub use tool_pose::tool_pose;
