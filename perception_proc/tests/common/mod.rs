//! Helpers shared by perception_proc's integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use bus::messages::{FRAME_BYTES, Frame, FrameOrigin};
use platform::clock::monotonic_ns;
use sim::cable::CableParams;
use sim::knots::Tier;
use sim::{Appearance, Scene, render};
use stack_config::StackConfig;
use test_support::config::TestConfig;

/// The workspace root (tests run in the crate's folder).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The default configuration with the shipped models (absolute path) and `namespace`.
pub fn config(namespace: &str) -> StackConfig {
    TestConfig::new(namespace).shipped_models().config()
}

/// The seeded knot of `tier` as the simulated camera sees it (the stack's calibration, the
/// seed's appearance), captured now.
pub fn knot_frame(tier: Tier, seed: u64, config: &StackConfig) -> Box<Frame> {
    let knot = test_support::knots::knot(tier, seed);
    let nodes: Vec<[f64; 3]> = knot.cable.positions().to_vec();
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap();
    let scene = Scene {
        nodes: &nodes,
        radius: CableParams::default().radius,
        grippers: [None, None],
    };
    let mut frame = Frame::boxed_blank();
    render(
        &scene,
        &Appearance::from_seed(seed),
        &camera,
        seed,
        &mut frame.pixels[..FRAME_BYTES],
    )
    .expect("render");
    frame.set_header(seed, monotonic_ns(), FrameOrigin::Simulated);
    frame
}
