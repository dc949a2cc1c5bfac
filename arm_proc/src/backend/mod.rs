//! Where joint setpoints go and measurements come from, behind one trait. Both calls return at
//! once: the loop never waits on a backend.

pub mod channel;
pub mod crtk;
pub mod sim;
pub mod socket;

use crate::trajectory::DualPose;

/// The newest measurement of both arms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    pub pose: DualPose,
    /// CLOCK_MONOTONIC ns at which each arm's measurement was last renewed whole, joints and
    /// jaw (the older of the two where they arrive apart); 0 = not yet whole.
    pub received_ns: [u64; 2],
    /// Measurements of each arm refused in a row as implausible (0 after one is taken).
    pub implausible_streak: [u32; 2],
    /// The robot has heard no goal of this arm for a while since the last one (the link's
    /// thread, or arm_proc, was stalled): the loop restarts its setpoint from the measurement,
    /// and the link sends nothing until it has.
    pub unheard: [bool; 2],
}

impl Measurement {
    /// When the older of the two arms' measurements arrived (0 if one never did).
    pub fn oldest_ns(&self) -> u64 {
        self.received_ns[0].min(self.received_ns[1])
    }
}

/// Counters of what a backend heard, refused or lost: what `ArmState.link` publishes.
pub type BackendHealth = bus::messages::LinkCounters;

pub trait ArmBackend: Send {
    /// The newest measurement; `received_ns` says how fresh it is.
    fn measured(&mut self, now_ns: u64) -> Measurement;
    /// Hands over the setpoints to stream, with the stamps of the measurements each arm's
    /// setpoint last restarted from (`Measurement::received_ns`).
    fn command(&mut self, setpoint: &DualPose, restarted_from_ns: [u64; 2], now_ns: u64);
    /// Stops streaming: the loop has nothing it may command (no measurement yet, or none to
    /// trust). The robot holds its last goal.
    fn withhold(&mut self);
    fn health(&self) -> BackendHealth;
    /// After a ResetFault: judge the next measurement afresh, and where `release_peers`, hear
    /// the next sender that matches the configured streamer (the robot side restarted).
    fn resync(&mut self, release_peers: bool);
}
