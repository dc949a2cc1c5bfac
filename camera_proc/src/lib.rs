//! camera_proc: one frame source behind a trait, published at a fixed rate, each frame written
//! straight into a loaned shared-memory sample and announced through the stream's event.
//!
//! Sources: `pattern` (a moving test pattern, for checking the IPC path end to end). The `sim`,
//! `replay` and `opencv` sources of the architecture arrive with the simulated world (step 3).

pub mod pattern;
pub mod publish;
pub mod source;

pub use pattern::PatternSource;
pub use publish::{CameraError, CameraStats, run_camera};
pub use source::{FrameSource, SourceError};
