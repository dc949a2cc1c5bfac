//! Fuzzing of what the dVRK link takes from outside: the sawSocketStreamer datagrams
//! (`decode_measured`, `decode_command`), the measurement plausibility check and the streamer
//! address of the configuration. Every input must give a typed error or a value that keeps the
//! decoder's own promises (finite, in range), never a panic. Inputs are random bytes, datagrams
//! built from the protocol's own field names with odd values, and valid datagrams mutated
//! (truncated, bit-flipped, a number replaced). The short runs are part of the suite; the
//! `*_million` tests run 10^6 cases each, in release:
//! `cargo test --release -p dvrk --test fuzz_decoders -- --ignored --test-threads 1`.

use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};

use dvrk::kinematics::{JAW_LIMITS, JAW_VELOCITY_LIMIT, JOINT_LIMITS, Joints, VELOCITY_LIMITS};
use dvrk::link::{
    MEASURED_JAW_TOLERANCE, MEASURED_LIMIT_TOLERANCE, Plausibility, SLACK_S, StreamerAddr,
    StreamerAddrError, VELOCITY_MARGIN,
};
use dvrk::protocol::{
    Command, Datagram, MAX_DATAGRAM, Measured, ProtocolError, decode_command, decode_measured,
    encode_jaw_measured_js, encode_jaw_servo_jp, encode_measured_js, encode_servo_jp,
};
use proptest::prelude::*;
use test_support::fuzz::{MILLION, Mutation, apply, config, wild_f64};

const SUITE_CASES: u32 = 2_000;

// ---------------------------------------------------------------------------------------------
// Values

/// A JSON number token, or something standing where one should.
fn number_token() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (-4.0f64..4.0).prop_map(|v| format!("{v}")),
        2 => any::<f64>()
            .prop_filter("JSON has no NaN", |v| v.is_finite())
            .prop_map(|v| format!("{v:e}")),
        1 => any::<i64>().prop_map(|v| v.to_string()),
        1 => any::<u64>().prop_map(|v| v.to_string()),
        1 => "-?[0-9]{1,40}(\\.[0-9]{0,30})?([eE][+-]?[0-9]{1,5})?",
        2 => prop::sample::select(vec![
            "1e999", "-1e999", "1e-999", "1.7976931348623157e308", "1.8e308", "-1.8e308",
            "4.9e-324", "2e-324", "-0", "-0.0", "0e0", "NaN", "nan", "Infinity", "-Infinity",
            "inf", "1.", ".5", "-", "+1", "1e", "1e+", "01", "0x10", "1_0", "\"1.0\"", "null",
            "true", "[]", "{}", "123456789012345678901234567890",
            "18446744073709551616", "-9223372036854775809",
        ])
        .prop_map(str::to_string),
    ]
}

/// Any JSON-ish value, nested a little.
fn json_value() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        4 => number_token(),
        1 => Just("null".to_string()),
        1 => any::<bool>().prop_map(|b| b.to_string()),
        1 => "[ -~]{0,12}".prop_map(|s| serde_json::to_string(&s).unwrap()),
        1 => any::<String>().prop_map(|s| serde_json::to_string(&s).unwrap()),
    ];
    leaf.prop_recursive(3, 24, 10, |inner| {
        prop_oneof![
            3 => prop::collection::vec(inner.clone(), 0..10)
                .prop_map(|v| format!("[{}]", v.join(","))),
            1 => prop::collection::vec(("[A-Za-z_/]{0,10}", inner), 0..4).prop_map(|v| {
                let fields: Vec<String> = v.iter().map(|(k, x)| format!("{k:?}:{x}")).collect();
                format!("{{{}}}", fields.join(","))
            }),
        ]
    })
}

/// A list of numbers as the streamer writes positions (mostly 0 to 9 long, sometimes 6 or 1
/// exactly, the lengths the decoder takes).
fn number_list() -> impl Strategy<Value = String> {
    let len = prop_oneof![2 => Just(6usize), 1 => Just(1usize), 2 => 0usize..10];
    len.prop_flat_map(|n| prop::collection::vec(number_token(), n))
        .prop_map(|v| format!("[{}]", v.join(",")))
}

/// A datagram built from the protocol's own message and field names, values random.
fn built_datagram() -> impl Strategy<Value = Vec<u8>> {
    let message = prop_oneof![
        4 => prop::sample::select(vec![
            "measured_js", "jaw/measured_js", "servo_jp", "jaw/servo_jp", "hold",
        ])
        .prop_map(str::to_string),
        1 => "[a-z/_]{0,14}",
    ];
    let key = prop_oneof![
        6 => prop::sample::select(vec![
            "Position", "Velocity", "Timestamp", "Valid", "Goal", "Name", "Effort",
            "AutomaticTimestamp", "position", "Position ",
        ])
        .prop_map(str::to_string),
        1 => "[A-Za-z]{0,10}",
    ];
    let value = prop_oneof![
        4 => number_list(),
        2 => number_token(),
        1 => any::<bool>().prop_map(|b| b.to_string()),
        1 => json_value(),
    ];
    let body = prop_oneof![
        6 => prop::collection::vec((key, value), 0..8).prop_map(|fields| {
            let f: Vec<String> = fields.iter().map(|(k, v)| format!("{k:?}:{v}")).collect();
            format!("{{{}}}", f.join(","))
        }),
        1 => json_value(),
    ];
    let shape = prop_oneof![
        8 => Just(0u8), // {"message": body}
        1 => Just(1u8), // two messages in one object
        1 => Just(2u8), // a bare body
    ];
    (message, body, shape, "[ \t\r\n]{0,2}").prop_map(|(m, body, shape, ws)| {
        match shape {
            0 => format!("{ws}{{{m:?}:{body}}}{ws}"),
            1 => format!("{{{m:?}:{body},\"hold\":{body}}}"),
            _ => body,
        }
        .into_bytes()
    })
}

/// A valid datagram of each kind, from the encoders, with random (finite) values.
fn valid_datagram() -> impl Strategy<Value = Vec<u8>> {
    let finite = || prop::num::f64::NORMAL | prop::num::f64::ZERO | prop::num::f64::SUBNORMAL;
    let six = || prop::array::uniform6(prop_oneof![3 => -4.0f64..4.0, 1 => finite()]);
    (0u8..4, six(), six(), finite(), finite()).prop_filter_map(
        "does not fit a datagram",
        |(kind, p, v, x, t)| {
            let mut d = Datagram::new();
            match kind {
                0 => encode_measured_js(&p, &v, t, &mut d),
                1 => encode_jaw_measured_js(x, t, &mut d),
                2 => encode_servo_jp(&p, &mut d),
                _ => encode_jaw_servo_jp(x, &mut d),
            }
            .ok()?;
            Some(d.as_bytes().to_vec())
        },
    )
}

// ---------------------------------------------------------------------------------------------
// Mutations

fn mutation() -> impl Strategy<Value = Mutation> {
    let interesting = prop::sample::select(b"{}[]\",:-.0e\\ \x00\xff".to_vec());
    prop_oneof![
        1 => any::<usize>().prop_map(Mutation::Truncate),
        2 => (any::<usize>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        1 => (any::<usize>(), prop_oneof![any::<u8>(), interesting.clone()])
            .prop_map(|(i, b)| Mutation::SetByte(i, b)),
        1 => (any::<usize>(), prop_oneof![any::<u8>(), interesting])
            .prop_map(|(i, b)| Mutation::Insert(i, vec![b])),
        1 => (any::<usize>(), 1usize..16).prop_map(|(i, n)| Mutation::Delete(i, n)),
        1 => (any::<usize>(), 1usize..32).prop_map(|(i, n)| Mutation::Duplicate(i, n)),
        3 => (any::<usize>(), number_token()).prop_map(|(i, t)| Mutation::ReplaceNumber(i, t)),
    ]
}

fn mutated(base: impl Strategy<Value = Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    (base, prop::collection::vec(mutation(), 1..4)).prop_map(|(mut bytes, ms)| {
        for m in &ms {
            apply(&mut bytes, m);
        }
        bytes
    })
}

/// Every kind of datagram input, the deep ones most often.
fn datagram_input() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..1100),
        1 => prop::collection::vec(any::<u8>(), 1000..1100),
        3 => built_datagram(),
        2 => valid_datagram(),
        4 => mutated(valid_datagram()),
        2 => mutated(built_datagram()),
    ]
}

// ---------------------------------------------------------------------------------------------
// Properties

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn check_size_errors(bytes: &[u8], e: &ProtocolError) {
    match e {
        ProtocolError::Oversized(n) => assert!(*n == bytes.len() && *n > MAX_DATAGRAM),
        _ => assert!(
            bytes.len() <= MAX_DATAGRAM,
            "an oversized datagram was read: {e:?}"
        ),
    }
}

fn check_measured(bytes: &[u8]) {
    match decode_measured(bytes) {
        Ok(Measured::Joints {
            position,
            velocity,
            timestamp_s,
        }) => {
            assert!(bytes.len() <= MAX_DATAGRAM);
            assert!(all_finite(&position) && all_finite(&velocity) && timestamp_s.is_finite());
        }
        Ok(Measured::Jaw {
            position,
            timestamp_s,
        }) => {
            assert!(bytes.len() <= MAX_DATAGRAM);
            assert!(position.is_finite() && timestamp_s.is_finite());
        }
        Err(e) => check_size_errors(bytes, &e),
    }
}

fn check_command(bytes: &[u8]) {
    match decode_command(bytes) {
        Ok(Command::ServoJp(goal)) => {
            assert!(bytes.len() <= MAX_DATAGRAM);
            assert!(all_finite(&goal));
        }
        Ok(Command::JawServoJp(jaw)) => {
            assert!(bytes.len() <= MAX_DATAGRAM);
            assert!(jaw.is_finite());
        }
        Ok(Command::Hold) => assert!(bytes.len() <= MAX_DATAGRAM),
        Err(e) => check_size_errors(bytes, &e),
    }
}

/// What the encoders write, the decoders read back exactly.
fn check_round_trip(kind: u8, p: [f64; 6], v: [f64; 6], x: f64, t: f64) {
    let mut d = Datagram::new();
    match kind {
        0 => {
            encode_measured_js(&p, &v, t, &mut d).unwrap();
            let want = Measured::Joints {
                position: p,
                velocity: v,
                timestamp_s: t,
            };
            assert_eq!(decode_measured(d.as_bytes()), Ok(want));
        }
        1 => {
            encode_jaw_measured_js(x, t, &mut d).unwrap();
            let want = Measured::Jaw {
                position: x,
                timestamp_s: t,
            };
            assert_eq!(decode_measured(d.as_bytes()), Ok(want));
        }
        2 => {
            encode_servo_jp(&p, &mut d).unwrap();
            assert_eq!(decode_command(d.as_bytes()), Ok(Command::ServoJp(p)));
        }
        _ => {
            encode_jaw_servo_jp(x, &mut d).unwrap();
            assert_eq!(decode_command(d.as_bytes()), Ok(Command::JawServoJp(x)));
        }
    }
}

fn round_trip_input() -> impl Strategy<Value = (u8, [f64; 6], [f64; 6], f64, f64)> {
    let finite = || {
        prop_oneof![
            3 => -4.0f64..4.0,
            1 => prop::num::f64::NORMAL | prop::num::f64::ZERO | prop::num::f64::SUBNORMAL,
        ]
    };
    (
        0u8..4,
        prop::array::uniform6(finite()),
        prop::array::uniform6(finite()),
        finite(),
        finite(),
    )
}

/// A measurement sequence: joints (mostly near or past the limits), jaw, and the time since the
/// previous one (sometimes backwards, sometimes huge).
type MeasurementStep = (Joints, f64, u64, bool);

fn measurement_sequence() -> impl Strategy<Value = Vec<MeasurementStep>> {
    let joint = |j: usize| {
        let (lo, hi) = JOINT_LIMITS[j];
        let tol = MEASURED_LIMIT_TOLERANCE[j];
        prop_oneof![
            6 => (lo - 2.0 * tol)..(hi + 2.0 * tol),
            1 => Just(lo - tol),
            1 => Just(hi + tol),
            1 => wild_f64(-4.0..4.0),
        ]
    };
    let joints = (joint(0), joint(1), joint(2), joint(3), joint(4), joint(5))
        .prop_map(|(a, b, c, d, e, f)| [a, b, c, d, e, f]);
    let (lo, hi) = JAW_LIMITS;
    let jaw = prop_oneof![
        6 => (lo - 0.2)..(hi + 0.2),
        1 => wild_f64(-4.0..4.0),
    ];
    let dt = prop_oneof![
        4 => 0u64..50_000_000,
        1 => Just(0u64),
        1 => any::<u64>(),
    ];
    prop::collection::vec((joints, jaw, dt, any::<bool>()), 1..12)
}

fn allowed_step(limit: f64, dt_s: f64) -> f64 {
    limit * VELOCITY_MARGIN * (dt_s + SLACK_S)
}

/// Taken measurements lie within the limits (plus tolerance) and move no faster than the
/// margin allows from the last one taken; `forget` drops the reference.
fn check_plausibility(steps: &[MeasurementStep]) {
    let mut p = Plausibility::default();
    let mut now: u64 = 0;
    let mut joints_ref: Option<(Joints, u64)> = None;
    let mut jaw_ref: Option<(f64, u64)> = None;
    for &(q, jaw, dt, forget) in steps {
        // Time as the arm reads it may jump (a u64 of nanoseconds, wrapping here on purpose:
        // a clock that goes backwards is judged like no time passing).
        now = now.wrapping_add(dt);
        if forget {
            p.forget();
            joints_ref = None;
            jaw_ref = None;
        }
        if p.joints(&q, now as f64 * 1e-9, now).is_ok() {
            for j in 0..6 {
                let (lo, hi) = JOINT_LIMITS[j];
                let tol = MEASURED_LIMIT_TOLERANCE[j];
                assert!(
                    q[j] >= lo - tol && q[j] <= hi + tol,
                    "joint {j} at {}",
                    q[j]
                );
            }
            if let Some((prev, at)) = joints_ref {
                let dt_s = now.saturating_sub(at) as f64 * 1e-9;
                for j in 0..6 {
                    assert!((q[j] - prev[j]).abs() <= allowed_step(VELOCITY_LIMITS[j], dt_s));
                }
            }
            joints_ref = Some((q, now));
        }
        if p.jaw(jaw, now as f64 * 1e-9, now).is_ok() {
            let (lo, hi) = JAW_LIMITS;
            assert!(jaw >= lo - MEASURED_JAW_TOLERANCE && jaw <= hi + MEASURED_JAW_TOLERANCE);
            if let Some((prev, at)) = jaw_ref {
                let dt_s = now.saturating_sub(at) as f64 * 1e-9;
                assert!((jaw - prev).abs() <= allowed_step(JAW_VELOCITY_LIMIT, dt_s));
            }
            jaw_ref = Some((jaw, now));
        }
    }
}

/// Address text: well-formed addresses, mutated ones, and random text.
fn address_text() -> impl Strategy<Value = String> {
    let ip = prop_oneof![
        3 => any::<[u8; 4]>().prop_map(|o| IpAddr::V4(Ipv4Addr::from(o))),
        1 => any::<[u16; 8]>().prop_map(|s| IpAddr::V6(Ipv6Addr::from(s))),
        1 => prop::sample::select(vec![
            IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            IpAddr::V6(Ipv6Addr::UNSPECIFIED),
            IpAddr::V4(Ipv4Addr::LOCALHOST),
            IpAddr::V6(Ipv6Addr::LOCALHOST),
            IpAddr::V6(Ipv4Addr::LOCALHOST.to_ipv6_mapped()),
        ]),
    ];
    let port = prop_oneof![Just(None), Just(Some(0u16)), any::<u16>().prop_map(Some)];
    let written = (ip, port).prop_map(|(ip, port)| match port {
        Some(p) => SocketAddr::new(ip, p).to_string(),
        None => ip.to_string(),
    });
    prop_oneof![
        3 => written.clone(),
        3 => mutated(written.prop_map(String::into_bytes))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => "[0-9a-fA-F:.\\[\\]%]{0,48}",
        1 => any::<String>(),
    ]
}

/// A parsed address names one sender: no wildcard, no port 0, and it reads back as written.
fn check_streamer_addr(text: &str) {
    match text.parse::<StreamerAddr>() {
        Ok(a) => {
            assert!(!a.ip.is_unspecified());
            assert_ne!(a.port, Some(0));
            match a.port {
                Some(port) => {
                    // An IPv6 scope id (`%1`) is not kept: the address and port are.
                    let written: SocketAddr = text.parse().unwrap();
                    assert_eq!((written.ip(), written.port()), (a.ip, port));
                    assert!(a.matches(SocketAddr::new(a.ip, port)));
                    assert_eq!(a.bind_address(), SocketAddr::new(a.ip, port));
                }
                None => {
                    assert_eq!(text.parse::<IpAddr>(), Ok(a.ip));
                    assert!(a.matches(SocketAddr::new(a.ip, 1)));
                }
            }
            let _ = a.to_string();
        }
        Err(StreamerAddrError::Malformed) => {
            assert!(text.parse::<SocketAddr>().is_err() && text.parse::<IpAddr>().is_err());
        }
        Err(StreamerAddrError::Wildcard) | Err(StreamerAddrError::PortZero) => {}
    }
}

// ---------------------------------------------------------------------------------------------
// The runs

proptest! {
    #![proptest_config(config(SUITE_CASES))]

    #[test]
    fn measured_datagrams(bytes in datagram_input()) {
        check_measured(&bytes);
    }

    #[test]
    fn command_datagrams(bytes in datagram_input()) {
        check_command(&bytes);
    }

    #[test]
    fn datagrams_round_trip((kind, p, v, x, t) in round_trip_input()) {
        check_round_trip(kind, p, v, x, t);
    }

    #[test]
    fn measurements_judged(steps in measurement_sequence()) {
        check_plausibility(&steps);
    }

    #[test]
    fn streamer_addresses(text in address_text()) {
        check_streamer_addr(&text);
    }
}

proptest! {
    #![proptest_config(config(MILLION))]

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn measured_datagrams_million(bytes in datagram_input()) {
        check_measured(&bytes);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn command_datagrams_million(bytes in datagram_input()) {
        check_command(&bytes);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn datagrams_round_trip_million((kind, p, v, x, t) in round_trip_input()) {
        check_round_trip(kind, p, v, x, t);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn measurements_judged_million(steps in measurement_sequence()) {
        check_plausibility(&steps);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn streamer_addresses_million(text in address_text()) {
        check_streamer_addr(&text);
    }
}
