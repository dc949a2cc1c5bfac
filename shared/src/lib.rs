//! Common ground of the untangling stack: message types, service names, the configuration,
//! clocks, calibration and the iceoryx2 IPC layer.

pub mod calibration;
pub mod cli;
pub mod clock;
pub mod config;
pub mod dvrk_protocol;
pub mod fixed;
pub mod ipc;
pub mod kinematics;
pub mod messages;
pub mod psm_model;
pub mod sched;
pub mod services;
pub mod shutdown;
