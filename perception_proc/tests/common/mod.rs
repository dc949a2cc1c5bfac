//! Helpers shared by perception_proc's integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use stack_config::StackConfig;
use test_support::config::TestConfig;

pub use test_support::frames::knot_frame;

/// The workspace root (tests run in the crate's folder).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The default configuration with the shipped models (absolute path) and `namespace`.
pub fn config(namespace: &str) -> StackConfig {
    TestConfig::new(namespace).shipped_models().config()
}
