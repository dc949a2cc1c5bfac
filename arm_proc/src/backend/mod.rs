//! Where joint setpoints go and measurements come from, behind one trait. Both calls return at
//! once: the loop never waits on a backend.

pub mod sim;
pub mod socket;

use crate::trajectory::DualPose;

/// The newest measurement of both arms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    pub pose: DualPose,
    /// CLOCK_MONOTONIC ns at which each arm's joints were last received; 0 = never.
    pub received_ns: [u64; 2],
    /// Measurements of each arm refused in a row as implausible (0 after one is taken).
    pub implausible_streak: [u32; 2],
}

impl Measurement {
    /// When the older of the two arms' measurements arrived (0 if one never did).
    pub fn oldest_ns(&self) -> u64 {
        self.received_ns[0].min(self.received_ns[1])
    }
}

/// Counters of what a backend refused or lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BackendHealth {
    pub datagrams_received: u64,
    /// Datagrams from a sender other than the pinned streamer.
    pub from_unknown: u64,
    /// Measurements refused as no robot could produce them.
    pub implausible: u64,
    pub malformed: u64,
    pub oversized: u64,
    pub unexpected: u64,
    pub commands_sent: u64,
    pub send_errors: u64,
}

pub trait ArmBackend: Send {
    /// The newest measurement; `received_ns` says how fresh it is.
    fn measured(&mut self, now_ns: u64) -> Measurement;
    /// Hands over the setpoints to stream.
    fn command(&mut self, setpoint: &DualPose, now_ns: u64);
    fn health(&self) -> BackendHealth;
    /// After a ResetFault: judge the next measurement afresh, and where `release_peers`, hear
    /// the next sender that matches the configured streamer (the robot side restarted).
    fn resync(&mut self, release_peers: bool);
}
