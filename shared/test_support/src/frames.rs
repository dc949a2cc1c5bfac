//! Frames as the simulated camera shows them, for tests and benches that feed perception.

use bus::messages::{FRAME_BYTES, Frame, FrameOrigin};
use platform::clock::monotonic_ns;
use sim::cable::CableParams;
use sim::knots::Tier;
use sim::{Appearance, Scene, render};
use stack_config::StackConfig;

/// The kept knot of `tier` and `seed` as the stack's calibrated simulated camera sees it, with
/// the seed's appearance and noise, as frame number `seed`, captured now.
pub fn knot_frame(tier: Tier, seed: u64, config: &StackConfig) -> Box<Frame> {
    let knot = crate::knots::knot(tier, seed);
    let nodes: Vec<[f64; 3]> = knot.cable.positions().to_vec();
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration)
        .unwrap_or_else(|e| panic!("the configuration's calibration: {e}"));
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
    .unwrap_or_else(|e| panic!("rendering tier {} seed {seed}: {e}", tier.number()));
    frame.set_header(seed, monotonic_ns(), FrameOrigin::Simulated);
    frame
}
