//! perception_proc: takes camera frames out of shared memory where they lie and checks them
//! (layout, age, sequence) before anything reads their pixels; `contour` is the contour
//! analysis of Sec. V-B (Eq. 5 and 6). The learned models of Sec. IV-V and the query service
//! that answer the planner come in step 5.

pub mod contour;
pub mod intake;
pub mod latency;

pub use contour::{ContourAnalyzer, ContourError, ContourParams};
pub use intake::{FrameIntake, IntakeStats, run_intake};
pub use latency::LatencyWindow;
