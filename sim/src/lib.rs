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
pub mod marker;
pub mod oracle;
pub mod pull;
pub mod render;
pub mod rng;
pub mod topology;
pub mod v3;
pub mod world;

/// A point in the table frame, metres.
pub type Point = [f64; 3];

/// The world's dynamics, raised by hand whenever a change to them (the cable, its contacts, the
/// tools as bodies, the grasp model) changes what a seeded episode does. Kept data made under
/// another version is refused (datagen's store of cable states); the knots have their own
/// version ([`knot_fixture::GENERATOR_VERSION`]), since a change to the tools alone leaves them
/// as they were. 1: step 2's physics (generator 4 and the tools' friction budget of 9a92ad0).
pub const PHYSICS_VERSION: u32 = 1;

/// Most spheres a simulated cable may have (the capacity of `CableState`).
pub const MAX_NODES: usize = 256;

pub use appearance::Appearance;
pub use camera::CameraModel;
pub use render::{GripperView, RenderError, Scene, render, render_labels};
