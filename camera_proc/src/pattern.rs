//! A moving test pattern: colour bars with a bright band that moves one step per frame and the
//! frame counter encoded in the first pixels, so a receiver can check it got the frame it was
//! sent (not a stale or torn one).

use bus::messages::{FRAME_BYTES, FRAME_CHANNELS, FRAME_HEIGHT, FRAME_WIDTH, FrameOrigin};
use platform::clock::monotonic_ns;

use crate::source::{FrameSource, SourceError};

const BARS: [[u8; 3]; 8] = [
    [235, 235, 235],
    [235, 235, 16],
    [16, 235, 235],
    [16, 235, 16],
    [235, 16, 235],
    [235, 16, 16],
    [16, 16, 235],
    [16, 16, 16],
];

#[derive(Debug, Default)]
pub struct PatternSource {
    counter: u64,
}

impl PatternSource {
    pub fn new() -> Self {
        Self::default()
    }

    /// The counter a pattern frame carries in its first 8 pixels' red bytes.
    pub fn counter_of(pixels: &[u8]) -> u64 {
        let mut bytes = [0u8; 8];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = pixels[i * FRAME_CHANNELS as usize];
        }
        u64::from_le_bytes(bytes)
    }
}

impl FrameSource for PatternSource {
    fn origin(&self) -> FrameOrigin {
        FrameOrigin::Pattern
    }

    fn fill(&mut self, pixels: &mut [u8; FRAME_BYTES]) -> Result<u64, SourceError> {
        let capture = monotonic_ns();
        let row_bytes = (FRAME_WIDTH * FRAME_CHANNELS) as usize;
        let band = (self.counter % FRAME_HEIGHT as u64) as usize;
        // One bar row, then copied down: the whole frame is written every time.
        let (first, rest) = pixels.split_at_mut(row_bytes);
        for (x, px) in first.chunks_exact_mut(3).enumerate() {
            px.copy_from_slice(&BARS[x * BARS.len() / FRAME_WIDTH as usize]);
        }
        for row in rest.chunks_exact_mut(row_bytes) {
            row.copy_from_slice(first);
        }
        for y in band..(band + 8).min(FRAME_HEIGHT as usize) {
            pixels[y * row_bytes..(y + 1) * row_bytes].fill(255);
        }
        for (i, b) in self.counter.to_le_bytes().iter().enumerate() {
            pixels[i * FRAME_CHANNELS as usize] = *b;
        }
        self.counter += 1;
        Ok(capture)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_carries_its_counter_and_moves() {
        let mut src = PatternSource::new();
        let mut a = vec![0u8; FRAME_BYTES];
        let mut b = vec![0u8; FRAME_BYTES];
        let a_arr: &mut [u8; FRAME_BYTES] = (&mut a[..]).try_into().unwrap();
        src.fill(a_arr).unwrap();
        let b_arr: &mut [u8; FRAME_BYTES] = (&mut b[..]).try_into().unwrap();
        src.fill(b_arr).unwrap();
        assert_eq!(PatternSource::counter_of(&a), 0);
        assert_eq!(PatternSource::counter_of(&b), 1);
        // The 8-row band covers rows 0..8 in frame 0 and rows 1..9 in frame 1.
        assert!(a[row(8)..row(9)].iter().any(|&v| v != 255));
        assert!(
            b[row(8)..row(9)].iter().all(|&v| v == 255),
            "band must move"
        );
    }

    fn row(y: usize) -> usize {
        y * (FRAME_WIDTH * FRAME_CHANNELS) as usize
    }
}
