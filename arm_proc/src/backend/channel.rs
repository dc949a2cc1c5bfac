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
    /// The stamp ([`measured_when`]) of the measurement the loop last restarted this setpoint
    /// from: where the robot was, not where the motion had got to.
    pub restarted_from_ns: u64,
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

pub struct ArmChannel {
    pub measured: AtomicCell<ArmMeasured>,
    pub setpoint: AtomicCell<ArmSetpoint>,
    pub counters: Counters,
    /// When the link's thread last sent this arm a goal (0: never).
    pub goal_sent_ns: AtomicU64,
    /// A longer gap in the goals than this ([`UNHEARD_AFTER_PERIODS`] stream periods, at least
    /// twice [`PAUSE_AFTER_NS`]) leaves the robot unheard: see [`ArmChannel::unheard`].
    pub unheard_after_ns: u64,
    /// Set by the loop after a ResetFault: forget the plausibility reference.
    pub forget_reference: AtomicBool,
    /// Likewise, after a silence faulted the arm: release the pinned peer (the streamer's
    /// link; DDS has no sender to pin).
    pub release_peer: AtomicBool,
}

/// Stream periods without a goal after which the robot counts as unheard. One period late is
/// a busy host; the safety monitor of the simulated dVRK calls 100 ms a silence, ten periods
/// of the default stream.
pub const UNHEARD_AFTER_PERIODS: u64 = 2;

impl ArmChannel {
    /// The channel of a link that sends a goal every `stream_period_ns`.
    pub fn new(stream_period_ns: u64) -> Self {
        Self {
            measured: AtomicCell::default(),
            setpoint: AtomicCell::default(),
            counters: Counters::default(),
            goal_sent_ns: AtomicU64::new(0),
            // Never under two pause thresholds: a measurement fresh enough to restart from is
            // then always newer than the last goal, and a fast stream's jitter restarts nothing.
            unheard_after_ns: UNHEARD_AFTER_PERIODS
                .saturating_mul(stream_period_ns)
                .max(2 * PAUSE_AFTER_NS),
            forget_reference: AtomicBool::new(false),
            release_peer: AtomicBool::new(false),
        }
    }

    /// The robot has heard no goal of this arm for longer than [`Self::unheard_after_ns`]
    /// since one last went out: the link's thread, or all of arm_proc, was stalled by its host,
    /// or nothing could be sent. The robot settled on the last goal it heard, and the jaw of a
    /// grasp stopped on the cable short of its goal, so the motion's setpoint is no longer
    /// where the robot is. Never true before the first goal (the first setpoint is the
    /// measured pose).
    pub fn unheard(&self, now_ns: u64) -> bool {
        let sent = self.goal_sent_ns.load(Ordering::Relaxed);
        sent != 0 && now_ns.saturating_sub(sent) > self.unheard_after_ns
    }

    /// The link's thread sent the arm a goal at `now_ns`.
    pub fn goal_sent(&self, now_ns: u64) {
        self.goal_sent_ns.store(now_ns, Ordering::Relaxed);
    }

    /// A goal may go out now: the loop commands, the newest measurement was taken (not
    /// refused) and is fresh, and the setpoint starts where the robot is if it heard nothing
    /// for a while ([`resumes_where_the_robot_is`]).
    pub fn may_send(&self, setpoint: &ArmSetpoint, measured: &ArmMeasured, now_ns: u64) -> bool {
        setpoint.valid
            && !refusing(measured)
            && !stale(measured, now_ns)
            && resumes_where_the_robot_is(
                setpoint,
                self.goal_sent_ns.load(Ordering::Relaxed),
                self.unheard(now_ns),
            )
    }
}

/// Both arms' channels, left then right.
pub type Arms = [Arc<ArmChannel>; 2];

/// Both arms' channels for a link that sends every `stream_period_ns`.
pub fn arms(stream_period_ns: u64) -> Arms {
    [0, 1].map(|_| Arc::new(ArmChannel::new(stream_period_ns)))
}

/// The loop's read at `now_ns`: both arms' newest measurements, and which arms went unheard.
pub fn measurement(arms: &Arms, now_ns: u64) -> Measurement {
    let mut m = Measurement::default();
    for (i, arm) in arms.iter().enumerate() {
        let a = arm.measured.load();
        m.pose.joints[i] = a.joints;
        m.pose.jaws[i] = a.jaw;
        m.received_ns[i] = measured_when(&a);
        m.implausible_streak[i] = a.joints_refused.max(a.jaw_refused);
        m.unheard[i] = arm.unheard(now_ns);
    }
    m
}

/// The loop's write: the setpoints to send, and the measurements they last restarted from.
pub fn command(arms: &Arms, setpoint: &DualPose, restarted_from_ns: [u64; 2]) {
    for (i, arm) in arms.iter().enumerate() {
        arm.setpoint.store(ArmSetpoint {
            joints: setpoint.joints[i],
            jaw: setpoint.jaws[i],
            valid: true,
            restarted_from_ns: restarted_from_ns[i],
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

/// The first goal after the robot went unheard is one the loop restarted from a measurement
/// taken since the last goal went out: where the robot settled. The held setpoint would be
/// the robot's last goal plus the motion's progress, or, for a jaw closed on the cable, a
/// squeeze beyond where the jaw stopped (a starved arm_proc's link thread, woken, took a
/// fresh measurement and sent it before the loop had ticked: 0.21 rad from the measured jaw
/// in the suite's fault campaign).
pub fn resumes_where_the_robot_is(
    setpoint: &ArmSetpoint,
    goal_sent_ns: u64,
    unheard: bool,
) -> bool {
    !unheard || setpoint.restarted_from_ns > goal_sent_ns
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

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn fresh_at(ns: u64) -> ArmMeasured {
        ArmMeasured {
            joints_ns: ns,
            jaw_ns: ns,
            ..Default::default()
        }
    }

    fn restarted_from(ns: u64) -> ArmSetpoint {
        ArmSetpoint {
            valid: true,
            restarted_from_ns: ns,
            ..Default::default()
        }
    }

    /// Goals every 10 ms; then the link's thread is stalled 25 ms: the setpoint the loop held
    /// does not go out until the loop restarted it from a measurement taken since the last goal.
    #[test]
    fn after_a_gap_only_a_setpoint_restarted_since_the_last_goal_goes_out() {
        let arm = ArmChannel::new(10 * MS);
        let held = restarted_from(MS);
        assert!(arm.may_send(&held, &fresh_at(MS), 2 * MS), "the first goal");
        assert!(!arm.unheard(2 * MS), "nothing sent yet: nothing to resume");
        arm.goal_sent(100 * MS);
        assert!(
            arm.may_send(&held, &fresh_at(109 * MS), 110 * MS),
            "one period on"
        );
        assert!(!arm.unheard(120 * MS), "two periods: a late goal");
        assert!(arm.unheard(126 * MS));
        assert!(
            !arm.may_send(&held, &fresh_at(125 * MS), 126 * MS),
            "the held setpoint after the gap"
        );
        assert!(
            !arm.may_send(&restarted_from(99 * MS), &fresh_at(125 * MS), 126 * MS),
            "restarted before the last goal"
        );
        assert!(arm.may_send(&restarted_from(125 * MS), &fresh_at(125 * MS), 126 * MS));
    }

    #[test]
    fn a_fast_stream_counts_a_gap_from_twice_the_pause_threshold() {
        assert_eq!(ArmChannel::new(MS / 2).unheard_after_ns, 2 * PAUSE_AFTER_NS);
        assert_eq!(ArmChannel::new(30 * MS).unheard_after_ns, 60 * MS);
    }

    #[test]
    fn the_loop_reads_which_arms_went_unheard() {
        let arms = arms(10 * MS);
        arms[1].goal_sent(100 * MS);
        arms[0].goal_sent(118 * MS);
        assert_eq!(measurement(&arms, 125 * MS).unheard, [false, true]);
        command(&arms, &DualPose::default(), [3, 4]);
        assert_eq!(arms[1].setpoint.load().restarted_from_ns, 4);
    }
}
