//! What the workspace's tests share (a dev-dependency only: nothing the stack ships links it).

pub mod config;
pub mod frames;
pub mod fuzz;
pub mod knots;
pub mod process;

pub use tempfile::TempDir;

/// A temporary folder named after `prefix` (a test's namespace, say), removed when dropped.
pub fn temp_dir(prefix: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("{prefix}_"))
        .tempdir()
        .unwrap_or_else(|e| panic!("cannot make a temporary folder: {e}"))
}
