//! The launcher: starts the stack's processes the way the systemd units in deploy/systemd do,
//! for a developer machine or a robot PC without them, both from the one process graph
//! (`process_graph`); `launcher units --out DIR` writes those units.
//!
//! - Start order world (only with `camera.backend = "sim"`), arm_proc, camera_proc,
//!   perception_proc, planner_proc; each after the one before reported `READY=1` through the
//!   sd_notify socket the launcher gives it (or after `--ready-timeout`).
//! - Watchdog: each process gets `WATCHDOG_USEC` (the units' `WatchdogSec=`); one silent for
//!   that long gets SIGABRT, like under systemd.
//! - `Restart=on-failure`: a non-zero exit or a signal restarts the process after 0.1 s,
//!   doubling to 8 s; at most 5 starts in 60 s (`StartLimitBurst=5`), then the launcher stops
//!   the stack and exits 1.
//! - planner_proc exiting with status 0 ends the episode: the stack is stopped, exit 0.
//! - Stop (that, SIGINT/SIGTERM, or giving up): SIGTERM in reverse start order, SIGKILL after
//!   5 s each, then the iceoryx2 resources of dead nodes are removed and checked gone.

pub mod child;
pub mod cli;
pub mod processes;
pub mod restart;
pub mod supervisor;
pub mod units;

pub use cli::{Command, Options, parse_args};
pub use supervisor::{Outcome, run};
