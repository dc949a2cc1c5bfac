//! What every process needs from the operating system: CLOCK_MONOTONIC time, the periodic loop
//! on it, CPU placement, termination signals, and the systemd notification protocol.

pub mod clock;
pub mod log;
pub mod periodic;
pub mod sched;
pub mod sd_notify;
pub mod shutdown;
