//! Common ground of the untangling stack: message types, service names, the configuration,
//! clocks, calibration, the iceoryx2 IPC layer, and what both the arm and the simulated world
//! need: PSM kinematics, the sawSocketStreamer protocol and the PSM joint model; and the systemd
//! notification protocol every process speaks.

// Joint loops index several parallel per-joint tables (limits, tolerances, both arms): the
// joint number reads clearer than a zip of iterators.
#![allow(clippy::needless_range_loop)]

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
pub mod sd_notify;
pub mod services;
pub mod shutdown;
