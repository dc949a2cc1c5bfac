//! The simulated camera a calibration describes (feature `sim`, simulation only): the camera
//! model the sim backend, dataset generation and the evaluation render through, so pixels and
//! table points relate exactly as the rest of the stack believes. Behind a feature so that the
//! robot's calibration never links the simulator; `sim` itself stays dependency-free.

use sim::CameraModel;

use crate::{Calibration, CalibrationError};

/// Height of the simulated camera above the table. The calibration fixes only the scale at the
/// table; this sets how much taller things (lifted strands, the tools) grow in the image.
pub const SIM_CAMERA_HEIGHT_M: f64 = 0.6;

/// Why a calibration describes no usable simulated camera.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimCameraError {
    #[error("the calibration maps the table origin to infinity")]
    OriginAtInfinity,
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The camera model's own check refused it (the simulator words its reasons as text).
    #[error("{0}")]
    Camera(String),
}

/// The simulated camera that reproduces `calibration` at the table plane: the table origin at
/// its pixel, the table scale at that pixel.
pub fn camera_from_calibration(calibration: &Calibration) -> Result<CameraModel, SimCameraError> {
    let origin = calibration
        .table_to_pixel(0.0, 0.0)
        .ok_or(SimCameraError::OriginAtInfinity)?;
    let mpp = calibration.metres_per_pixel_at(origin[0], origin[1])?;
    let camera = CameraModel::top_down(1.0 / mpp, origin, SIM_CAMERA_HEIGHT_M);
    camera.check().map_err(SimCameraError::Camera)?;
    Ok(camera)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default configuration's calibration: 0.24 x 0.18 m seen by 640x480 pixels.
    fn stack_default() -> Calibration {
        Calibration::fit(
            &[
                [0.0, 0.0],
                [640.0, 0.0],
                [640.0, 480.0],
                [0.0, 480.0],
                [320.0, 240.0],
                [160.0, 360.0],
            ],
            &[
                [-0.12, 0.09],
                [0.12, 0.09],
                [0.12, -0.09],
                [-0.12, -0.09],
                [0.0, 0.0],
                [-0.06, -0.045],
            ],
            0.0,
        )
        .unwrap()
    }

    #[test]
    fn camera_reproduces_the_calibration_at_the_table() {
        let calibration = stack_default();
        let cam = camera_from_calibration(&calibration).unwrap();
        for p in [[0.0, 0.0], [0.1, 0.05], [-0.11, -0.08]] {
            let want = calibration.table_to_pixel(p[0], p[1]).unwrap();
            let got = cam.project([p[0], p[1], 0.0]);
            assert!(
                (want[0] - got[0]).abs() < 0.05 && (want[1] - got[1]).abs() < 0.05,
                "{p:?}: {want:?} vs {got:?}"
            );
        }
    }
}
