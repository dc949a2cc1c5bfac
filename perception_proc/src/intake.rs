//! Frame intake: validation of every frame (layout, age), sequence tracking (gaps, camera
//! restarts) and capture-to-receive latency.

use bus::messages::{Frame, FrameError};

use crate::latency::LatencyWindow;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntakeStats {
    pub accepted: u64,
    pub rejected: u64,
    /// Frames that never arrived (sequence numbers skipped).
    pub missed: u64,
    /// Times the sequence started over: a new camera process.
    pub camera_restarts: u64,
    /// Deadline misses of the frame stream.
    pub silent_periods: u64,
    pub publisher_deaths: u64,
}

#[derive(Debug)]
pub struct FrameIntake {
    max_age_ns: u64,
    last_seq: Option<u64>,
    pub stats: IntakeStats,
    pub latency: LatencyWindow,
}

impl FrameIntake {
    pub fn new(max_age_ns: u64) -> Self {
        Self {
            max_age_ns,
            last_seq: None,
            stats: IntakeStats::default(),
            latency: LatencyWindow::new(1024),
        }
    }

    /// Checks one frame received at `now_ns`; a refused frame is counted and not used.
    pub fn accept(&mut self, frame: &Frame, now_ns: u64) -> Result<(), FrameError> {
        if let Err(e) = frame.validate(now_ns, self.max_age_ns) {
            self.stats.rejected += 1;
            return Err(e);
        }
        match self.last_seq {
            Some(last) if frame.seq > last => self.stats.missed += frame.seq - last - 1,
            Some(_) => self.stats.camera_restarts += 1,
            None => {}
        }
        self.last_seq = Some(frame.seq);
        self.stats.accepted += 1;
        self.latency
            .record(now_ns.saturating_sub(frame.capture_time_ns));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::messages::FrameOrigin;

    fn frame(seq: u64, capture: u64) -> Box<Frame> {
        let mut f = Frame::boxed_blank();
        f.set_header(seq, capture, FrameOrigin::Pattern);
        f
    }

    #[test]
    fn counts_gaps_restarts_and_refusals() {
        let mut intake = FrameIntake::new(1_000_000);
        let now = 10_000_000;
        intake.accept(&frame(0, now - 100), now).unwrap();
        intake.accept(&frame(1, now - 100), now).unwrap();
        intake.accept(&frame(4, now - 100), now).unwrap();
        assert_eq!(intake.stats.missed, 2);
        intake.accept(&frame(0, now - 100), now).unwrap();
        assert_eq!(intake.stats.camera_restarts, 1);
        let mut bad = frame(1, now - 100);
        bad.height = 10;
        assert!(intake.accept(&bad, now).is_err());
        assert!(matches!(
            intake.accept(&frame(2, now - 5_000_000), now),
            Err(FrameError::Stale { .. })
        ));
        assert_eq!(intake.stats.rejected, 2);
        assert_eq!(intake.stats.accepted, 4);
        assert_eq!(intake.latency.quantile(0.5), Some(100));
    }
}
