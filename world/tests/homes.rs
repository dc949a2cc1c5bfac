//! The grippers' home poses lie outside the camera's field of view (the paper's homes are
//! "outside of the field of view"): at home no pixel of either tool, nor of its shadow, is in
//! the frame the simulated camera renders. The renderer's labels mark tools as background, so
//! the frame with both tools is compared with the frame without them.

use calibration::sim_camera::camera_from_calibration;
use dvrk::kinematics::{Workcell, WorkcellGeometry};
use sim::appearance::Appearance;
use sim::render::{GripperView, Scene, render};
use stack_config::StackConfig;
use world::tool_pose;

fn frame(config: &StackConfig, grippers: [Option<GripperView>; 2]) -> Vec<u8> {
    let camera = camera_from_calibration(&config.calibration).expect("camera");
    let r = sim::cable::CableParams::default().radius;
    // A short cable in the middle of the box: the scene needs one.
    let nodes: Vec<[f64; 3]> = (0..10).map(|i| [i as f64 * 0.9 * r, 0.0, r]).collect();
    let scene = Scene {
        nodes: &nodes,
        radius: r,
        grippers,
    };
    let mut rgb = vec![0u8; (camera.width * camera.height * 3) as usize];
    render(&scene, &Appearance::from_seed(1), &camera, 0, &mut rgb).expect("render");
    rgb
}

fn views_at(config: &StackConfig, home_m: [[f64; 3]; 2]) -> [Option<GripperView>; 2] {
    let a = &config.arm;
    let cell = Workcell::new(&WorkcellGeometry {
        rcm_m: a.rcm_m,
        base_yaw_deg: a.base_yaw_deg,
        home_m,
        approach_tilt_deg: a.approach_tilt_deg,
    })
    .expect("homes reachable");
    let open = a.jaw_open_deg.to_radians();
    [0, 1].map(|i| {
        let t = tool_pose(&cell.mounts[i], &cell.home_joints[i], open);
        Some(GripperView {
            tip: t.tip,
            approach: t.approach(),
            closing: t.closing(),
            jaw_angle_rad: open,
        })
    })
}

fn tool_pixels(config: &StackConfig, home_m: [[f64; 3]; 2]) -> usize {
    let without = frame(config, [None, None]);
    let with = frame(config, views_at(config, home_m));
    without
        .chunks(3)
        .zip(with.chunks(3))
        .filter(|(a, b)| a != b)
        .count()
}

#[test]
fn at_home_no_tool_pixel_is_in_the_frame() {
    let config = StackConfig::defaults().expect("defaults");
    assert_eq!(tool_pixels(&config, config.arm.home_m), 0);
    // The check sees tools: each arm 1.5 cm nearer the box is in the frame (the renderer draws
    // the shaft along the tilted tool axis, 15 cm up and inwards from the wrist).
    for side in 0..2 {
        let mut nearer = config.arm.home_m;
        nearer[side][0] -= 0.015_f64.copysign(nearer[side][0]);
        assert!(tool_pixels(&config, nearer) > 100, "arm {side}");
    }
}
