//! perception_proc: takes camera frames out of shared memory where they lie and checks them
//! (layout, age, sequence) before anything reads their pixels. The learned models and the
//! contour analysis of Sec. IV-V that answer the planner's queries come in step 5.

pub mod intake;
pub mod latency;

pub use intake::{FrameIntake, IntakeStats, run_intake};
pub use latency::LatencyWindow;
pub mod models;
pub mod decode;
pub mod preprocess;
