//! arm_proc: owns the robot's safety. Turns each primitive into time-synchronised Cartesian
//! waypoints for both PSMs, solves them by inverse kinematics, interpolates joint setpoints within
//! the dVRK's velocity and acceleration limits and streams them at a fixed rate (1 kHz default)
//! to a backend: the dVRK's sawSocketStreamer over UDP (the real robot or the simulated one), or
//! an in-process joint model.
//!
//! Threads: the real-time loop (`rt::run`, no allocation, no locks, no blocking calls), the
//! backend's socket threads, and the IPC thread (`service`) that plans commands and publishes
//! `ArmState`. They share lock-free queues and cells only.

// Joint loops index several parallel per-joint tables (limits, tolerances, both arms): the
// joint number reads clearer than a zip of iterators.
#![allow(clippy::needless_range_loop)]

pub mod backend;
pub mod controller;
pub mod intake;
pub mod primitives;
pub mod rt;
pub mod service;
pub mod silence;
pub mod trajectory;

pub use service::run_arm;
