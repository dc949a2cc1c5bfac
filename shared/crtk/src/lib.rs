//! The dVRK's ROS 2 CRTK interface over DDS, in pure Rust (rustdds), with no ROS installation.
//!
//! The dVRK 2.x ROS bridge (sawIntuitiveResearchKit `ros/`, cisst-ros `cisst_ros_crtk`) names
//! its topics per arm, `/PSM1/measured_js` and so on; ROS 2 puts a topic `/a/b` on DDS as
//! `rt/a/b`, with the type `pkg::msg::dds_::Name_`, CDR-encoded. This crate holds those names,
//! the message types as they are on the wire, the QoS the bridge uses, and both ends of one
//! arm's link: [`ControllerArm`] (what arm_proc opens) and [`RobotArm`] (what a simulated dVRK
//! opens). Neither blocks: a take returns at once, and a write to a reliable reader that keeps
//! one sample replaces it.

use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DataReaderStatus, DataWriterStatus, DomainParticipant, QosPolicies, QosPolicyBuilder,
    StatusEvented, Topic, TopicKind,
};
use serde::{Deserialize, Serialize};

pub use rustdds::DomainParticipant as Participant;

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_secs_f64(s: f64) -> Self {
        let sec = s.floor();
        Self {
            sec: sec as i32,
            nanosec: ((s - sec) * 1e9) as u32,
        }
    }

    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/JointState`: measured_js and servo_jp (the jaw's: one position).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl JointState {
    /// A goal: positions only, stamped `stamp_s`.
    pub fn goal(position: &[f64], stamp_s: f64) -> Self {
        Self {
            header: Header {
                stamp: Time::from_secs_f64(stamp_s),
                frame_id: String::new(),
            },
            position: position.to_vec(),
            ..Default::default()
        }
    }
}

/// `crtk_msgs/OperatingState` (crtk_msgs 1.x): "DISABLED", "ENABLED", "PAUSED", "FAULT".
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OperatingState {
    pub header: Header,
    pub state: String,
    pub is_homed: bool,
    pub is_busy: bool,
}

impl OperatingState {
    /// Enabled and homed: the arm follows servo goals.
    pub fn ready(&self) -> bool {
        self.state == "ENABLED" && self.is_homed
    }
}

/// `crtk_msgs/StringStamped`: a state command ("enable", "home", "disable").
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StringStamped {
    pub header: Header,
    pub string: String,
}

const JOINT_STATE: &str = "sensor_msgs::msg::dds_::JointState_";
const OPERATING_STATE: &str = "crtk_msgs::msg::dds_::OperatingState_";
const STRING_STAMPED: &str = "crtk_msgs::msg::dds_::StringStamped_";

/// The DDS topic of ROS 2 topic `/{arm}/{name}`.
pub fn topic_name(arm: &str, name: &str) -> String {
    format!("rt/{arm}/{name}")
}

/// How long a reliable write may wait for room; the command writers keep one sample and never
/// wait (a newer goal replaces an unsent one).
const MAX_BLOCKING: rustdds::Duration = rustdds::Duration::from_millis(100);

fn reliable(depth: i32) -> QosPolicyBuilder {
    QosPolicyBuilder::new()
        .reliability(Reliability::Reliable {
            max_blocking_time: MAX_BLOCKING,
        })
        .history(History::KeepLast { depth })
}

/// measured_js and jaw/measured_js: reliable, keep-last 100, as the dVRK publishes them.
pub fn measured_qos() -> QosPolicies {
    reliable(100).durability(Durability::Volatile).build()
}

/// servo_jp and jaw/servo_jp: reliable (the dVRK's subscribers are reliable with depth 1; a
/// best-effort writer never matches them), keep-last 1.
pub fn command_qos() -> QosPolicies {
    reliable(1).durability(Durability::Volatile).build()
}

/// operating_state: reliable, transient local (a late subscriber gets the current state).
pub fn state_qos() -> QosPolicies {
    reliable(1).durability(Durability::TransientLocal).build()
}

/// state_command: reliable, a few kept (enable then home, back to back).
pub fn state_command_qos() -> QosPolicies {
    reliable(10).durability(Durability::Volatile).build()
}

#[derive(Debug, thiserror::Error)]
pub enum CrtkError {
    #[error("DDS domain {domain}: {source}")]
    Participant {
        domain: u16,
        source: rustdds::dds::CreateError,
    },
    #[error("{topic}: {source}")]
    Create {
        topic: String,
        source: rustdds::dds::CreateError,
    },
    #[error("{topic}: write failed: {reason}")]
    Write { topic: String, reason: String },
}

/// A DDS domain participant (the ROS_DOMAIN_ID): one per process.
pub fn participant(domain: u16) -> Result<DomainParticipant, CrtkError> {
    DomainParticipant::new(domain).map_err(|source| CrtkError::Participant { domain, source })
}

type Writer<T> = rustdds::no_key::DataWriter<T>;
type Reader<T> = rustdds::no_key::DataReader<T>;

fn topic(
    dp: &DomainParticipant,
    name: &str,
    type_name: &str,
    qos: &QosPolicies,
) -> Result<Topic, CrtkError> {
    dp.create_topic(name.into(), type_name.into(), qos, TopicKind::NoKey)
        .map_err(|source| CrtkError::Create {
            topic: name.into(),
            source,
        })
}

/// A writer and how many readers it has matched (from its status events).
pub struct Out<T: Serialize> {
    topic: String,
    writer: Writer<T>,
    matched: i32,
}

impl<T: Serialize> Out<T> {
    fn open(
        dp: &DomainParticipant,
        name: String,
        type_name: &str,
        qos: QosPolicies,
    ) -> Result<Self, CrtkError> {
        let t = topic(dp, &name, type_name, &qos)?;
        let publisher = dp
            .create_publisher(&qos)
            .map_err(|source| CrtkError::Create {
                topic: name.clone(),
                source,
            })?;
        let writer = publisher
            .create_datawriter_no_key_cdr::<T>(&t, Some(qos))
            .map_err(|source| CrtkError::Create {
                topic: name.clone(),
                source,
            })?;
        Ok(Self {
            topic: name,
            writer,
            matched: 0,
        })
    }

    /// Readers matched now; takes the writer's pending status events.
    pub fn matched(&mut self) -> i32 {
        while let Some(status) = self.writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched = current.count();
            }
        }
        self.matched
    }

    /// Writes `message`, stamped with the DDS source timestamp (the readers order samples of
    /// several topics by it; without one they get none).
    pub fn write(&self, message: T) -> Result<(), CrtkError> {
        self.writer
            .write(message, Some(rustdds::Timestamp::now()))
            .map_err(|e| CrtkError::Write {
                topic: self.topic.clone(),
                // Display: the error holds the sample back, which need not be Debug.
                reason: e.to_string(),
            })
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A reader and how many writers it has matched.
pub struct In<T: for<'de> Deserialize<'de> + 'static> {
    topic: String,
    reader: Reader<T>,
    matched: i32,
}

impl<T: for<'de> Deserialize<'de> + 'static> In<T> {
    fn open(
        dp: &DomainParticipant,
        name: String,
        type_name: &str,
        qos: QosPolicies,
    ) -> Result<Self, CrtkError> {
        let t = topic(dp, &name, type_name, &qos)?;
        let subscriber = dp
            .create_subscriber(&qos)
            .map_err(|source| CrtkError::Create {
                topic: name.clone(),
                source,
            })?;
        let reader = subscriber
            .create_datareader_no_key_cdr::<T>(&t, Some(qos))
            .map_err(|source| CrtkError::Create {
                topic: name.clone(),
                source,
            })?;
        Ok(Self {
            topic: name,
            reader,
            matched: 0,
        })
    }

    /// The next sample not yet taken; None when there is none (or one failed to decode:
    /// counted by the caller as malformed through [`In::take_checked`]).
    pub fn take(&mut self) -> Option<T> {
        self.take_checked().ok().flatten()
    }

    /// The next sample, or the reason it could not be read.
    pub fn take_checked(&mut self) -> Result<Option<T>, String> {
        self.reader
            .take_next_sample()
            .map(|s| s.map(|s| s.into_value()))
            .map_err(|e| format!("{e:?}"))
    }

    /// Writers matched now; takes the reader's pending status events.
    pub fn matched(&mut self) -> i32 {
        while let Some(status) = self.reader.try_recv_status() {
            if let DataReaderStatus::SubscriptionMatched { current, .. } = status {
                self.matched = current.count();
            }
        }
        self.matched
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// The controller's end of one arm (arm_proc): hears the arm, commands it.
pub struct ControllerArm {
    pub measured_js: In<JointState>,
    pub jaw_measured_js: In<JointState>,
    pub operating_state: In<OperatingState>,
    pub servo_jp: Out<JointState>,
    pub jaw_servo_jp: Out<JointState>,
    pub state_command: Out<StringStamped>,
}

impl ControllerArm {
    pub fn open(dp: &DomainParticipant, arm: &str) -> Result<Self, CrtkError> {
        let name = |n: &str| topic_name(arm, n);
        Ok(Self {
            measured_js: In::open(dp, name("measured_js"), JOINT_STATE, measured_qos())?,
            jaw_measured_js: In::open(dp, name("jaw/measured_js"), JOINT_STATE, measured_qos())?,
            operating_state: In::open(dp, name("operating_state"), OPERATING_STATE, state_qos())?,
            servo_jp: Out::open(dp, name("servo_jp"), JOINT_STATE, command_qos())?,
            jaw_servo_jp: Out::open(dp, name("jaw/servo_jp"), JOINT_STATE, command_qos())?,
            state_command: Out::open(
                dp,
                name("state_command"),
                STRING_STAMPED,
                state_command_qos(),
            )?,
        })
    }

    /// The arm's command subscriptions have all matched ours: a goal or a state command sent
    /// now reaches it (one sent before is lost).
    pub fn commands_matched(&mut self) -> bool {
        self.servo_jp.matched() > 0
            && self.jaw_servo_jp.matched() > 0
            && self.state_command.matched() > 0
    }
}

/// The robot's end of one arm (a simulated dVRK): tells its state, takes commands.
pub struct RobotArm {
    pub measured_js: Out<JointState>,
    pub jaw_measured_js: Out<JointState>,
    pub operating_state: Out<OperatingState>,
    pub servo_jp: In<JointState>,
    pub jaw_servo_jp: In<JointState>,
    pub state_command: In<StringStamped>,
}

impl RobotArm {
    pub fn open(dp: &DomainParticipant, arm: &str) -> Result<Self, CrtkError> {
        let name = |n: &str| topic_name(arm, n);
        Ok(Self {
            measured_js: Out::open(dp, name("measured_js"), JOINT_STATE, measured_qos())?,
            jaw_measured_js: Out::open(dp, name("jaw/measured_js"), JOINT_STATE, measured_qos())?,
            operating_state: Out::open(dp, name("operating_state"), OPERATING_STATE, state_qos())?,
            servo_jp: In::open(dp, name("servo_jp"), JOINT_STATE, command_qos())?,
            jaw_servo_jp: In::open(dp, name("jaw/servo_jp"), JOINT_STATE, command_qos())?,
            state_command: In::open(
                dp,
                name("state_command"),
                STRING_STAMPED,
                state_command_qos(),
            )?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn names_are_ros_2s_on_dds() {
        assert_eq!(topic_name("PSM1", "jaw/servo_jp"), "rt/PSM1/jaw/servo_jp");
        let t = Time::from_secs_f64(12.25);
        assert_eq!((t.sec, t.nanosec), (12, 250_000_000));
        assert_eq!(t.as_secs_f64(), 12.25);
    }

    /// Both ends in one process on a domain of their own: they match, and a goal and a
    /// measurement cross.
    #[test]
    fn the_two_ends_match_and_a_goal_and_a_measurement_cross() {
        let dp = participant(201).unwrap();
        let mut ours = ControllerArm::open(&dp, "PSMT").unwrap();
        let mut robot = RobotArm::open(&dp, "PSMT").unwrap();
        let end = Instant::now() + Duration::from_secs(20);
        while !ours.commands_matched() {
            assert!(Instant::now() < end, "the command topics never matched");
            std::thread::sleep(Duration::from_millis(10));
        }
        ours.servo_jp
            .write(JointState::goal(&[0.1, 0.0, 0.12, 0.0, 0.0, 0.0], 3.5))
            .unwrap();
        robot
            .measured_js
            .write(JointState::goal(&[0.0; 6], 1.0))
            .unwrap();
        let (mut goal, mut measured) = (None, None);
        while goal.is_none() || measured.is_none() {
            assert!(Instant::now() < end, "nothing crossed");
            goal = goal.or_else(|| robot.servo_jp.take());
            measured = measured.or_else(|| ours.measured_js.take());
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(goal.unwrap().position[0], 0.1);
        assert_eq!(measured.unwrap().header.stamp.as_secs_f64(), 1.0);
    }
}
