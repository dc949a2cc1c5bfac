//! camera_proc: one frame source behind a trait, published at a fixed rate, each frame written
//! straight into a loaned shared-memory sample and announced through the stream's event.
//!
//! Sources: `sim` (renders the world's cable state; cargo feature `sim`, on by default),
//! `replay` (a folder of images, or a recording's frames at their recorded times), `opencv` (a
//! real camera through VideoCapture), `pattern` (a moving test pattern, for checking the IPC
//! path end to end).

pub mod backend;
mod bgr;
pub mod mcap_replay;
pub mod opencv_camera;
pub mod pattern;
pub mod publish;
pub mod replay;
#[cfg(feature = "sim")]
pub mod sim_source;
pub mod source;

pub use backend::{OpenError, open_source};
pub use mcap_replay::McapReplaySource;
pub use opencv_camera::OpenCvSource;
pub use pattern::PatternSource;
pub use publish::{CameraError, CameraStats, run_camera};
pub use replay::ReplaySource;
#[cfg(feature = "sim")]
pub use sim_source::SimSource;
pub use source::{FrameSource, SourceError};
