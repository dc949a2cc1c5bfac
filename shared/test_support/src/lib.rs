//! What the workspace's tests share (a dev-dependency only: nothing the stack ships links it).

pub mod config;
pub mod fuzz;
pub mod knots;
pub mod process;
