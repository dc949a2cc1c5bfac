//! Common ground of the untangling stack: message types, service names, the configuration,
//! clocks, calibration and the iceoryx2 IPC layer.

pub mod calibration;
pub mod cli;
pub mod clock;
pub mod config;
pub mod fixed;
pub mod ipc;
pub mod messages;
pub mod sched;
pub mod services;
