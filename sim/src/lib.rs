//! The simulated reality of the stack (simulation only). Pure computation, no IPC: the world
//! process, the simulated camera, dataset generation and the lock-step evaluation all use it.
//!
//! Frames: the table frame (metres; origin at the workspace centre, x to the right of the image,
//! y towards the top of the image, z up from the table surface). A cable is an ordered polyline
//! of sphere centres from the left end (index 0) to the right end.
#![allow(clippy::needless_range_loop)]

pub mod appearance;
pub mod cable;
pub mod camera;
pub mod grasp;
pub mod knot_fixture;
pub mod knots;
pub mod oracle;
pub mod pull;
pub mod render;
pub mod rng;
pub mod topology;
pub mod v3;
pub mod world;

/// A point in the table frame, metres.
pub type Point = [f64; 3];

/// Most spheres a simulated cable may have (the capacity of `CableState`).
pub const MAX_NODES: usize = 256;

pub use appearance::Appearance;
pub use camera::CameraModel;
pub use render::{GripperView, RenderError, Scene, render, render_labels};
