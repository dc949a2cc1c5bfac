//! Registration against the simulated camera, moved 1 cm and turned 2 degrees from where the
//! stack's default calibration puts it: the marker on the simulated tool is found in every
//! image, its corners reproject within a pixel, and the hand-eye solve recovers the camera
//! within 2 mm and half a degree.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use register::{Intrinsics, camera_in_base, detect_marker, marker_pose};
use sim::camera::{CameraModel, CameraPose};
use sim::marker::{MARKER_SIDE_M, MarkerPose};
use sim::render::{GripperView, Scene, render};

/// The stack's default simulated camera (0.24 x 0.18 m over 640x480, 0.6 m up), moved.
fn moved_camera() -> CameraModel {
    let mut c = CameraModel::top_down(640.0 / 0.24, [320.0, 240.0], 0.6);
    c.pose = CameraPose {
        offset_m: [0.01, 0.0, 0.0],
        tilt_rad: [0.0, 2f64.to_radians(), 0.0],
    };
    c
}

/// A tool pose in the table frame: tip at `tip`, its approach axis (tool z) tilted from
/// straight down by `tilt_deg` towards azimuth `azimuth_deg`, rolled `roll_deg` about it.
fn tool(tip: [f64; 3], tilt_deg: f64, azimuth_deg: f64, roll_deg: f64) -> Isometry3<f64> {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians());
    let az = azimuth_deg.to_radians();
    let tilt_axis = nalgebra::Unit::new_normalize(Vector3::new(-az.sin(), az.cos(), 0.0));
    let tilt = UnitQuaternion::from_axis_angle(&tilt_axis, tilt_deg.to_radians());
    Isometry3::from_parts(
        Translation3::new(tip[0], tip[1], tip[2]),
        tilt * down * roll,
    )
}

fn view(pose: &Isometry3<f64>) -> GripperView {
    let m = pose.rotation.to_rotation_matrix();
    let col = |c: usize| [m[(0, c)], m[(1, c)], m[(2, c)]];
    let t = pose.translation.vector;
    GripperView {
        tip: [t.x, t.y, t.z],
        approach: col(2),
        closing: col(1),
        jaw_angle_rad: 0.3,
    }
}

/// The poses the tool is moved through: over the view (right of its centre: the flag stands
/// out to the tool's left, and the moved camera sees the table shifted left), tilted various
/// ways and rolled.
fn poses() -> Vec<Isometry3<f64>> {
    let mut out = vec![];
    for (i, (x, y)) in [
        (0.0, 0.03),
        (0.05, 0.03),
        (0.03, -0.03),
        (0.0, -0.02),
        (0.05, -0.01),
    ]
    .iter()
    .enumerate()
    {
        for (j, (tilt, azimuth, roll)) in [
            (0.0, 0.0, 0.0),
            (20.0, 90.0 * i as f64, 30.0),
            (15.0, 45.0 + 90.0 * i as f64, -40.0),
        ]
        .iter()
        .enumerate()
        {
            out.push(tool(
                [*x, *y, 0.03 + 0.01 * j as f64],
                *tilt,
                *azimuth,
                *roll,
            ));
        }
    }
    out
}

/// The camera's own intrinsics: what registration takes as known.
fn intrinsics_of(camera: &CameraModel) -> Intrinsics {
    Intrinsics {
        focal_px: camera.focal_px,
        principal: camera.principal,
        width: camera.width,
        height: camera.height,
    }
}

fn image(camera: &CameraModel, tool: &Isometry3<f64>) -> Vec<u8> {
    let nodes: Vec<[f64; 3]> = (0..60)
        .map(|i| [-0.09 + 0.003 * i as f64, -0.06, 0.002])
        .collect();
    let g = view(tool);
    let scene = Scene {
        nodes: &nodes,
        radius: 0.002,
        grippers: [Some(g), None],
    };
    let mut rgb = vec![0u8; (camera.width * camera.height * 3) as usize];
    render(
        &scene,
        &sim::appearance::Appearance::from_seed(1),
        camera,
        1,
        &mut rgb,
    )
    .unwrap();
    sim::marker::draw(&MarkerPose::on_tool(&g).unwrap(), camera, &mut rgb);
    rgb
}

#[test]
fn the_moved_simulated_camera_is_recovered() {
    let camera = moved_camera();
    let intrinsics = intrinsics_of(&camera);
    let (mut grippers, mut sightings, mut observations) = (vec![], vec![], vec![]);
    let mut worst_rms: f64 = 0.0;
    for pose in poses() {
        let rgb = image(&camera, &pose);
        let corners = detect_marker(&rgb, &intrinsics).unwrap_or_else(|e| panic!("{e} at {pose}"));
        let sighting = marker_pose(&corners, MARKER_SIDE_M, &intrinsics).unwrap();
        worst_rms = worst_rms.max(sighting.reprojection_rms_px);
        grippers.push(pose);
        observations.push(register::Observation {
            gripper_in_base: pose,
            corners,
        });
        sightings.push(sighting.marker_in_camera);
    }
    eprintln!(
        "{} poses, worst corner reprojection {worst_rms:.3} px",
        grippers.len()
    );
    assert!(worst_rms <= 1.0, "{worst_rms} px");
    // The tool's poses are in the table frame here: the camera comes out in the table's.
    let closed_form = camera_in_base(&grippers, &sightings).unwrap();
    let fit = register::register(&observations, MARKER_SIDE_M, &intrinsics).unwrap();
    eprintln!("fit over {} poses: {:.3} px RMS", fit.poses, fit.rms_px);
    assert!(fit.rms_px <= 1.0);
    let found = fit.camera_in_base;
    let r = camera.rotation_in_table();
    let truth = Isometry3::from_parts(
        Translation3::from(Vector3::from(camera.centre())),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_fn(
            |i, j| r[i][j],
        ))),
    );
    let moved_mm = (found.translation.vector - truth.translation.vector).norm() * 1e3;
    let turned_deg = found.rotation.angle_to(&truth.rotation).to_degrees();
    eprintln!(
        "recovered within {moved_mm:.2} mm and {turned_deg:.3} deg (the closed form alone: {:.2} mm, {:.3} deg)",
        (closed_form.translation.vector - truth.translation.vector).norm() * 1e3,
        closed_form.rotation.angle_to(&truth.rotation).to_degrees()
    );
    assert!(moved_mm <= 2.0, "{moved_mm} mm");
    assert!(turned_deg <= 0.5, "{turned_deg} deg");
}

#[test]
fn an_image_without_the_marker_says_so() {
    let camera = moved_camera();
    let intrinsics = intrinsics_of(&camera);
    let rgb = vec![120u8; 640 * 480 * 3];
    let e = detect_marker(&rgb, &intrinsics).unwrap_err();
    assert!(
        matches!(e, register::RegisterError::MarkerNotFound { .. }),
        "{e}"
    );
    assert!(matches!(
        detect_marker(&rgb[..100], &intrinsics),
        Err(register::RegisterError::ImageSize { .. })
    ));
}

/// The registration `register` runs, with the arm's own poses: PSM1's tool at each of
/// [`register::TARGETS`] as the workcell's kinematics puts it (forward kinematics of the joints
/// the inverse gives, as arm_proc reports them), seen by the stack's simulated camera moved
/// 1 cm and turned 2 degrees. The poses lean only as a grasp does, so this is the harder set.
#[test]
fn the_arms_registration_poses_recover_the_moved_camera() {
    let config = stack_config::StackConfig::defaults().unwrap();
    let cell = dvrk::kinematics::Workcell::new(&dvrk::kinematics::WorkcellGeometry {
        rcm_m: config.arm.rcm_m,
        base_yaw_deg: config.arm.base_yaw_deg,
        home_m: config.arm.home_m,
        approach_tilt_deg: config.arm.approach_tilt_deg,
    })
    .unwrap();
    let mut camera = calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap();
    camera.pose = moved_camera().pose;
    let intrinsics = Intrinsics {
        focal_px: config.calibration_points.focal_px,
        principal: config.calibration_points.principal_px,
        width: 640,
        height: 480,
    };
    let mut observations = vec![];
    let mut seed = cell.home_joints[0];
    for [x, y, z, theta] in register::TARGETS {
        let target = cell.tool_pose(0, x, y, z, theta);
        seed = cell.solve(0, &target, &seed).unwrap();
        let pose = cell.mounts[0].forward(&seed);
        let rgb = image(&camera, &pose);
        let corners = detect_marker(&rgb, &intrinsics)
            .unwrap_or_else(|e| panic!("{e} at ({x}, {y}, {z}, {theta})"));
        observations.push(register::Observation {
            gripper_in_base: pose,
            corners,
        });
    }
    let fit = register::register(&observations, MARKER_SIDE_M, &intrinsics).unwrap();
    let r = camera.rotation_in_table();
    let truth = Isometry3::from_parts(
        Translation3::from(Vector3::from(camera.centre())),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_fn(
            |i, j| r[i][j],
        ))),
    );
    let moved_mm = (fit.camera_in_base.translation.vector - truth.translation.vector).norm() * 1e3;
    let turned_deg = fit
        .camera_in_base
        .rotation
        .angle_to(&truth.rotation)
        .to_degrees();
    eprintln!(
        "{} poses: {:.3} px RMS, recovered within {moved_mm:.2} mm and {turned_deg:.3} deg (off by {:?}; focal {} principal {:?})",
        fit.poses,
        fit.rms_px,
        (fit.camera_in_base.translation.vector - truth.translation.vector) * 1e3,
        camera.focal_px,
        camera.principal
    );
    assert!(fit.rms_px <= 1.0);
    assert!(moved_mm <= 2.0, "{moved_mm} mm");
    assert!(turned_deg <= 0.5, "{turned_deg} deg");
}
