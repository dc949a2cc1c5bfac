//! What a robot link's thread and the control loop share per arm, whatever carries the link
//! (the streamer's UDP, CRTK over DDS): the newest plausible measurement, the setpoint to send,
//! the counters, and the rules of when a goal may go out. Lock-free cells only: the loop reads
//! and writes them without waiting.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crossbeam::atomic::AtomicCell;
use dvrk::kinematics::Joints;
use dvrk::link::Plausibility;
use dvrk::protocol::Measured;

use super::{BackendHealth, Measurement};
use crate::controller::PAUSE_AFTER_NS;
use crate::trajectory::DualPose;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ArmMeasured {
    pub joints: Joints,
    pub jaw: f64,
    /// When the joints and the jaw were last taken (they come in messages of their own, and
    /// either may be lost or late).
    pub joints_ns: u64,
    pub jaw_ns: u64,
    /// Joint and jaw measurements refused in a row, each reset only by its own kind (the
    /// robot sends both every period).
    pub joints_refused: u32,
    pub jaw_refused: u32,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ArmSetpoint {
    pub joints: Joints,
    pub jaw: f64,
    pub valid: bool,
}

#[derive(Default)]
pub struct Counters {
    pub received: AtomicU64,
    pub from_unknown: AtomicU64,
    pub implausible: AtomicU64,
    pub malformed: AtomicU64,
    pub oversized: AtomicU64,
    pub unexpected: AtomicU64,
    pub sent: AtomicU64,
    pub send_errors: AtomicU64,
}

#[derive(Default)]
pub struct ArmChannel {
    pub measured: AtomicCell<ArmMeasured>,
    pub setpoint: AtomicCell<ArmSetpoint>,
    pub counters: Counters,
    /// Set by the loop after a ResetFault: forget the plausibility reference.
    pub forget_reference: AtomicBool,
    /// Likewise, after a silence faulted the arm: release the pinned peer (the streamer's
    /// link; DDS has no sender to pin).
    pub release_peer: AtomicBool,
}

/// Both arms' channels, left then right.
pub type Arms = [Arc<ArmChannel>; 2];

/// The loop's read: both arms' newest measurements.
pub fn measurement(arms: &Arms) -> Measurement {
    let mut m = Measurement::default();
    for (i, arm) in arms.iter().enumerate() {
        let a = arm.measured.load();
        m.pose.joints[i] = a.joints;
        m.pose.jaws[i] = a.jaw;
        m.received_ns[i] = measured_when(&a);
        m.implausible_streak[i] = a.joints_refused.max(a.jaw_refused);
    }
    m
}

/// The loop's write: the setpoints to send.
pub fn command(arms: &Arms, setpoint: &DualPose) {
    for (i, arm) in arms.iter().enumerate() {
        arm.setpoint.store(ArmSetpoint {
            joints: setpoint.joints[i],
            jaw: setpoint.jaws[i],
            valid: true,
        });
    }
}

/// Nothing is sent until the next [`command`].
pub fn withhold(arms: &Arms) {
    for arm in arms {
        let mut held = arm.setpoint.load();
        held.valid = false;
        arm.setpoint.store(held);
    }
}

pub fn health(arms: &Arms) -> BackendHealth {
    let mut h = BackendHealth::default();
    for arm in arms {
        let c = &arm.counters;
        h.datagrams_received += c.received.load(Ordering::Relaxed);
        h.from_unknown += c.from_unknown.load(Ordering::Relaxed);
        h.implausible += c.implausible.load(Ordering::Relaxed);
        h.malformed += c.malformed.load(Ordering::Relaxed);
        h.oversized += c.oversized.load(Ordering::Relaxed);
        h.unexpected += c.unexpected.load(Ordering::Relaxed);
        h.commands_sent += c.sent.load(Ordering::Relaxed);
        h.send_errors += c.send_errors.load(Ordering::Relaxed);
    }
    h
}

/// After a ResetFault: the link threads judge the next measurement afresh and, where
/// `release_peers`, hear the next sender that matches the configured streamer.
pub fn resync(arms: &Arms, release_peers: bool) {
    for arm in arms {
        arm.forget_reference.store(true, Ordering::Relaxed);
        if release_peers {
            arm.release_peer.store(true, Ordering::Relaxed);
        }
    }
}

/// The forgetting a resync asked for, done on the link's thread (which owns `plausibility`).
pub fn apply_forget(channel: &ArmChannel, plausibility: &mut Plausibility) {
    if channel.forget_reference.swap(false, Ordering::Relaxed) {
        plausibility.forget();
        let mut m = channel.measured.load();
        (m.joints_refused, m.jaw_refused) = (0, 0);
        channel.measured.store(m);
    }
}

/// One decoded measurement: a plausible one replaces the last of its kind; a refused one is
/// counted, and so is its streak.
pub fn take(channel: &ArmChannel, plausibility: &mut Plausibility, measured: Measured, now: u64) {
    let c = &channel.counters;
    let mut m = channel.measured.load();
    let (verdict, refused) = match measured {
        Measured::Joints {
            position,
            timestamp_s,
            ..
        } => (
            plausibility.joints(&position, timestamp_s, now).map(|()| {
                m.joints = position;
                m.joints_ns = now;
            }),
            &mut m.joints_refused,
        ),
        Measured::Jaw {
            position,
            timestamp_s,
        } => (
            plausibility.jaw(position, timestamp_s, now).map(|()| {
                m.jaw = position;
                m.jaw_ns = now;
            }),
            &mut m.jaw_refused,
        ),
    };
    match verdict {
        Ok(()) => *refused = 0,
        Err(_) => {
            c.implausible.fetch_add(1, Ordering::Relaxed);
            *refused = refused.saturating_add(1);
        }
    }
    channel.measured.store(m);
}

/// A goal may go out now: the loop commands, the newest measurement was taken (not refused),
/// and it is fresh.
pub fn may_send(setpoint: &ArmSetpoint, measured: &ArmMeasured, now_ns: u64) -> bool {
    setpoint.valid && !refusing(measured) && !stale(measured, now_ns)
}

/// When an arm's measurement was last renewed whole: the older of its joints' and its jaw's
/// stamps (0 until both came). A measurement whose jaw is older than its joints is as old as
/// its jaw: a setpoint taken from it would carry a jaw the robot may no longer have (a jaw
/// never heard yet, or one from before a silence or a robot restart), and the first jaw goal
/// would snap the jaw there.
pub fn measured_when(a: &ArmMeasured) -> u64 {
    a.joints_ns.min(a.jaw_ns)
}

/// The arm's newest measurement was refused: no goal goes out until one is taken again. A robot
/// that restarted at its home within the silence timeout (on the same address) reports a pose
/// the setpoint is far from; the held setpoint would be a jump for it, and the loop withholds
/// only once the refusals fault the arm, a few measurements later. Decided here, on the thread
/// that reads the measurements, so no goal slips out between a refusal and the loop's next tick.
pub fn refusing(m: &ArmMeasured) -> bool {
    m.joints_refused > 0 || m.jaw_refused > 0
}

/// The arm's newest measurement is older than [`PAUSE_AFTER_NS`]: no goal goes out until one
/// comes. The motion is paused by then; goals would reach only a robot that stopped answering
/// (it holds its last goal), or a new one bound in its place before it said where it is (a
/// world restarted within the silence timeout got the held setpoint as its first goal).
pub fn stale(m: &ArmMeasured, now_ns: u64) -> bool {
    now_ns.saturating_sub(measured_when(m)) > PAUSE_AFTER_NS
}
