//! How the simulated dVRK meets its controller: the sawSocketStreamer's UDP datagrams
//! ([`UdpFrontEnd`]) or the dVRK's ROS 2 CRTK topics over DDS ([`CrtkFrontEnd`]). The robot's
//! thread asks its front end, each period, for what arrived and hands it each arm's new state;
//! neither call blocks.

use std::net::{SocketAddr, UdpSocket};

use crtk::{CrtkError, JointState, OperatingState, RobotArm, StringStamped};
use dvrk::protocol::{self, Command, Datagram, ProtocolError};
use dvrk::psm_model::PsmModel;

/// One thing that arrived for an arm.
#[derive(Debug, Clone, PartialEq)]
pub enum Arrived {
    Command(Command),
    /// A message the robot could not take, and why.
    Refused(ProtocolError),
}

pub trait FrontEnd: Send {
    /// Hands `arrived` each command that came for arm `side` (0 left, 1 right) since the last
    /// call, in order; `now_ns` is the robot's clock.
    fn receive(&mut self, side: usize, now_ns: u64, arrived: &mut dyn FnMut(Arrived));
    /// Tells the controller arm `side`'s state (the front end keeps its own rate).
    fn publish(&mut self, side: usize, model: &PsmModel, now_ns: u64, timestamp_s: f64);
    /// Goals the robot ignored because its arm was not enabled and homed (CRTK only).
    fn ignored_goals(&self) -> [u64; 2] {
        [0; 2]
    }
}

/// The sawSocketStreamer's UDP: each PSM's datagrams on a socket of its own, measurements sent
/// to the client's address every period.
pub struct UdpFrontEnd {
    sockets: [UdpSocket; 2],
    clients: [SocketAddr; 2],
    buf: Box<[u8; 4096]>,
    out: Datagram,
}

impl UdpFrontEnd {
    /// Binds each PSM's streamer address `from`; measurements go to `clients`.
    pub fn bind(from: [SocketAddr; 2], clients: [SocketAddr; 2]) -> std::io::Result<Self> {
        let bind = |a: SocketAddr| {
            UdpSocket::bind(a).map_err(|e| {
                std::io::Error::new(
                    e.kind(),
                    format!("cannot bind the streamer address {a}: {e}"),
                )
            })
        };
        let sockets = [bind(from[0])?, bind(from[1])?];
        for s in &sockets {
            s.set_nonblocking(true)?;
            enlarge_receive_buffer(s);
        }
        Ok(Self {
            sockets,
            clients,
            buf: Box::new([0; 4096]),
            out: Datagram::new(),
        })
    }
}

impl FrontEnd for UdpFrontEnd {
    fn receive(&mut self, side: usize, _now_ns: u64, arrived: &mut dyn FnMut(Arrived)) {
        while let Ok((n, _)) = self.sockets[side].recv_from(&mut self.buf[..]) {
            arrived(match protocol::decode_command(&self.buf[..n]) {
                Ok(c) => Arrived::Command(c),
                Err(e) => Arrived::Refused(e),
            });
        }
    }

    fn publish(&mut self, side: usize, model: &PsmModel, _now_ns: u64, timestamp_s: f64) {
        let (socket, client, out) = (&self.sockets[side], self.clients[side], &mut self.out);
        // A client that is not running makes these sends fail: the robot does not care.
        if protocol::encode_measured_js(&model.position, &model.velocity, timestamp_s, out).is_ok()
        {
            let _ = socket.send_to(out.as_bytes(), client);
        }
        if protocol::encode_jaw_measured_js(model.jaw, timestamp_s, out).is_ok() {
            let _ = socket.send_to(out.as_bytes(), client);
        }
    }
}

/// Room for a second of goals (two datagrams a millisecond): a robot thread starved by a busy
/// host (this simulator shares its machine with the stack) would otherwise lose the goals that
/// came meanwhile, and the next one would look to the safety monitor like a jump the arm never
/// commanded. The kernel caps the size at `net.core.rmem_max`; a smaller buffer is not an error.
fn enlarge_receive_buffer(socket: &UdpSocket) {
    use std::os::fd::AsRawFd;
    let bytes: libc::c_int = 4 << 20;
    // SAFETY: setsockopt(2) on a socket this function borrows, with a pointer to an int and
    // its size.
    unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&bytes as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

/// How long the simulated arm takes to home (the arm is at its home pose already; a real
/// dVRK's homing moves it there and takes seconds).
pub const HOMING_NS: u64 = 1_000_000_000;
/// The dVRK's ROS bridge publishes measured_js at 100 Hz.
pub const MEASURED_PERIOD_NS: u64 = 10_000_000;

/// A dVRK arm's operating state as its console keeps it; pure, the clock passed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmPower {
    Disabled,
    Enabled,
    /// Enabled, homing since this time.
    Homing {
        since_ns: u64,
    },
    Homed,
}

impl ArmPower {
    /// After the state command `command` (None: only the time passed); an unknown command
    /// changes nothing.
    pub fn after(self, command: Option<&str>, now_ns: u64) -> Self {
        let state = match (self, command) {
            (_, Some("disable")) => ArmPower::Disabled,
            (ArmPower::Disabled, Some("enable")) => ArmPower::Enabled,
            (ArmPower::Enabled | ArmPower::Homed, Some("home")) => {
                ArmPower::Homing { since_ns: now_ns }
            }
            (s, _) => s,
        };
        match state {
            ArmPower::Homing { since_ns } if now_ns.saturating_sub(since_ns) >= HOMING_NS => {
                ArmPower::Homed
            }
            s => s,
        }
    }

    /// Whether the arm follows servo goals.
    pub fn follows_goals(self) -> bool {
        self == ArmPower::Homed
    }

    /// As crtk_msgs/OperatingState says it.
    pub fn operating_state(self, stamp_s: f64) -> OperatingState {
        OperatingState {
            header: crtk::Header {
                stamp: crtk::Time::from_secs_f64(stamp_s),
                frame_id: String::new(),
            },
            state: if self == ArmPower::Disabled {
                "DISABLED"
            } else {
                "ENABLED"
            }
            .into(),
            is_homed: self == ArmPower::Homed,
            is_busy: matches!(self, ArmPower::Homing { .. }),
        }
    }
}

/// One arm on the CRTK topics.
struct CrtkArm {
    name: String,
    end: RobotArm,
    power: ArmPower,
    told: Option<ArmPower>,
    next_measured_ns: u64,
    ignored_goals: u64,
}

/// The dVRK's ROS 2 CRTK topics over DDS, as its ROS bridge serves them: measured_js and
/// jaw/measured_js at 100 Hz, operating_state when it changes, servo goals followed once the
/// arm is enabled and homed through state_command (ignored before, as a disabled dVRK does).
pub struct CrtkFrontEnd {
    /// The participant lives as long as the endpoints it made.
    _participant: crtk::Participant,
    arms: [CrtkArm; 2],
}

impl CrtkFrontEnd {
    /// Joins DDS domain `domain` and opens both arms' topics (`names`: left, right).
    pub fn open(domain: u16, names: [String; 2]) -> Result<Self, CrtkError> {
        let participant = crtk::participant(domain)?;
        let [left, right] = names;
        let arm = |name: String| -> Result<CrtkArm, CrtkError> {
            Ok(CrtkArm {
                end: RobotArm::open(&participant, &name)?,
                name,
                power: ArmPower::Disabled,
                told: None,
                next_measured_ns: 0,
                ignored_goals: 0,
            })
        };
        let arms = [arm(left)?, arm(right)?];
        Ok(Self {
            _participant: participant,
            arms,
        })
    }
}

/// Samples taken per topic and period at most: a flood cannot keep the robot from its period.
const MAX_SAMPLES: usize = 256;

impl FrontEnd for CrtkFrontEnd {
    fn receive(&mut self, side: usize, now_ns: u64, arrived: &mut dyn FnMut(Arrived)) {
        let arm = &mut self.arms[side];
        for _ in 0..MAX_SAMPLES {
            let Some(StringStamped { string, .. }) = arm.end.state_command.take() else {
                break;
            };
            let after = arm.power.after(Some(&string), now_ns);
            if after == arm.power && !matches!(string.as_str(), "enable" | "home" | "disable") {
                tracing::warn!(
                    "{}: state_command {string:?} is not one the dVRK knows",
                    arm.name
                );
            }
            arm.power = after;
        }
        arm.power = arm.power.after(None, now_ns);
        for jaw in [false, true] {
            for _ in 0..MAX_SAMPLES {
                let topic = if jaw {
                    &mut arm.end.jaw_servo_jp
                } else {
                    &mut arm.end.servo_jp
                };
                let Some(goal) = topic.take() else { break };
                if !arm.power.follows_goals() {
                    arm.ignored_goals += 1;
                    if arm.ignored_goals == 1 {
                        tracing::warn!(
                            "{}: a servo goal came while the arm is {:?}: ignored, as a dVRK not enabled and homed ignores it",
                            arm.name,
                            arm.power
                        );
                    }
                    continue;
                }
                arrived(goal_command(&goal, jaw));
            }
        }
    }

    fn publish(&mut self, side: usize, model: &PsmModel, now_ns: u64, timestamp_s: f64) {
        let arm = &mut self.arms[side];
        if arm.told != Some(arm.power) {
            match arm
                .end
                .operating_state
                .write(arm.power.operating_state(timestamp_s))
            {
                Ok(()) => arm.told = Some(arm.power),
                Err(e) => tracing::warn!("{e}"),
            }
        }
        if now_ns < arm.next_measured_ns {
            return;
        }
        arm.next_measured_ns = now_ns + MEASURED_PERIOD_NS;
        let measured = JointState {
            velocity: model.velocity.to_vec(),
            ..JointState::goal(&model.position, timestamp_s)
        };
        // A reader that is not there yet loses these, as it would the dVRK's.
        let _ = arm.end.measured_js.write(measured);
        let _ = arm
            .end
            .jaw_measured_js
            .write(JointState::goal(&[model.jaw], timestamp_s));
    }

    fn ignored_goals(&self) -> [u64; 2] {
        [self.arms[0].ignored_goals, self.arms[1].ignored_goals]
    }
}

/// A servo_jp (six joints) or jaw/servo_jp (one) goal as a command; refused when it is not
/// that many finite positions.
pub fn goal_command(goal: &JointState, jaw: bool) -> Arrived {
    let p = goal.position.as_slice();
    let expected = if jaw { 1 } else { 6 };
    if p.len() != expected {
        return Arrived::Refused(ProtocolError::WrongLength(p.len(), expected));
    }
    if !p.iter().all(|x| x.is_finite()) {
        return Arrived::Refused(ProtocolError::NotFinite);
    }
    if jaw {
        return Arrived::Command(Command::JawServoJp(p[0]));
    }
    let mut joints = [0.0; 6];
    joints.copy_from_slice(p);
    Arrived::Command(Command::ServoJp(joints))
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn an_arm_follows_goals_only_once_enabled_and_homed() {
        let a = ArmPower::Disabled;
        assert_eq!(
            a.after(Some("home"), S),
            ArmPower::Disabled,
            "home needs power"
        );
        let a = a.after(Some("enable"), S);
        assert_eq!(a, ArmPower::Enabled);
        assert!(!a.follows_goals());
        let a = a.after(Some("home"), S);
        assert_eq!(a, ArmPower::Homing { since_ns: S });
        assert!(a.operating_state(1.0).is_busy);
        assert_eq!(a.after(None, S + HOMING_NS - 1), a, "still homing");
        let a = a.after(None, S + HOMING_NS);
        assert!(a.follows_goals());
        assert!(a.operating_state(2.0).ready());
        assert_eq!(a.after(Some("disable"), 9 * S), ArmPower::Disabled);
        assert_eq!(a.after(Some("dance"), 9 * S), a);
    }

    #[test]
    fn a_goal_is_six_finite_joints_or_one_finite_jaw() {
        let js = |p: &[f64]| JointState::goal(p, 1.0);
        assert_eq!(
            goal_command(&js(&[0.0, 0.1, 0.12, 0.0, 0.0, 0.0]), false),
            Arrived::Command(Command::ServoJp([0.0, 0.1, 0.12, 0.0, 0.0, 0.0]))
        );
        assert_eq!(
            goal_command(&js(&[0.0; 5]), false),
            Arrived::Refused(ProtocolError::WrongLength(5, 6))
        );
        assert_eq!(
            goal_command(&js(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), false),
            Arrived::Refused(ProtocolError::NotFinite)
        );
        assert_eq!(
            goal_command(&js(&[0.5]), true),
            Arrived::Command(Command::JawServoJp(0.5))
        );
        assert_eq!(
            goal_command(&js(&[f64::INFINITY]), true),
            Arrived::Refused(ProtocolError::NotFinite)
        );
    }
}
