//! The frame source trait: a source fills 640x480 RGB8 pixels in place.

use bus::messages::{FRAME_BYTES, FrameOrigin};

/// Why a source could not produce a frame; the camera loop logs it, skips the frame and goes on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SourceError {
    #[error("frame skipped: {0}")]
    Skipped(String),
    /// No input yet (the sim source before the first cable state): nothing is published and the
    /// loop says so once per wait, not every period.
    #[error("waiting: {0}")]
    Waiting(String),
    #[error("source ended")]
    Ended,
    /// The next frame is not due yet (a replay at recorded times): nothing is published this
    /// period, and nothing is said.
    #[error("not due yet")]
    NotYet,
}

pub trait FrameSource {
    fn origin(&self) -> FrameOrigin;

    /// Writes one frame's pixels (interleaved RGB, rows top to bottom) into `pixels`, which is
    /// the shared-memory sample itself. Returns the capture time (CLOCK_MONOTONIC ns).
    fn fill(&mut self, pixels: &mut [u8; FRAME_BYTES]) -> Result<u64, SourceError>;
}
