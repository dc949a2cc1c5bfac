//! What the recorder saw of each stream: received, dropped (gaps in the publisher's sequence
//! numbers: samples the bus overwrote before the recorder read them), thinned (left out on
//! purpose, by rate), written.

use serde_json::{Value, json};

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamCount {
    pub received: u64,
    /// Samples the publisher sent that never reached the recorder.
    pub dropped: u64,
    /// Received and left out by the recording rate.
    pub thinned: u64,
    pub written: u64,
    /// A sequence number at or below the last one: the publisher restarted (its numbers begin
    /// again), which is not a loss.
    pub publisher_restarts: u64,
    pub first_seq: Option<u64>,
    pub last_seq: Option<u64>,
}

impl StreamCount {
    /// Counts a received sample with the publisher's sequence number `seq`.
    pub fn received_seq(&mut self, seq: u64) {
        self.received += 1;
        match self.last_seq {
            Some(last) if seq > last => self.dropped += seq - last - 1,
            Some(_) => self.publisher_restarts += 1,
            None => self.first_seq = Some(seq),
        }
        self.last_seq = Some(seq);
    }

    /// Counts a received sample of a stream without sequence numbers.
    pub fn received_unnumbered(&mut self) {
        self.received += 1;
    }

    pub fn to_json(&self) -> Value {
        json!({
            "received": self.received,
            "dropped": self.dropped,
            "thinned": self.thinned,
            "written": self.written,
            "publisher_restarts": self.publisher_restarts,
            "first_seq": self.first_seq,
            "last_seq": self.last_seq,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_drops_and_a_restart_is_not() {
        let mut c = StreamCount::default();
        for seq in [1, 2, 5, 6, 1, 2] {
            c.received_seq(seq);
        }
        assert_eq!(c.received, 6);
        assert_eq!(c.dropped, 2, "3 and 4 never came");
        assert_eq!(c.publisher_restarts, 1);
        assert_eq!((c.first_seq, c.last_seq), (Some(1), Some(2)));
    }
}
