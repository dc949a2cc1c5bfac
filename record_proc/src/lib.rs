//! record_proc: every bus stream into one MCAP file with Foxglove's well-known schemas, and the
//! same messages live over the Foxglove WebSocket protocol when `record.live` asks for it.
//!
//! - [`encode`]: bus messages as Foxglove messages (pure functions).
//! - [`recorder`]: the Foxglove context, its MCAP sink and live server, fed sample by sample.
//! - [`service`]: the IPC loop that feeds it.

pub mod counts;
pub mod encode;
pub mod hold;
pub mod recorder;
pub mod service;

pub use recorder::{RecordError, RecordStats, Recorder, UnixClock, free_path, topics};
pub use service::{ServiceError, run_recorder};
