//! Who may speak for the robot on the UDP link, and what a measurement may say.
//!
//! The dVRK checks nothing on `servo_jp` (`../shared/docs/DVRK.md`), and its sawSocketStreamer
//! reaches us over plain UDP: any local process can send a datagram to the arm's listen port.
//! So the arm hears one configured streamer per PSM ([`StreamerAddr`]), pinned to the first
//! sender that matches it, and refuses measurements no robot could produce ([`Plausibility`]).

use std::net::{IpAddr, SocketAddr};

use crate::kinematics::{JAW_LIMITS, JAW_VELOCITY_LIMIT, JOINT_LIMITS, Joints, VELOCITY_LIMITS};

/// One PSM's streamer as configuration names it: its host always, its sending port where the
/// dVRK side fixes one (otherwise the kernel picks it, and the first sender from `ip` is
/// pinned).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamerAddr {
    pub ip: IpAddr,
    pub port: Option<u16>,
}

/// Why a streamer address was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StreamerAddrError {
    #[error("not an address \"ip\" or \"ip:port\"")]
    Malformed,
    #[error("a wildcard address names no streamer")]
    Wildcard,
    #[error("port 0 names no sender")]
    PortZero,
}

impl std::str::FromStr for StreamerAddr {
    type Err = StreamerAddrError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (ip, port) = match (s.parse::<SocketAddr>(), s.parse::<IpAddr>()) {
            (Ok(a), _) => (a.ip(), Some(a.port())),
            (_, Ok(ip)) => (ip, None),
            _ => return Err(StreamerAddrError::Malformed),
        };
        if ip.is_unspecified() {
            return Err(StreamerAddrError::Wildcard);
        }
        if port == Some(0) {
            return Err(StreamerAddrError::PortZero);
        }
        Ok(Self { ip, port })
    }
}

impl std::fmt::Display for StreamerAddr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.port {
            Some(port) => write!(f, "{}", SocketAddr::new(self.ip, port)),
            None => write!(f, "{} (any port)", self.ip),
        }
    }
}

impl StreamerAddr {
    /// Where a streamer standing in for this one (the simulated dVRK) binds: the port the
    /// configuration fixes, else one the kernel picks.
    pub fn bind_address(&self) -> SocketAddr {
        SocketAddr::new(self.ip, self.port.unwrap_or(0))
    }

    /// Whether a datagram from `from` may come from this streamer.
    pub fn matches(&self, from: SocketAddr) -> bool {
        same_ip(from.ip(), self.ip) && self.port.is_none_or(|p| p == from.port())
    }
}

/// IPv4 and its IPv6-mapped form are the same host.
fn same_ip(a: IpAddr, b: IpAddr) -> bool {
    a.to_canonical() == b.to_canonical()
}

/// The sender datagrams are taken from: none until the first one that matches the streamer,
/// then that one only, until [`Pin::release`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pin {
    streamer: StreamerAddr,
    peer: Option<SocketAddr>,
}

impl Pin {
    pub fn new(streamer: StreamerAddr) -> Self {
        Self {
            streamer,
            peer: None,
        }
    }

    /// Whether `from` is heard: the pinned peer, or the first match when none is pinned yet
    /// (it is pinned then).
    pub fn admit(&mut self, from: SocketAddr) -> bool {
        match self.peer {
            Some(peer) => peer == from,
            None if self.streamer.matches(from) => {
                self.peer = Some(from);
                true
            }
            None => false,
        }
    }

    /// Where goals go: the pinned peer only.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Forgets the peer: the next matching sender is pinned (after a silence has faulted the
    /// arm and a ResetFault followed: the streamer may have restarted on another port).
    pub fn release(&mut self) {
        self.peer = None;
    }
}

/// How far past a software joint limit a measurement may lie: the mechanism's hard stops sit a
/// little beyond them, and encoders read a little past a stop (radians; insertion in metres).
pub const MEASURED_LIMIT_TOLERANCE: Joints = [0.05, 0.05, 0.005, 0.1, 0.1, 0.1];
pub const MEASURED_JAW_TOLERANCE: f64 = 0.1;
/// A measurement may move each joint this many times its velocity limit over the time since
/// the previous one, plus [`SLACK_S`] of motion: datagrams queued behind a stalled thread
/// arrive back to back, each a streamer period apart in what it says.
pub const VELOCITY_MARGIN: f64 = 1.5;
pub const SLACK_S: f64 = 0.02;
/// How much earlier than the least delay yet seen a stamp may be received (jitter of the
/// least delay itself). A corrupted stamp ahead by more is refused; one within it can make
/// the true ones after it look older for at most this long, about two datagrams, short of the
/// three refusals in a row that fault the arm.
pub const STAMP_SLACK_S: f64 = 0.005;

/// Why a measurement was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Implausible {
    /// Joint `joint` (0-based) at `value`, beyond its limits by more than the tolerance.
    OutOfLimits { joint: usize, value: f64 },
    /// Joint `joint` moved `step` in `dt_s`, faster than the robot can.
    Jump { joint: usize, step: f64, dt_s: f64 },
    /// The jaw at `value`, beyond its limits by more than the tolerance.
    JawOutOfLimits { value: f64 },
    /// The jaw moved `step` in `dt_s`.
    JawJump { step: f64, dt_s: f64 },
    /// Stamped `stamp_s` by the streamer's clock, earlier than the last one taken (`was_s`):
    /// a datagram overtaken by a later one, or another session of the robot (it restarted,
    /// its clock from zero).
    Older { stamp_s: f64, was_s: f64 },
    /// Stamped `stamp_s`, `early_s` later than its receipt allows (the least delay yet seen
    /// from a stamp to its receipt, less [`STAMP_SLACK_S`]): no true stamp is; a corrupted
    /// one. Taken, it would make every true one after it look older.
    Ahead { stamp_s: f64, early_s: f64 },
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Implausible::OutOfLimits { joint, value } => {
                write!(f, "joint {} at {value:.4}, outside its limits", joint + 1)
            }
            Implausible::Jump { joint, step, dt_s } => write!(
                f,
                "joint {} jumped {step:.4} in {:.1} ms",
                joint + 1,
                dt_s * 1e3
            ),
            Implausible::JawOutOfLimits { value } => {
                write!(f, "jaw at {value:.4}, outside its limits")
            }
            Implausible::JawJump { step, dt_s } => {
                write!(f, "jaw jumped {step:.4} in {:.1} ms", dt_s * 1e3)
            }
            Implausible::Older { stamp_s, was_s } => write!(
                f,
                "stamped {stamp_s:.3} s by the streamer, before the last one taken ({was_s:.3} s)"
            ),
            Implausible::Ahead { stamp_s, early_s } => write!(
                f,
                "stamped {stamp_s:.3} s by the streamer, {:.1} ms later than its receipt allows",
                early_s * 1e3
            ),
        }
    }
}

/// The last measurement taken, against which the next is judged.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Plausibility {
    joints: Option<(Joints, u64)>,
    jaw: Option<(f64, u64)>,
    /// The streamer's clock as each of its commands (joints, jaw) showed it.
    joints_clock: Option<StreamClock>,
    jaw_clock: Option<StreamClock>,
}

/// A streamer's clock as the arm sees it: the last stamp taken, and the least delay yet seen
/// from a stamp to its receipt (on one host a constant, plus however late each datagram was
/// read). A true stamp is never later than its receipt less that least delay; a corrupted one
/// may be. The least delay may grow by [`CLOCK_DRIFT`] of the time since, so that a streamer
/// whose clock runs a little slow is followed.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StreamClock {
    last_s: f64,
    least_delay_s: f64,
    at_ns: u64,
}

/// How fast the streamer's clock may fall behind ours, a fraction of the time.
const CLOCK_DRIFT: f64 = 1e-4;

impl StreamClock {
    /// The clock after a measurement stamped `stamp_s` and received at `now_ns`, or why the
    /// stamp is refused: before the last one taken, or later than its receipt allows.
    fn judge(
        clock: Option<StreamClock>,
        stamp_s: f64,
        now_ns: u64,
    ) -> Result<Option<StreamClock>, Implausible> {
        if !stamp_s.is_finite() {
            // Says nothing: keep the clock as it was.
            return Ok(clock);
        }
        let delay_s = now_ns as f64 * 1e-9 - stamp_s;
        let Some(c) = clock else {
            return Ok(Some(StreamClock {
                last_s: stamp_s,
                least_delay_s: delay_s,
                at_ns: now_ns,
            }));
        };
        if stamp_s < c.last_s {
            return Err(Implausible::Older {
                stamp_s,
                was_s: c.last_s,
            });
        }
        let since_s = now_ns.saturating_sub(c.at_ns) as f64 * 1e-9;
        let least_delay_s = c.least_delay_s + since_s * CLOCK_DRIFT;
        if delay_s < least_delay_s - STAMP_SLACK_S {
            return Err(Implausible::Ahead {
                stamp_s,
                early_s: least_delay_s - delay_s,
            });
        }
        Ok(Some(StreamClock {
            last_s: stamp_s,
            least_delay_s: least_delay_s.min(delay_s),
            at_ns: now_ns,
        }))
    }
}

fn allowed_step(limit: f64, dt_s: f64) -> f64 {
    limit * VELOCITY_MARGIN * (dt_s + SLACK_S)
}

impl Plausibility {
    /// Takes `q`, stamped `stamp_s` by the streamer and received at `now_ns`, as the reference
    /// if a robot could have produced it.
    pub fn joints(&mut self, q: &Joints, stamp_s: f64, now_ns: u64) -> Result<(), Implausible> {
        for (joint, (&value, (lo, hi))) in q.iter().zip(JOINT_LIMITS).enumerate() {
            let tol = MEASURED_LIMIT_TOLERANCE[joint];
            if !(lo - tol..=hi + tol).contains(&value) {
                return Err(Implausible::OutOfLimits { joint, value });
            }
        }
        let clock = StreamClock::judge(self.joints_clock, stamp_s, now_ns)?;
        if let Some((prev, at)) = self.joints {
            let dt_s = now_ns.saturating_sub(at) as f64 * 1e-9;
            for joint in 0..6 {
                let step = (q[joint] - prev[joint]).abs();
                if step > allowed_step(VELOCITY_LIMITS[joint], dt_s) {
                    return Err(Implausible::Jump { joint, step, dt_s });
                }
            }
        }
        self.joints = Some((*q, now_ns));
        self.joints_clock = clock;
        Ok(())
    }

    /// Likewise for the jaw angle.
    pub fn jaw(&mut self, value: f64, stamp_s: f64, now_ns: u64) -> Result<(), Implausible> {
        let (lo, hi) = JAW_LIMITS;
        if !(lo - MEASURED_JAW_TOLERANCE..=hi + MEASURED_JAW_TOLERANCE).contains(&value) {
            return Err(Implausible::JawOutOfLimits { value });
        }
        let clock = StreamClock::judge(self.jaw_clock, stamp_s, now_ns)?;
        if let Some((prev, at)) = self.jaw {
            let dt_s = now_ns.saturating_sub(at) as f64 * 1e-9;
            let step = (value - prev).abs();
            if step > allowed_step(JAW_VELOCITY_LIMIT, dt_s) {
                return Err(Implausible::JawJump { step, dt_s });
            }
        }
        self.jaw = Some((value, now_ns));
        self.jaw_clock = clock;
        Ok(())
    }

    /// Forgets the reference: the next measurement is judged by the limits alone (after a
    /// ResetFault, when the robot may have been moved while the arm held).
    pub fn forget(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOME: Joints = [0.1, -0.2, 0.12, 0.0, 0.3, -0.1];
    const MS: u64 = 1_000_000;

    #[test]
    fn streamer_addresses_parse_and_refuse_what_names_no_sender() {
        let a: StreamerAddr = "127.0.0.1".parse().unwrap();
        assert_eq!((a.ip, a.port), ("127.0.0.1".parse().unwrap(), None));
        let a: StreamerAddr = "10.0.0.5:48061".parse().unwrap();
        assert_eq!(a.port, Some(48061));
        let a: StreamerAddr = "[::1]:9".parse().unwrap();
        assert!(a.ip.is_loopback());
        assert_eq!(
            "localhost".parse::<StreamerAddr>(),
            Err(StreamerAddrError::Malformed)
        );
        assert_eq!(
            "127.0.0.1:".parse::<StreamerAddr>(),
            Err(StreamerAddrError::Malformed)
        );
        assert_eq!(
            "0.0.0.0".parse::<StreamerAddr>(),
            Err(StreamerAddrError::Wildcard)
        );
        assert_eq!(
            "[::]:5".parse::<StreamerAddr>(),
            Err(StreamerAddrError::Wildcard)
        );
        assert_eq!(
            "127.0.0.1:0".parse::<StreamerAddr>(),
            Err(StreamerAddrError::PortZero)
        );
    }

    #[test]
    fn the_first_matching_sender_is_pinned_until_released() {
        let any_port: StreamerAddr = "127.0.0.1".parse().unwrap();
        let mut pin = Pin::new(any_port);
        let (streamer, forger) = (
            "127.0.0.1:40000".parse().unwrap(),
            "127.0.0.1:40001".parse().unwrap(),
        );
        assert!(!pin.admit("10.0.0.9:40000".parse().unwrap()), "other host");
        assert_eq!(pin.peer(), None);
        assert!(pin.admit(streamer));
        assert!(!pin.admit(forger), "another port once pinned");
        assert!(pin.admit(streamer));
        assert_eq!(pin.peer(), Some(streamer));
        pin.release();
        assert!(pin.admit(forger), "re-pinned after a release");
        assert_eq!(pin.peer(), Some(forger));
        // An IPv4 streamer heard through a dual-stack socket.
        assert!(Pin::new(any_port).admit("[::ffff:127.0.0.1]:5".parse().unwrap()));
    }

    #[test]
    fn a_fixed_port_admits_that_port_only_even_first() {
        let mut pin = Pin::new("127.0.0.1:48061".parse().unwrap());
        assert!(!pin.admit("127.0.0.1:48062".parse().unwrap()));
        assert_eq!(pin.peer(), None);
        assert!(pin.admit("127.0.0.1:48061".parse().unwrap()));
    }

    #[test]
    fn motion_a_robot_can_make_passes_and_a_jump_does_not() {
        let mut p = Plausibility::default();
        p.joints(&HOME, 0.0, 0).unwrap();
        // Yaw at its velocity limit for 10 ms.
        let mut q = HOME;
        q[0] += VELOCITY_LIMITS[0] * 0.010;
        p.joints(&q, 0.0, 10 * MS).unwrap();
        // Back to back arrivals, one streamer period apart in what they say.
        q[0] += VELOCITY_LIMITS[0] * 0.010;
        p.joints(&q, 0.0, 10 * MS + 1000).unwrap();
        // A forged pose half a radian away.
        let mut jump = q;
        jump[1] += 0.5;
        let e = p.joints(&jump, 0.0, 20 * MS).unwrap_err();
        assert!(matches!(e, Implausible::Jump { joint: 1, .. }), "{e}");
        // The reference stayed the last plausible one.
        q[0] += VELOCITY_LIMITS[0] * 0.010;
        p.joints(&q, 0.0, 30 * MS).unwrap();
        // After a long silence a large, slow-enough move is plausible.
        let mut far = q;
        far[1] += 0.5;
        p.joints(&far, 0.0, 1_000 * MS).unwrap();
    }

    #[test]
    fn a_measurement_stamped_before_the_last_one_taken_is_refused_until_forgotten() {
        let mut p = Plausibility::default();
        p.joints(&HOME, 35.0, 0).unwrap();
        p.jaw(0.5, 35.0, 0).unwrap();
        // The same robot a period later; a duplicate of a datagram is no older.
        p.joints(&HOME, 35.002, 2 * MS).unwrap();
        p.joints(&HOME, 35.002, 2 * MS).unwrap();
        // Overtaken on the way, or a robot that restarted at the same pose: its clock from 0.
        for stamp in [35.001, 0.004] {
            assert!(matches!(
                p.joints(&HOME, stamp, 4 * MS),
                Err(Implausible::Older { .. })
            ));
        }
        assert!(matches!(
            p.jaw(0.5, 0.004, 4 * MS),
            Err(Implausible::Older { .. })
        ));
        // A reset forgets: the new session is taken from then on.
        p.forget();
        p.joints(&HOME, 0.006, 6 * MS).unwrap();
        p.jaw(0.5, 0.006, 6 * MS).unwrap();
        p.joints(&HOME, 0.008, 8 * MS).unwrap();
        // A stamp that is not finite says nothing: the clock stays as it was.
        p.joints(&HOME, f64::NAN, 10 * MS).unwrap();
        assert!(p.joints(&HOME, 0.001, 12 * MS).is_err());
        p.joints(&HOME, 0.012, 12 * MS).unwrap();
    }

    #[test]
    fn a_stamp_ahead_of_the_time_since_is_refused_and_leaves_the_reference() {
        let mut p = Plausibility::default();
        p.joints(&HOME, 10.000, 0).unwrap();
        // A bit flip in the stamp's hundredths: 40 ms ahead, 2 ms after.
        let e = p.joints(&HOME, 10.042, 2 * MS).unwrap_err();
        assert!(matches!(e, Implausible::Ahead { .. }), "{e}");
        // The true ones go on being taken.
        p.joints(&HOME, 10.004, 4 * MS).unwrap();
        // A queue read back to back after the reading thread stalled: each a period ahead of
        // the one before, received microseconds apart.
        for k in 1..=15u64 {
            p.joints(&HOME, 10.004 + 0.002 * k as f64, 34 * MS + k * 1000)
                .unwrap();
        }
        // A datagram held back 52 ms on the way (behind one the streamer sent after a stall of
        // its own), then the next on time: the late one is no reference for how early a stamp
        // may come.
        p.joints(&HOME, 10.036, 88 * MS).unwrap();
        p.joints(&HOME, 10.088, 88 * MS + 500).unwrap();
        p.joints(&HOME, 10.090, 90 * MS + 500).unwrap();
        // After a silence the stamp has moved on as much as the time.
        p.joints(&HOME, 10.998, 1_000 * MS).unwrap();
        assert!(matches!(
            p.jaw(0.5, 10.998, 1_000 * MS)
                .and(p.jaw(0.5, 11.2, 1_002 * MS)),
            Err(Implausible::Ahead { .. })
        ));
    }

    #[test]
    fn limits_are_checked_first_and_forget_drops_the_reference() {
        let mut p = Plausibility::default();
        let mut q = HOME;
        q[2] = -0.01;
        assert!(matches!(
            p.joints(&q, 0.0, 0),
            Err(Implausible::OutOfLimits { joint: 2, .. })
        ));
        q[2] = -0.004; // within the tolerance past the limit
        p.joints(&q, 0.0, 0).unwrap();
        let mut moved = q;
        moved[0] = 1.0;
        assert!(p.joints(&moved, 0.0, MS).is_err());
        p.forget();
        p.joints(&moved, 0.0, 2 * MS).unwrap();
        assert!(matches!(
            p.jaw(2.0, 0.0, 0),
            Err(Implausible::JawOutOfLimits { .. })
        ));
        p.jaw(0.5, 0.0, 0).unwrap();
        assert!(matches!(
            p.jaw(1.2, 0.0, MS),
            Err(Implausible::JawJump { .. })
        ));
    }
}
