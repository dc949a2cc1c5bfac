//! A real camera through OpenCV's VideoCapture: BGR frames converted to RGB in the sample,
//! frames of the wrong size refused with an error.

use bus::messages::{FRAME_BYTES, FRAME_HEIGHT, FRAME_WIDTH, FrameOrigin};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use platform::clock::monotonic_ns;

use crate::bgr::bgr_to_rgb;
use crate::source::{FrameSource, SourceError};

pub struct OpenCvSource {
    capture: VideoCapture,
    device_index: u32,
    /// Decoded frame, reused: the driver's buffer is converted from it into the sample.
    image: Mat,
}

impl OpenCvSource {
    /// Opens camera `device_index` and asks it for 640x480; an error when it does not open.
    pub fn open(device_index: u32) -> Result<Self, String> {
        let fail = |e: opencv::Error| format!("camera {device_index}: {e}");
        let mut capture = VideoCapture::new(device_index as i32, videoio::CAP_ANY).map_err(fail)?;
        if !capture.is_opened().map_err(fail)? {
            return Err(format!(
                "camera {device_index} (camera.device_index) did not open"
            ));
        }
        // A request only: a camera that ignores it is caught frame by frame in fill.
        let _ = capture.set(videoio::CAP_PROP_FRAME_WIDTH, FRAME_WIDTH as f64);
        let _ = capture.set(videoio::CAP_PROP_FRAME_HEIGHT, FRAME_HEIGHT as f64);
        Ok(Self {
            capture,
            device_index,
            image: Mat::default(),
        })
    }
}

impl FrameSource for OpenCvSource {
    fn origin(&self) -> FrameOrigin {
        FrameOrigin::Camera
    }

    fn fill(&mut self, pixels: &mut [u8; FRAME_BYTES]) -> Result<u64, SourceError> {
        let cam = self.device_index;
        let got = self
            .capture
            .read(&mut self.image)
            .map_err(|e| SourceError::Skipped(format!("camera {cam}: {e}")))?;
        // Stamped when the driver handed the frame over, before the conversion.
        let capture = monotonic_ns();
        if !got {
            return Err(SourceError::Skipped(format!("camera {cam} gave no frame")));
        }
        bgr_to_rgb(&self.image, pixels)
            .map_err(|why| SourceError::Skipped(format!("camera {cam} frame refused: {why}")))?;
        Ok(capture)
    }
}
