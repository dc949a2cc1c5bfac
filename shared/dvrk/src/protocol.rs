//! The dVRK sawSocketStreamer UDP format (one JSON object per datagram, under 1024 bytes):
//! encoding and decoding for both sides, the arm (client) and the simulated robot (streamer).
//! Both directions go through serde_json. Encoding writes straight into a fixed datagram (no
//! allocation, `tests/encode_allocates_nothing.rs`); decoding refuses anything malformed,
//! oversized or unexpected with a reason, never panics.

use serde::{Deserialize, Serialize};

/// The streamer reads datagrams into a 1024-byte buffer and appends a NUL.
pub const MAX_DATAGRAM: usize = 1023;

pub type Datagram = heapless::String<1024>;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    #[error("datagram of {0} bytes exceeds the {MAX_DATAGRAM}-byte limit")]
    Oversized(usize),
    #[error("not a sawSocketStreamer message: {0}")]
    Malformed(String),
    #[error("well-formed but unexpected message: {0}")]
    Unexpected(String),
    #[error("{0} positions, expected {1}")]
    WrongLength(usize, usize),
    #[error("non-finite value in the message")]
    NotFinite,
    #[error("message marked invalid")]
    Invalid,
    #[error("message has no positions")]
    NoPositions,
}

/// A joint state as the streamer sends it (`measured_js`, `jaw/measured_js`); fields the stack
/// does not use are skipped.
#[derive(Debug, Deserialize)]
struct JointStateWire {
    #[serde(rename = "Position")]
    position: Option<heapless::Vec<f64, 8>>,
    #[serde(rename = "Velocity")]
    velocity: Option<heapless::Vec<f64, 8>>,
    #[serde(rename = "Timestamp")]
    timestamp: Option<f64>,
    #[serde(rename = "Valid")]
    valid: Option<bool>,
}

#[derive(Debug, Deserialize)]
struct GoalWire {
    #[serde(rename = "Goal")]
    goal: heapless::Vec<f64, 8>,
}

/// What the streamer sends the arm.
#[derive(Debug, Deserialize)]
enum FromRobotWire {
    #[serde(rename = "measured_js")]
    MeasuredJs(JointStateWire),
    #[serde(rename = "jaw/measured_js")]
    JawMeasuredJs(JointStateWire),
}

/// What the arm sends the streamer.
#[derive(Debug, Deserialize)]
enum ToRobotWire {
    #[serde(rename = "servo_jp")]
    ServoJp(GoalWire),
    #[serde(rename = "jaw/servo_jp")]
    JawServoJp(GoalWire),
    #[serde(rename = "hold")]
    Hold(serde::de::IgnoredAny),
}

/// A decoded measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measured {
    Joints {
        position: [f64; 6],
        velocity: [f64; 6],
        timestamp_s: f64,
    },
    Jaw {
        position: f64,
        timestamp_s: f64,
    },
}

/// A decoded command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    ServoJp([f64; 6]),
    JawServoJp(f64),
    Hold,
}

fn check_size(bytes: &[u8]) -> Result<(), ProtocolError> {
    if bytes.len() > MAX_DATAGRAM {
        return Err(ProtocolError::Oversized(bytes.len()));
    }
    Ok(())
}

fn finite(values: &[f64]) -> Result<(), ProtocolError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ProtocolError::NotFinite)
    }
}

/// JSON of another shape (an unknown message, a missing field) is unexpected; anything that is
/// not JSON at all is malformed. serde_json's own category tells them apart.
fn malformed(e: serde_json::Error) -> ProtocolError {
    match e.classify() {
        serde_json::error::Category::Data => ProtocolError::Unexpected(e.to_string()),
        _ => ProtocolError::Malformed(e.to_string()),
    }
}

/// Decodes a datagram from the streamer.
pub fn decode_measured(bytes: &[u8]) -> Result<Measured, ProtocolError> {
    check_size(bytes)?;
    let wire: FromRobotWire = serde_json::from_slice(bytes).map_err(malformed)?;
    let (js, jaw) = match wire {
        FromRobotWire::MeasuredJs(js) => (js, false),
        FromRobotWire::JawMeasuredJs(js) => (js, true),
    };
    if js.valid == Some(false) {
        return Err(ProtocolError::Invalid);
    }
    let position = js.position.ok_or(ProtocolError::NoPositions)?;
    finite(&position)?;
    let timestamp_s = js.timestamp.unwrap_or(0.0);
    if jaw {
        if position.len() != 1 {
            return Err(ProtocolError::WrongLength(position.len(), 1));
        }
        return Ok(Measured::Jaw {
            position: position[0],
            timestamp_s,
        });
    }
    let p: [f64; 6] = position
        .as_slice()
        .try_into()
        .map_err(|_| ProtocolError::WrongLength(position.len(), 6))?;
    let velocity = match js.velocity {
        Some(v) if v.len() == 6 => {
            finite(&v)?;
            v.as_slice().try_into().unwrap_or([0.0; 6])
        }
        _ => [0.0; 6],
    };
    Ok(Measured::Joints {
        position: p,
        velocity,
        timestamp_s,
    })
}

/// Decodes a datagram from the arm.
pub fn decode_command(bytes: &[u8]) -> Result<Command, ProtocolError> {
    check_size(bytes)?;
    let wire: ToRobotWire = serde_json::from_slice(bytes).map_err(malformed)?;
    match wire {
        ToRobotWire::ServoJp(g) => {
            finite(&g.goal)?;
            let goal: [f64; 6] = g
                .goal
                .as_slice()
                .try_into()
                .map_err(|_| ProtocolError::WrongLength(g.goal.len(), 6))?;
            Ok(Command::ServoJp(goal))
        }
        ToRobotWire::JawServoJp(g) => {
            finite(&g.goal)?;
            match g.goal.as_slice() {
                [jaw] => Ok(Command::JawServoJp(*jaw)),
                other => Err(ProtocolError::WrongLength(other.len(), 1)),
            }
        }
        ToRobotWire::Hold(_) => Ok(Command::Hold),
    }
}

/// serde_json's output appended to a datagram in place: no intermediate buffer, no allocation.
/// A message that does not fit is refused (`WriteZero`), never truncated.
struct DatagramWriter<'a>(&'a mut Datagram);

impl std::io::Write for DatagramWriter<'_> {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        // serde_json writes whole tokens of UTF-8 (these messages are ASCII).
        let text = core::str::from_utf8(bytes)
            .map_err(|_| std::io::Error::from(std::io::ErrorKind::InvalidData))?;
        self.0
            .push_str(text)
            .map_err(|_| std::io::Error::from(std::io::ErrorKind::WriteZero))?;
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Replaces `out` with `message` as one JSON object.
fn encode<T: Serialize>(message: &T, out: &mut Datagram) -> core::fmt::Result {
    out.clear();
    serde_json::to_writer(DatagramWriter(out), message).map_err(|_| core::fmt::Error)
}

#[derive(Serialize)]
struct GoalOut<'a> {
    #[serde(rename = "Goal")]
    goal: &'a [f64],
}

#[derive(Serialize)]
enum ToRobotOut<'a> {
    #[serde(rename = "servo_jp")]
    ServoJp(GoalOut<'a>),
    #[serde(rename = "jaw/servo_jp")]
    JawServoJp(GoalOut<'a>),
}

/// A joint state with the streamer's fields, in its order.
#[derive(Serialize)]
#[serde(rename_all = "PascalCase")]
struct JointStateOut<'a> {
    automatic_timestamp: bool,
    effort: Option<&'a [f64]>,
    name: &'a [&'a str],
    position: &'a [f64],
    timestamp: f64,
    valid: bool,
    velocity: Option<&'a [f64]>,
}

impl<'a> JointStateOut<'a> {
    /// A valid measurement stamped by the sender, as the streamer writes one.
    fn measured(
        name: &'a [&'a str],
        position: &'a [f64],
        velocity: Option<&'a [f64]>,
        timestamp: f64,
    ) -> Self {
        Self {
            automatic_timestamp: false,
            effort: None,
            name,
            position,
            timestamp,
            valid: true,
            velocity,
        }
    }
}

#[derive(Serialize)]
enum FromRobotOut<'a> {
    #[serde(rename = "measured_js")]
    MeasuredJs(JointStateOut<'a>),
    #[serde(rename = "jaw/measured_js")]
    JawMeasuredJs(JointStateOut<'a>),
}

/// `{"servo_jp":{"Goal":[q1,...,q6]}}`. Values must be finite (the safety layer guarantees it).
pub fn encode_servo_jp(goal: &[f64; 6], out: &mut Datagram) -> core::fmt::Result {
    encode(&ToRobotOut::ServoJp(GoalOut { goal }), out)
}

/// `{"jaw/servo_jp":{"Goal":[jaw]}}`.
pub fn encode_jaw_servo_jp(jaw: f64, out: &mut Datagram) -> core::fmt::Result {
    encode(&ToRobotOut::JawServoJp(GoalOut { goal: &[jaw] }), out)
}

const JOINT_NAMES: [&str; 6] = [
    "outer_yaw",
    "outer_pitch",
    "outer_insertion",
    "outer_roll",
    "outer_wrist_pitch",
    "outer_wrist_yaw",
];

/// `{"measured_js":{...}}` as the streamer sends it.
pub fn encode_measured_js(
    position: &[f64; 6],
    velocity: &[f64; 6],
    timestamp_s: f64,
    out: &mut Datagram,
) -> core::fmt::Result {
    let state = JointStateOut::measured(&JOINT_NAMES, position, Some(velocity), timestamp_s);
    encode(&FromRobotOut::MeasuredJs(state), out)
}

/// `{"jaw/measured_js":{...}}`.
pub fn encode_jaw_measured_js(
    position: f64,
    timestamp_s: f64,
    out: &mut Datagram,
) -> core::fmt::Result {
    let position = [position];
    let state = JointStateOut::measured(&["jaw"], &position, None, timestamp_s);
    encode(&FromRobotOut::JawMeasuredJs(state), out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact text the streamer's side reads (the format of `deploy/dvrk`'s streamer).
    #[test]
    fn datagrams_read_as_the_streamer_writes_them() {
        let mut d = Datagram::new();
        encode_servo_jp(&[0.1, -0.2, 0.15, 3.0, -1.0, 1e-17], &mut d).unwrap();
        assert_eq!(
            d.as_str(),
            r#"{"servo_jp":{"Goal":[0.1,-0.2,0.15,3.0,-1.0,1e-17]}}"#
        );
        encode_jaw_servo_jp(-0.349, &mut d).unwrap();
        assert_eq!(d.as_str(), r#"{"jaw/servo_jp":{"Goal":[-0.349]}}"#);
        encode_measured_js(&[0.0, 0.5, 0.1, 0.0, 0.0, 0.0], &[0.0; 6], 12.5, &mut d).unwrap();
        assert_eq!(
            d.as_str(),
            concat!(
                r#"{"measured_js":{"AutomaticTimestamp":false,"Effort":null,"Name":["outer_yaw","outer_pitch","outer_insertion","outer_roll","outer_wrist_pitch","outer_wrist_yaw"],"#,
                r#""Position":[0.0,0.5,0.1,0.0,0.0,0.0],"Timestamp":12.5,"Valid":true,"Velocity":[0.0,0.0,0.0,0.0,0.0,0.0]}}"#
            )
        );
        encode_jaw_measured_js(0.7, 0.0, &mut d).unwrap();
        assert_eq!(
            d.as_str(),
            r#"{"jaw/measured_js":{"AutomaticTimestamp":false,"Effort":null,"Name":["jaw"],"Position":[0.7],"Timestamp":0.0,"Valid":true,"Velocity":null}}"#
        );
    }

    #[test]
    fn commands_round_trip() {
        let mut d = Datagram::new();
        let goal = [0.1, -0.2, 0.123456789012345, 3.0, -1.0, 1e-17];
        encode_servo_jp(&goal, &mut d).unwrap();
        assert_eq!(decode_command(d.as_bytes()), Ok(Command::ServoJp(goal)));
        encode_jaw_servo_jp(-0.349, &mut d).unwrap();
        assert_eq!(
            decode_command(d.as_bytes()),
            Ok(Command::JawServoJp(-0.349))
        );
        assert_eq!(decode_command(br#"{"hold": ""}"#), Ok(Command::Hold));
    }

    #[test]
    fn measurements_round_trip_and_fit_a_datagram() {
        let mut d = Datagram::new();
        let p = [-1.588, 0.925025, 0.24, -4.53786, 1.39626, -1.39626];
        let v = [1.0 / 3.0; 6];
        encode_measured_js(&p, &v, 19.69, &mut d).unwrap();
        assert!(d.len() < MAX_DATAGRAM, "{}", d.len());
        assert_eq!(
            decode_measured(d.as_bytes()),
            Ok(Measured::Joints {
                position: p,
                velocity: v,
                timestamp_s: 19.69
            })
        );
        encode_jaw_measured_js(0.5, 2.0, &mut d).unwrap();
        assert_eq!(
            decode_measured(d.as_bytes()),
            Ok(Measured::Jaw {
                position: 0.5,
                timestamp_s: 2.0
            })
        );
    }

    #[test]
    fn the_streamers_own_example_decodes() {
        let msg = br#"{"measured_js":{"AutomaticTimestamp":false,"Effort":null,"Name":["a","b","c","d","e","f"],"Position":[0,0.1,0.12,0,0,0],"Timestamp":19.69,"Valid":true,"Velocity":null}}"#;
        assert!(matches!(decode_measured(msg), Ok(Measured::Joints { .. })));
    }

    #[test]
    fn bad_datagrams_are_refused_with_a_reason() {
        let cases: &[&[u8]] = &[
            b"",
            b"{",
            b"[1,2,3]",
            b"{\"measured_js\":{\"Position\":[1,2]}}",
            b"{\"measured_js\":{\"Position\":null}}",
            b"{\"measured_js\":{\"Position\":[1,2,3,4,5,6],\"Valid\":false}}",
            b"{\"setpoint_cp\":{}}",
            b"{\"measured_js\":{\"Position\":[1,2,3,4,5,6,7,8,9,10]}}",
            b"{\"measured_js\":{\"Position\":[1e999,0,0,0,0,0]}}",
            b"\xff\xfe garbage",
        ];
        for c in cases {
            assert!(
                decode_measured(c).is_err(),
                "{:?}",
                String::from_utf8_lossy(c)
            );
        }
        assert!(matches!(
            decode_measured(&[b' '; 2000]),
            Err(ProtocolError::Oversized(2000))
        ));
        assert!(decode_command(b"{\"servo_jp\":{\"Goal\":[1,2,3]}}").is_err());
        assert!(matches!(
            decode_command(b"{\"servo_cp\":{}}"),
            Err(ProtocolError::Unexpected(_))
        ));
    }
}
