//! The last few camera frames, copied out of shared memory: perception answers about a frame
//! after it was captured, and the recorder writes the very frame it answered about.

use bus::messages::{FRAME_BYTES, Frame};

pub struct HeldFrame {
    pub seq: u64,
    pub capture_time_ns: u64,
    pub pixels: Box<[u8]>,
}

/// A ring of `capacity` frames, the buffers reused (allocated once, as frames first come).
pub struct FrameHold {
    frames: Vec<HeldFrame>,
    next: usize,
    capacity: usize,
}

impl FrameHold {
    pub fn new(capacity: usize) -> Self {
        Self {
            frames: Vec::with_capacity(capacity.max(1)),
            next: 0,
            capacity: capacity.max(1),
        }
    }

    /// Copies `frame` in, over the oldest once full. Only valid 640x480 RGB8 frames are
    /// held (the caller has checked the layout).
    pub fn keep(&mut self, frame: &Frame) {
        if self.frames.len() < self.capacity {
            self.frames.push(HeldFrame {
                seq: frame.seq,
                capture_time_ns: frame.capture_time_ns,
                pixels: frame.pixels.to_vec().into_boxed_slice(),
            });
            return;
        }
        let slot = &mut self.frames[self.next];
        slot.seq = frame.seq;
        slot.capture_time_ns = frame.capture_time_ns;
        slot.pixels.copy_from_slice(&frame.pixels[..FRAME_BYTES]);
        self.next = (self.next + 1) % self.capacity;
    }

    /// The held frame with this sequence number (and capture time: a restarted camera numbers
    /// its frames again).
    pub fn find(&self, seq: u64, capture_time_ns: u64) -> Option<&HeldFrame> {
        self.frames
            .iter()
            .find(|f| f.seq == seq && f.capture_time_ns == capture_time_ns)
    }

    /// The capture time of the held frame `seq` (the newest such, after a camera restart).
    pub fn capture_time_of(&self, seq: u64) -> Option<u64> {
        self.frames
            .iter()
            .filter(|f| f.seq == seq)
            .map(|f| f.capture_time_ns)
            .max()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::messages::FrameOrigin;

    fn frame(seq: u64) -> Box<Frame> {
        let mut f = Frame::boxed_blank();
        f.set_header(seq, seq * 10, FrameOrigin::Simulated);
        f.pixels[0] = seq as u8;
        f
    }

    #[test]
    fn the_last_frames_are_held_and_older_ones_forgotten() {
        let mut hold = FrameHold::new(3);
        for seq in 1..=5 {
            hold.keep(&frame(seq));
        }
        assert!(hold.find(2, 20).is_none(), "overwritten");
        let f = hold.find(4, 40).expect("held");
        assert_eq!(f.pixels[0], 4);
        assert!(hold.find(4, 41).is_none(), "another camera run's frame 4");
        assert_eq!(hold.capture_time_of(5), Some(50));
    }
}
