//! perception_proc: answers the planner's queries about camera frames with HULK's keypoints
//! (Sec. IV-B), LOKI's refinements (Sec. V-A), SPiDERMan's density comparisons and the contour
//! analysis of Sec. V-B, each stage timed against its budget. Frames are read where they lie in
//! shared memory and checked (layout, age, sequence) before any pixel is read.

pub mod contour;
pub mod decode;
pub mod intake;
pub mod keyframes;
pub mod latency;
pub mod models;
pub mod pipeline;
pub mod preprocess;
pub mod service;

pub use contour::{ContourAnalyzer, ContourError, ContourParams};
pub use intake::{FrameIntake, IntakeStats};
pub use latency::LatencyWindow;
pub use pipeline::{Perception, QueryError, StartError};
pub use service::{resident_mib, run_service};
