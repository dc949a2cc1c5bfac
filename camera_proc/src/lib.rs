//! camera_proc: one frame source behind a trait, published at a fixed rate, each frame written
//! straight into a loaned shared-memory sample and announced through the stream's event.
//!
//! Sources: `sim` (renders the world's cable state), `replay` (a folder of images), `opencv`
//! (a real camera through VideoCapture), `pattern` (a moving test pattern, for checking the IPC
//! path end to end).

mod bgr;
pub mod opencv_camera;
pub mod pattern;
pub mod publish;
pub mod replay;
pub mod sim_source;
pub mod source;

pub use opencv_camera::OpenCvSource;
pub use pattern::PatternSource;
pub use publish::{CameraError, CameraStats, run_camera};
pub use replay::ReplaySource;
pub use sim_source::{SimSource, camera_from_calibration};
pub use source::{FrameSource, SourceError};
