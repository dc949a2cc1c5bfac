//! arm_proc: owns the robot's safety. In this build it takes the planner's commands, refuses
//! every unsafe one with the reason in `ArmState`, and executes only what needs no motion
//! (Hold). It has no motion backend yet: PSM kinematics, the fixed-rate loop and the dVRK
//! backends arrive in step 2, and until then any motion primitive is answered with a fault and
//! the arm does not move.

pub mod intake;
pub mod service;

pub use intake::{CommandIntake, Decision};
pub use service::run_arm;
