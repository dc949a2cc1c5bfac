//! planner_proc: sends primitives to the arm and waits for each one's outcome (done, fault or
//! refusal), never assuming a move happened. Algorithm 1, the policies, perception queries and
//! the episode journal build on this link in step 6.

pub mod algorithm;
pub mod arm_link;
pub mod commander;
pub mod episode;
pub mod live;
pub mod notify;
pub mod process;

pub use arm_link::{ArmLink, Outcome};
