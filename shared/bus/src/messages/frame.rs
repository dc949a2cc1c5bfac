//! Camera frames: 640x480 RGB8, held in place in the shared-memory sample.

use iceoryx2::prelude::*;

use super::wire_enum;

pub const FRAME_WIDTH: u32 = 640;
pub const FRAME_HEIGHT: u32 = 480;
pub const FRAME_CHANNELS: u32 = 3;
/// Bytes of pixel data in one frame: 921,600.
pub const FRAME_BYTES: usize = (FRAME_WIDTH * FRAME_HEIGHT * FRAME_CHANNELS) as usize;

wire_enum! {
    /// Layout of the pixel bytes.
    PixelFormat, "pixel format" {
        /// Interleaved R, G, B, one byte each, rows top to bottom.
        Rgb8 = 1,
    }
}

wire_enum! {
    /// Where a frame came from, so consumers (and logs) can tell simulation from a real camera.
    FrameOrigin, "frame origin" {
        Simulated = 1,
        Replay = 2,
        Camera = 3,
        /// A generated test pattern (diagnostics and IPC checks).
        Pattern = 4,
    }
}

/// One camera frame. 921,6xx bytes: never build it on the stack; write it in place into a loaned
/// sample (see [`crate::ipc::Publisher::publish_in_place`]) and read it where it lies.
#[derive(ZeroCopySend)]
#[repr(C)]
pub struct Frame {
    /// Increments by one per frame published by one camera process run.
    pub seq: u64,
    /// CLOCK_MONOTONIC ns at exposure (or at render, in simulation).
    pub capture_time_ns: u64,
    pub width: u32,
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
    /// A [`PixelFormat`] code.
    pub format: u32,
    /// A [`FrameOrigin`] code.
    pub origin: u32,
    /// Bytes of `pixels` in use: `stride * height`.
    pub data_len: u32,
    pub pixels: [u8; FRAME_BYTES],
}

/// The header only: printing 921,600 pixel bytes helps nobody.
impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame")
            .field("seq", &self.seq)
            .field("capture_time_ns", &self.capture_time_ns)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("stride", &self.stride)
            .field("format", &self.format)
            .field("origin", &self.origin)
            .field("data_len", &self.data_len)
            .finish_non_exhaustive()
    }
}

/// Why a frame cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("frame {seq}: size {width}x{height} (stride {stride}), expected {FRAME_WIDTH}x{FRAME_HEIGHT} (stride {})", FRAME_WIDTH * FRAME_CHANNELS)]
    WrongSize {
        seq: u64,
        width: u32,
        height: u32,
        stride: u32,
    },
    #[error("frame {seq}: pixel format code {code}, expected RGB8")]
    WrongFormat { seq: u64, code: u32 },
    #[error("frame {seq}: data length {data_len}, expected {FRAME_BYTES}")]
    WrongLength { seq: u64, data_len: u32 },
    #[error("frame {seq}: captured {age_ms:.1} ms ago, older than the {max_age_ms:.1} ms allowed")]
    Stale {
        seq: u64,
        age_ms: f64,
        max_age_ms: f64,
    },
}

impl Frame {
    /// A frame of zero bytes on the heap: 900 KiB is too large for a stack, and every field
    /// is an integer or a byte, so all-zero is a valid (if header-less) frame.
    pub fn boxed_blank() -> Box<Frame> {
        // SAFETY: Frame is plain old data (integers and bytes); all-zero is a valid value.
        unsafe { Box::new_zeroed().assume_init() }
    }

    /// Writes the header fields of a 640x480 RGB8 frame; the pixels are written separately,
    /// in place, by the producer.
    pub fn set_header(&mut self, seq: u64, capture_time_ns: u64, origin: FrameOrigin) {
        self.seq = seq;
        self.capture_time_ns = capture_time_ns;
        self.width = FRAME_WIDTH;
        self.height = FRAME_HEIGHT;
        self.stride = FRAME_WIDTH * FRAME_CHANNELS;
        self.format = PixelFormat::Rgb8.code();
        self.origin = origin.code();
        self.data_len = FRAME_BYTES as u32;
    }

    /// Checks that the header describes what this stack can read: 640x480 RGB8, full length.
    pub fn validate_layout(&self) -> Result<(), FrameError> {
        if self.width != FRAME_WIDTH
            || self.height != FRAME_HEIGHT
            || self.stride != FRAME_WIDTH * FRAME_CHANNELS
        {
            return Err(FrameError::WrongSize {
                seq: self.seq,
                width: self.width,
                height: self.height,
                stride: self.stride,
            });
        }
        if PixelFormat::try_from(self.format).is_err() {
            return Err(FrameError::WrongFormat {
                seq: self.seq,
                code: self.format,
            });
        }
        if self.data_len as usize != FRAME_BYTES {
            return Err(FrameError::WrongLength {
                seq: self.seq,
                data_len: self.data_len,
            });
        }
        Ok(())
    }

    /// Layout check plus age: a frame older than `max_age_ns` at `now_ns` is stale.
    pub fn validate(&self, now_ns: u64, max_age_ns: u64) -> Result<(), FrameError> {
        self.validate_layout()?;
        let age = now_ns.saturating_sub(self.capture_time_ns);
        if age > max_age_ns {
            return Err(FrameError::Stale {
                seq: self.seq,
                age_ms: age as f64 / 1e6,
                max_age_ms: max_age_ns as f64 / 1e6,
            });
        }
        Ok(())
    }

    /// The RGB triple at pixel (x, y), or None outside the image.
    pub fn rgb(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= FRAME_WIDTH || y >= FRAME_HEIGHT {
            return None;
        }
        let i = (y * FRAME_WIDTH * FRAME_CHANNELS + x * FRAME_CHANNELS) as usize;
        Some([self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed_frame() -> Box<Frame> {
        Frame::boxed_blank()
    }

    #[test]
    fn header_written_by_set_header_validates() {
        let mut f = boxed_frame();
        f.set_header(7, 1_000, FrameOrigin::Pattern);
        assert_eq!(f.validate(1_000 + 5, 10), Ok(()));
    }

    #[test]
    fn wrong_size_format_length_and_age_are_named() {
        let mut f = boxed_frame();
        f.set_header(3, 0, FrameOrigin::Camera);
        f.width = 1920;
        assert!(matches!(
            f.validate_layout(),
            Err(FrameError::WrongSize { width: 1920, .. })
        ));
        f.set_header(3, 0, FrameOrigin::Camera);
        f.format = 42;
        let e = f.validate_layout().unwrap_err();
        assert!(e.to_string().contains("pixel format code 42"), "{e}");
        f.set_header(3, 0, FrameOrigin::Camera);
        f.data_len = 10;
        assert!(matches!(
            f.validate_layout(),
            Err(FrameError::WrongLength { .. })
        ));
        f.set_header(3, 0, FrameOrigin::Camera);
        let e = f.validate(2_000_000_000, 1_000_000_000).unwrap_err();
        assert!(matches!(e, FrameError::Stale { seq: 3, .. }), "{e}");
    }

    #[test]
    fn rgb_reads_interleaved_pixels_and_refuses_outside() {
        let mut f = boxed_frame();
        let i = ((10 * FRAME_WIDTH + 4) * 3) as usize;
        f.pixels[i..i + 3].copy_from_slice(&[1, 2, 3]);
        assert_eq!(f.rgb(4, 10), Some([1, 2, 3]));
        assert_eq!(f.rgb(640, 0), None);
    }
}
