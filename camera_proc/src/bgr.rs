//! OpenCV's 8-bit BGR images into the stack's RGB frames, with the size checked first.

use bus::messages::{FRAME_BYTES, FRAME_HEIGHT, FRAME_WIDTH};
use opencv::core::{CV_8UC3, Mat};
use opencv::prelude::*;

/// Copies a 640x480 BGR8 image into `pixels` as RGB; an error names what is wrong with it.
pub fn bgr_to_rgb(image: &Mat, pixels: &mut [u8; FRAME_BYTES]) -> Result<(), String> {
    if image.empty() {
        return Err("no image data".into());
    }
    if image.cols() != FRAME_WIDTH as i32 || image.rows() != FRAME_HEIGHT as i32 {
        return Err(format!(
            "size {}x{}, expected {FRAME_WIDTH}x{FRAME_HEIGHT}",
            image.cols(),
            image.rows()
        ));
    }
    if image.typ() != CV_8UC3 {
        return Err(format!(
            "pixel type code {}, expected 8-bit 3-channel (CV_8UC3)",
            image.typ()
        ));
    }
    // A cropped view is not one block of memory; a decoded or captured image always is.
    let bytes = image
        .data_bytes()
        .map_err(|e| format!("image data not readable: {e}"))?;
    if bytes.len() != FRAME_BYTES {
        return Err(format!(
            "{} bytes of pixels, expected {FRAME_BYTES}",
            bytes.len()
        ));
    }
    for (out, bgr) in pixels.chunks_exact_mut(3).zip(bytes.chunks_exact(3)) {
        out[0] = bgr[2];
        out[1] = bgr[1];
        out[2] = bgr[0];
    }
    Ok(())
}
