//! Camera registration, the way jhu-dvrk/dvrk_camera_registration does it: an ArUco marker
//! (DICT_4X4_50) on the tool, the PSM moved through a set of poses, the marker's pose in each
//! image by `solvePnP`, then `calibrateHandEye` for where the camera stands against the PSM's
//! base. The camera is fixed and the marker moves with the tool (eye-to-hand): OpenCV's
//! hand-eye solver is given the base in the gripper's frame, and answers the camera in the
//! base's.
//!
//! The intrinsics (focal length, principal point) are the camera's own calibration and are
//! taken as known; this finds the extrinsics.

pub mod session;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use opencv::core::{Mat, Point2f, Point3f, Vector};
use opencv::prelude::*;

/// The marker the registration looks for (as `sim::marker` prints it on the simulated tool).
pub const MARKER_ID: i32 = 0;

/// Where PSM1 shows its marker (`PrimitiveKind::ShowMarker`), table frame: the tip at
/// (x, y, z), metres (z above the table), with the jaws along theta, radians. Spread over the
/// camera's view (right of its centre: the marker stands out up the shaft, which leans towards
/// PSM1's side, the left), at two heights and turned both ways. The tool leans only as for a
/// grasp, so its rotations differ little; the heights tell the camera's turn from its shift
/// (at one height the fit was 2.3-2.5 mm and 0.25 degrees off, along the image's x and about
/// its y; at two, 0.7 mm and 0.05 degrees).
pub const TARGETS: [[f64; 4]; 18] = {
    const T: f64 = 70.0 * std::f64::consts::PI / 180.0;
    [
        [0.0, -0.04, 0.05, -T],
        [0.0, -0.04, 0.05, 0.0],
        [0.0, -0.04, 0.05, T],
        [0.0, 0.04, 0.02, -T],
        [0.0, 0.04, 0.02, 0.0],
        [0.0, 0.04, 0.02, T],
        [0.03, -0.04, 0.02, -T],
        [0.03, -0.04, 0.02, 0.0],
        [0.03, -0.04, 0.02, T],
        [0.03, 0.04, 0.05, -T],
        [0.03, 0.04, 0.05, 0.0],
        [0.03, 0.04, 0.05, T],
        [0.06, -0.04, 0.05, -T],
        [0.06, -0.04, 0.05, 0.0],
        [0.06, -0.04, 0.05, T],
        [0.06, 0.04, 0.02, -T],
        [0.06, 0.04, 0.02, 0.0],
        [0.06, 0.04, 0.02, T],
    ]
};

#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    #[error("the image is {got} bytes, not {width}x{height} RGB")]
    ImageSize { width: u32, height: u32, got: usize },
    #[error(
        "marker {MARKER_ID} (DICT_4X4_50) not found in the image ({found} other markers, {rejected} candidates rejected)"
    )]
    MarkerNotFound { found: usize, rejected: usize },
    #[error("solvePnP found no pose for the marker's corners")]
    NoPose,
    #[error("hand-eye calibration needs at least {need} poses with the marker seen, got {got}")]
    TooFewPoses { need: usize, got: usize },
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The camera's intrinsics: a pinhole with no distortion (the simulated camera; a real one is
/// rectified first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub focal_px: f64,
    pub principal: [f64; 2],
    pub width: u32,
    pub height: u32,
}

impl Intrinsics {
    fn camera_matrix(&self) -> Result<Mat, opencv::Error> {
        let f = self.focal_px;
        let [cx, cy] = self.principal;
        Mat::from_slice_2d(&[[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    }
}

/// The marker's four corners in an image, OpenCV's order (top-left, top-right, bottom-right,
/// bottom-left), pixels.
pub type Corners = [[f64; 2]; 4];

/// Finds marker [`MARKER_ID`] of DICT_4X4_50 in an RGB image (rows of `width` pixels).
pub fn detect_marker(rgb: &[u8], intrinsics: &Intrinsics) -> Result<Corners, RegisterError> {
    let (w, h) = (intrinsics.width, intrinsics.height);
    if rgb.len() != (w * h * 3) as usize {
        return Err(RegisterError::ImageSize {
            width: w,
            height: h,
            got: rgb.len(),
        });
    }
    let flat = Mat::from_slice(rgb)?;
    let image = flat.reshape(3, h as i32)?;
    let mut grey = Mat::default();
    opencv::imgproc::cvt_color(&image, &mut grey, opencv::imgproc::COLOR_RGB2GRAY, 0)?;
    let dictionary = opencv::aruco::get_predefined_dictionary(
        opencv::aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50,
    )?;
    let mut parameters = opencv::aruco::DetectorParameters::create()?;
    // Corners refined to a fraction of a pixel: the registration's accuracy is theirs.
    parameters.set_corner_refinement_method(opencv::aruco::CORNER_REFINE_SUBPIX);
    let mut corners: Vector<Vector<Point2f>> = Vector::new();
    let mut ids: Vector<i32> = Vector::new();
    let mut rejected: Vector<Vector<Point2f>> = Vector::new();
    opencv::aruco::detect_markers(
        &grey,
        &dictionary,
        &mut corners,
        &mut ids,
        &parameters,
        &mut rejected,
    )?;
    let found = ids.iter().position(|id| id == MARKER_ID);
    let Some(k) = found else {
        return Err(RegisterError::MarkerNotFound {
            found: ids.len(),
            rejected: rejected.len(),
        });
    };
    let c = corners.get(k)?;
    let mut out = [[0.0; 2]; 4];
    for (i, p) in c.iter().take(4).enumerate() {
        out[i] = [f64::from(p.x), f64::from(p.y)];
    }
    Ok(out)
}

/// A pose found in one image: the marker in the camera's frame, and how far its corners
/// reproject from where they were found (RMS, pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerSighting {
    pub marker_in_camera: Isometry3<f64>,
    pub reprojection_rms_px: f64,
}

/// The marker's corners in its own frame, metres, for a marker `side_m` across its black
/// border, in the detector's order (top-left, top-right, bottom-right, bottom-left): x to the
/// printed marker's right, y up it, z out of it towards whoever reads it (the layout
/// `SOLVEPNP_IPPE_SQUARE` requires).
pub fn marker_corners(side_m: f64) -> [[f64; 3]; 4] {
    let h = side_m / 2.0;
    [[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]]
}

/// The marker's pose from its corners (solvePnP, IPPE for a square), with the reprojection
/// error.
pub fn marker_pose(
    corners: &Corners,
    side_m: f64,
    intrinsics: &Intrinsics,
) -> Result<MarkerSighting, RegisterError> {
    let object: Vector<Point3f> = marker_corners(side_m)
        .iter()
        .map(|p| Point3f::new(p[0] as f32, p[1] as f32, p[2] as f32))
        .collect();
    let image: Vector<Point2f> = corners
        .iter()
        .map(|p| Point2f::new(p[0] as f32, p[1] as f32))
        .collect();
    let k = intrinsics.camera_matrix()?;
    let distortion = Mat::zeros(4, 1, opencv::core::CV_64F)?.to_mat()?;
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    let ok = opencv::calib3d::solve_pnp(
        &object,
        &image,
        &k,
        &distortion,
        &mut rvec,
        &mut tvec,
        false,
        opencv::calib3d::SOLVEPNP_IPPE_SQUARE,
    )?;
    if !ok {
        return Err(RegisterError::NoPose);
    }
    let mut projected: Vector<Point2f> = Vector::new();
    opencv::calib3d::project_points(
        &object,
        &rvec,
        &tvec,
        &k,
        &distortion,
        &mut projected,
        &mut Mat::default(),
        0.0,
    )?;
    let sum: f64 = projected
        .iter()
        .zip(corners.iter())
        .map(|(p, c)| (f64::from(p.x) - c[0]).powi(2) + (f64::from(p.y) - c[1]).powi(2))
        .sum();
    Ok(MarkerSighting {
        marker_in_camera: isometry(&rvec, &tvec)?,
        reprojection_rms_px: (sum / 4.0).sqrt(),
    })
}

/// An isometry from OpenCV's rotation vector and translation (3x1, f64).
fn isometry(rvec: &Mat, tvec: &Mat) -> Result<Isometry3<f64>, opencv::Error> {
    let r = [0, 1, 2].map(|i| *rvec.at::<f64>(i).unwrap_or(&0.0));
    let t = [0, 1, 2].map(|i| *tvec.at::<f64>(i).unwrap_or(&0.0));
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2]));
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        rotation,
    ))
}

fn rotation_mat(r: &UnitQuaternion<f64>) -> Result<Mat, opencv::Error> {
    let m = r.to_rotation_matrix();
    let m = m.matrix();
    Mat::from_slice_2d(&[
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ])
}

fn translation_mat(t: &Translation3<f64>) -> Result<Mat, opencv::Error> {
    Mat::from_slice_2d(&[[t.x], [t.y], [t.z]])
}

/// Fewest poses the hand-eye solver is given (it needs two motions about axes that are not
/// parallel; more poses average the corners' noise).
pub const MIN_POSES: usize = 3;

/// Where the camera stands in the PSM base's frame, from the tool's pose in the base's frame
/// (forward kinematics) and the marker's in the camera's, one pair per pose: OpenCV's
/// closed-form solve (Park and Martin's; Tsai and Lenz's, OpenCV's default, went 23 cm and 72
/// degrees wrong on the simulated camera's fifteen poses, where a small marker seen face-on
/// gives PnP rotations a few degrees off).
pub fn camera_in_base(
    gripper_in_base: &[Isometry3<f64>],
    marker_in_camera: &[Isometry3<f64>],
) -> Result<Isometry3<f64>, RegisterError> {
    let n = gripper_in_base.len().min(marker_in_camera.len());
    if n < MIN_POSES {
        return Err(RegisterError::TooFewPoses {
            need: MIN_POSES,
            got: n,
        });
    }
    let (mut r_base2gripper, mut t_base2gripper) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let (mut r_target2cam, mut t_target2cam) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    for (g, m) in gripper_in_base.iter().zip(marker_in_camera).take(n) {
        // Eye-to-hand: the base in the gripper's frame stands for OpenCV's gripper2base.
        let inverse = g.inverse();
        r_base2gripper.push(rotation_mat(&inverse.rotation)?);
        t_base2gripper.push(translation_mat(&inverse.translation)?);
        r_target2cam.push(rotation_mat(&m.rotation)?);
        t_target2cam.push(translation_mat(&m.translation)?);
    }
    let (mut r, mut t) = (Mat::default(), Mat::default());
    opencv::calib3d::calibrate_hand_eye(
        &r_base2gripper,
        &t_base2gripper,
        &r_target2cam,
        &t_target2cam,
        &mut r,
        &mut t,
        opencv::calib3d::HandEyeCalibrationMethod::CALIB_HAND_EYE_PARK,
    )?;
    let at = |m: &Mat, i: i32, j: i32| *m.at_2d::<f64>(i, j).unwrap_or(&f64::NAN);
    let rotation = Matrix3::from_fn(|i, j| at(&r, i as i32, j as i32));
    let rotation =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation));
    Ok(Isometry3::from_parts(
        Translation3::new(at(&t, 0, 0), at(&t, 1, 0), at(&t, 2, 0)),
        rotation,
    ))
}

/// One pose of the registration: the tool's pose in the PSM base's frame (forward kinematics of
/// the measured joints) and the marker's corners found in the image taken there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub gripper_in_base: Isometry3<f64>,
    pub corners: Corners,
}

/// What the registration found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registration {
    /// The camera's frame (x along image u, y along v, z its optical axis) in the base's.
    pub camera_in_base: Isometry3<f64>,
    /// Where the marker sits on the tool (found, not measured: it need not be known).
    pub marker_in_gripper: Isometry3<f64>,
    /// How far the marker's corners, seen through the fit, fall from where they were found:
    /// RMS over every corner of every pose, pixels.
    pub rms_px: f64,
    pub poses: usize,
}

/// Pixel of `corner` (marker frame) at one pose, through camera `x` and marker placement `t`.
fn project(
    intrinsics: &Intrinsics,
    x: &Isometry3<f64>,
    gripper: &Isometry3<f64>,
    t: &Isometry3<f64>,
    corner: &[f64; 3],
) -> [f64; 2] {
    let p = x.inverse() * gripper * t * nalgebra::Point3::new(corner[0], corner[1], corner[2]);
    [
        intrinsics.principal[0] + intrinsics.focal_px * p.x / p.z,
        intrinsics.principal[1] + intrinsics.focal_px * p.y / p.z,
    ]
}

/// Every corner's reprojection residual (pixels, u then v, pose after pose).
fn residuals(
    observations: &[Observation],
    side_m: f64,
    intrinsics: &Intrinsics,
    x: &Isometry3<f64>,
    t: &Isometry3<f64>,
) -> nalgebra::DVector<f64> {
    let corners = marker_corners(side_m);
    let mut r = nalgebra::DVector::zeros(observations.len() * 8);
    for (i, o) in observations.iter().enumerate() {
        for (j, c) in corners.iter().enumerate() {
            let p = project(intrinsics, x, &o.gripper_in_base, t, c);
            r[i * 8 + 2 * j] = p[0] - o.corners[j][0];
            r[i * 8 + 2 * j + 1] = p[1] - o.corners[j][1];
        }
    }
    r
}

/// `pose` moved by a small step: a rotation vector and a translation, in its own frame.
fn perturbed(pose: &Isometry3<f64>, step: &[f64]) -> Isometry3<f64> {
    pose * Isometry3::from_parts(
        Translation3::new(step[3], step[4], step[5]),
        UnitQuaternion::from_scaled_axis(Vector3::new(step[0], step[1], step[2])),
    )
}

/// Both unknowns refined together to the least squared reprojection error of every corner
/// (Levenberg-Marquardt, numerical derivatives): the hand-eye solve's answer is its start. The
/// closed-form solve weighs each pose's PnP rotation, which a small marker seen face-on leaves
/// uncertain by degrees; the corners' pixels are what was measured.
fn refine(
    observations: &[Observation],
    side_m: f64,
    intrinsics: &Intrinsics,
    mut x: Isometry3<f64>,
    mut t: Isometry3<f64>,
) -> (Isometry3<f64>, Isometry3<f64>) {
    let cost = |x: &Isometry3<f64>, t: &Isometry3<f64>| {
        residuals(observations, side_m, intrinsics, x, t).norm_squared()
    };
    let mut lambda = 1e-3;
    let mut now = cost(&x, &t);
    for _ in 0..100 {
        let r = residuals(observations, side_m, intrinsics, &x, &t);
        let mut jacobian = nalgebra::DMatrix::zeros(r.len(), 12);
        let eps = 1e-7;
        for k in 0..12 {
            let mut step = [0.0; 6];
            step[k % 6] = eps;
            let (xk, tk) = if k < 6 {
                (perturbed(&x, &step), t)
            } else {
                (x, perturbed(&t, &step))
            };
            let rk = residuals(observations, side_m, intrinsics, &xk, &tk);
            jacobian.set_column(k, &((rk - &r) / eps));
        }
        let jt = jacobian.transpose();
        let gradient = &jt * &r;
        let normal = &jt * &jacobian;
        let mut improved = false;
        for _ in 0..10 {
            let damped = &normal + nalgebra::DMatrix::from_diagonal(&normal.diagonal()) * lambda;
            let Some(delta) = damped.lu().solve(&(-&gradient)) else {
                lambda *= 10.0;
                continue;
            };
            let (xn, tn) = (
                perturbed(&x, &delta.as_slice()[..6]),
                perturbed(&t, &delta.as_slice()[6..]),
            );
            let next = cost(&xn, &tn);
            if next < now {
                (x, t, now) = (xn, tn, next);
                lambda = (lambda / 10.0).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved || now < 1e-18 {
            break;
        }
    }
    (x, t)
}

/// The registration from its poses: the marker's pose in each image, the hand-eye solve (Park
/// and Martin's), then both unknowns refined on the corners' reprojection. `side_m`: the
/// marker's side across its black border.
pub fn register(
    observations: &[Observation],
    side_m: f64,
    intrinsics: &Intrinsics,
) -> Result<Registration, RegisterError> {
    let mut sightings = vec![];
    for o in observations {
        sightings.push(marker_pose(&o.corners, side_m, intrinsics)?.marker_in_camera);
    }
    let grippers: Vec<_> = observations.iter().map(|o| o.gripper_in_base).collect();
    let x = camera_in_base(&grippers, &sightings)?;
    // The marker on the tool as the first pose sees it through that camera.
    let t = grippers[0].inverse() * x * sightings[0];
    let (x, t) = refine(observations, side_m, intrinsics, x, t);
    let r = residuals(observations, side_m, intrinsics, &x, &t);
    Ok(Registration {
        camera_in_base: x,
        marker_in_gripper: t,
        rms_px: (r.norm_squared() / (r.len() / 2) as f64).sqrt(),
        poses: observations.len(),
    })
}

/// How far a registration lies from the simulated camera it registered (the pairs' camera,
/// moved by `camera.sim_offset_m` and `camera.sim_tilt_deg`, as camera_proc renders it):
/// millimetres between the centres, degrees between the rotations.
#[cfg(feature = "sim")]
pub fn off_the_simulated_camera(
    config: &stack_config::StackConfig,
    registration: &stack_config::Registration,
) -> Result<(f64, f64), calibration::sim_camera::SimCameraError> {
    let mut camera = calibration::sim_camera::camera_from_calibration(&config.calibration)?;
    camera.pose = sim::camera::CameraPose {
        offset_m: config.camera.sim_offset_m,
        tilt_rad: config.camera.sim_tilt_deg.map(f64::to_radians),
    };
    let r = camera.rotation_in_table();
    let truth = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_fn(|i, j| r[i][j]),
    ));
    let found = UnitQuaternion::from_scaled_axis(Vector3::from(registration.camera.rotation));
    let moved = Vector3::from(registration.camera.centre) - Vector3::from(camera.centre());
    Ok((moved.norm() * 1e3, found.angle_to(&truth).to_degrees()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn iso(t: [f64; 3], axis_angle: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_scaled_axis(Vector3::new(
                axis_angle[0],
                axis_angle[1],
                axis_angle[2],
            )),
        )
    }

    /// Exact poses: a camera fixed in the base, a marker fixed on the gripper; the solve gives
    /// the camera back.
    #[test]
    fn the_hand_eye_solve_finds_a_fixed_camera_from_exact_poses() {
        let camera = iso([0.01, -0.02, 0.6], [3.1, 0.05, 0.02]);
        let marker_on_gripper = iso([-0.022, 0.0, -0.035], [0.0, 0.0, 1.57]);
        let grippers: Vec<_> = [
            ([0.0, 0.03, 0.03], [3.1, 0.0, 0.0]),
            ([0.05, 0.03, 0.04], [2.9, 0.3, 0.4]),
            ([0.03, -0.03, 0.05], [3.0, -0.3, 0.2]),
            ([0.0, -0.02, 0.03], [2.8, 0.1, -0.5]),
        ]
        .iter()
        .map(|(t, r)| iso(*t, *r))
        .collect();
        let sightings: Vec<_> = grippers
            .iter()
            .map(|g| camera.inverse() * g * marker_on_gripper)
            .collect();
        let found = camera_in_base(&grippers, &sightings).unwrap();
        let moved = (found.translation.vector - camera.translation.vector).norm();
        let turned = found.rotation.angle_to(&camera.rotation);
        assert!(moved < 1e-6 && turned < 1e-6, "{found} against {camera}");
    }
}
