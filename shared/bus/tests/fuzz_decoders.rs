//! Fuzzing of what a reader of the bus checks in a message another process wrote: the arm
//! command's validation, the frame header's, the `u32` codes of every enumeration and the
//! lengths of the fixed containers (a corrupt length, a string cut mid-character). A faulty or
//! hostile peer can write any bytes into shared memory (`PlainData`: every bit pattern is a
//! value), so the inputs are whole messages of random bytes as well as messages built near
//! the valid ones with odd numbers (NaN, infinite, huge, on a bound). Every input must give a
//! typed error or a value that keeps the rules the check states, never a panic. The short runs
//! are part of the suite; the `*_million` tests run 10^6 cases each, in release:
//! `cargo test --release -p bus --test fuzz_decoders -- --ignored --test-threads 1`.

use std::cell::RefCell;
use std::mem::{offset_of, size_of};

use bus::fixed::FixedStr;
use bus::ipc::PlainData;
use bus::messages::*;
use proptest::prelude::*;
use test_support::fuzz::{MILLION, config, from_bytes};

const SUITE_CASES: u32 = 2_000;

/// Random bytes for a whole `T`, with the u32 at each of `lengths` (a fixed container's length)
/// mostly set near its capacity so that both sound and corrupt lengths come up.
fn raw_bytes<T: PlainData>(lengths: &'static [(usize, u32)]) -> impl Strategy<Value = Vec<u8>> {
    let lens = prop::collection::vec(
        prop_oneof![3 => 0u32..12, 1 => 200u32..300, 1 => any::<u32>()],
        lengths.len(),
    );
    (prop::collection::vec(any::<u8>(), size_of::<T>()), lens).prop_map(move |(mut b, lens)| {
        for (&(offset, cap), len) in lengths.iter().zip(lens) {
            // Small values are taken as lengths up to a little past the capacity.
            let len = if len < 12 { len * cap.div_ceil(8) } else { len };
            b[offset..offset + 4].copy_from_slice(&len.to_ne_bytes());
        }
        b
    })
}

fn wild_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => test_support::fuzz::wild_f64(-0.2..0.2),
        // The table bounds' edges.
        1 => prop::sample::select(vec![0.085, -0.085, 0.075, -0.075]),
    ]
}

fn flag() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 0u32..2, 1 => 2u32..4, 1 => any::<u32>()]
}

fn code() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 0u32..12, 1 => any::<u32>()]
}

// ---------------------------------------------------------------------------------------------
// Arm commands

fn arm_action() -> impl Strategy<Value = ArmAction> {
    (
        flag(),
        prop::array::uniform6(wild_f64()),
        flag(),
        any::<bool>(),
    )
        .prop_map(|(active, v, grasp, hold)| ArmAction {
            active,
            x_m: v[0],
            y_m: v[1],
            theta_rad: v[2],
            // Holding (no displacement) is common in real commands.
            dx_m: if hold { 0.0 } else { v[3] },
            dy_m: if hold { 0.0 } else { v[4] },
            dtheta_rad: v[5],
            grasp,
            // A ShowMarker's height: as wild as the rest.
            z_m: v[3],
        })
}

fn arm_command() -> impl Strategy<Value = ArmCommand> {
    let built = (
        any::<u64>(),
        any::<u64>(),
        code(),
        arm_action(),
        arm_action(),
    )
        .prop_map(|(command_id, issued_ns, primitive, a, b)| ArmCommand {
            command_id,
            episode_id: 1,
            issued_ns,
            primitive,
            based_on_frame_seq: 0,
            actions: [a, b],
        });
    let raw = raw_bytes::<ArmCommand>(&[]).prop_map(|b| from_bytes::<ArmCommand>(&b));
    prop_oneof![4 => built, 1 => raw]
}

fn table_bounds() -> impl Strategy<Value = TableBounds> {
    let shipped = TableBounds {
        x_min: -0.085,
        x_max: 0.085,
        y_min: -0.075,
        y_max: 0.075,
    };
    let ordered =
        (-0.2f64..0.2, 0.0f64..0.3, -0.2f64..0.2, 0.0f64..0.3).prop_map(|(x, w, y, h)| {
            TableBounds {
                x_min: x,
                x_max: x + w,
                y_min: y,
                y_max: y + h,
            }
        });
    // Configuration validates the bounds; the rules must hold whatever they are.
    let wild = prop::array::uniform4(wild_f64()).prop_map(|b| TableBounds {
        x_min: b[0],
        x_max: b[1],
        y_min: b[2],
        y_max: b[3],
    });
    prop_oneof![3 => Just(shipped), 2 => ordered, 1 => wild]
}

/// A validated command names a known primitive, and each active arm's values are finite, its
/// flags 0 or 1, its grasp and release points inside the bounds; a refusal names what broke.
fn check_arm_command(c: &ArmCommand, bounds: &TableBounds) {
    let side_of = |s: ArmSide| &c.actions[s.code() as usize];
    match c.validate(bounds) {
        Ok(kind) => {
            assert_eq!(kind.code(), c.primitive);
            for a in &c.actions {
                assert!(a.active <= 1 && a.grasp <= 1);
                if a.active == 1 {
                    assert!(a.is_finite());
                    if kind == PrimitiveKind::ShowMarker {
                        let (low, high) = bus::messages::SHOW_MARKER_HEIGHT_M;
                        assert!((low..=high).contains(&a.z_m));
                    }
                    assert!(bounds.contains(a.x_m, a.y_m));
                    assert!(bounds.contains(a.x_m + a.dx_m, a.y_m + a.dy_m));
                }
            }
        }
        Err(CommandRejection::UnknownPrimitive { command_id, code }) => {
            assert_eq!((command_id, code), (c.command_id, c.primitive));
            assert!(PrimitiveKind::try_from(code).is_err());
        }
        Err(CommandRejection::NotFinite { command_id, side }) => {
            assert_eq!(command_id, c.command_id);
            let a = side_of(side);
            assert!(a.active == 1 && !a.is_finite());
        }
        Err(CommandRejection::BadFlag {
            command_id,
            side,
            flag,
            value,
        }) => {
            assert_eq!(command_id, c.command_id);
            let a = side_of(side);
            let held = if flag == "active" { a.active } else { a.grasp };
            assert!(value > 1 && value == held);
        }
        Err(CommandRejection::OutsideWorkspace {
            command_id, x, y, ..
        }) => {
            assert_eq!(command_id, c.command_id);
            assert!(!bounds.contains(x, y));
        }
        Err(CommandRejection::BadHeight {
            command_id,
            side,
            z_m,
        }) => {
            assert_eq!(command_id, c.command_id);
            assert_eq!(c.primitive, PrimitiveKind::ShowMarker.code());
            assert_eq!(z_m.to_bits(), side_of(side).z_m.to_bits());
            assert!(
                !(bus::messages::SHOW_MARKER_HEIGHT_M.0..=bus::messages::SHOW_MARKER_HEIGHT_M.1)
                    .contains(&z_m)
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Frames

/// A frame header as a camera process may have written it (pixels are not read by the checks).
#[derive(Debug, Clone)]
struct Header {
    seq: u64,
    capture_time_ns: u64,
    width: u32,
    height: u32,
    stride: u32,
    format: u32,
    origin: u32,
    data_len: u32,
    now_ns: u64,
    max_age_ns: u64,
    probe: (u32, u32),
}

fn header() -> impl Strategy<Value = Header> {
    let near =
        |v: u32| prop_oneof![6 => Just(v), 1 => v.saturating_sub(2)..(v + 2), 1 => any::<u32>()];
    let time = || prop_oneof![3 => 0u64..2_000_000_000, 1 => any::<u64>()];
    (
        (any::<u64>(), time(), near(FRAME_WIDTH), near(FRAME_HEIGHT)),
        (near(FRAME_WIDTH * FRAME_CHANNELS), near(1), near(2)),
        (near(FRAME_BYTES as u32), time(), time()),
        (
            prop_oneof![0u32..700, any::<u32>()],
            prop_oneof![0u32..500, any::<u32>()],
        ),
    )
        .prop_map(
            |((seq, capture_time_ns, width, height), (stride, format, origin), c, probe)| Header {
                seq,
                capture_time_ns,
                width,
                height,
                stride,
                format,
                origin,
                data_len: c.0,
                now_ns: c.1,
                max_age_ns: c.2,
                probe,
            },
        )
}

thread_local! {
    // 921,600 pixel bytes: one frame reused for every case.
    static FRAME: RefCell<Box<Frame>> = RefCell::new(Frame::boxed_blank());
}

/// The layout check passes exactly the 640x480 RGB8 header; the age check passes no frame older
/// than allowed; reading a pixel outside the image gives None.
fn check_frame(h: &Header) {
    FRAME.with(|f| {
        let f = &mut **f.borrow_mut();
        f.seq = h.seq;
        f.capture_time_ns = h.capture_time_ns;
        f.width = h.width;
        f.height = h.height;
        f.stride = h.stride;
        f.format = h.format;
        f.origin = h.origin;
        f.data_len = h.data_len;
        let sound = h.width == FRAME_WIDTH
            && h.height == FRAME_HEIGHT
            && h.stride == FRAME_WIDTH * FRAME_CHANNELS
            && PixelFormat::try_from(h.format) == Ok(PixelFormat::Rgb8)
            && h.data_len as usize == FRAME_BYTES;
        match f.validate_layout() {
            Ok(()) => assert!(sound),
            Err(e) => {
                assert!(!sound);
                let seq = match e {
                    FrameError::WrongSize { seq, .. }
                    | FrameError::WrongFormat { seq, .. }
                    | FrameError::WrongLength { seq, .. }
                    | FrameError::Stale { seq, .. } => seq,
                };
                assert_eq!(seq, h.seq);
                assert!(!matches!(e, FrameError::Stale { .. }));
            }
        }
        let fresh = h.now_ns.saturating_sub(h.capture_time_ns) <= h.max_age_ns;
        match f.validate(h.now_ns, h.max_age_ns) {
            Ok(()) => assert!(sound && fresh),
            Err(FrameError::Stale { age_ms, .. }) => {
                assert!(sound && !fresh && age_ms.is_finite() && age_ms >= 0.0)
            }
            Err(_) => assert!(!sound),
        }
        let (x, y) = h.probe;
        let inside = x < FRAME_WIDTH && y < FRAME_HEIGHT;
        assert_eq!(f.rgb(x, y).is_some(), inside);
    });
}

// ---------------------------------------------------------------------------------------------
// Enumeration codes

/// A code decodes to the variant that has it, or to an error carrying it when none has it.
macro_rules! check_codes {
    ($code:expr; $($enum:ty),+ $(,)?) => {{
        let code: u32 = $code;
        $(
            let known = <$enum>::ALL.iter().find(|v| v.code() == code);
            match <$enum>::try_from(code) {
                Ok(v) => assert_eq!(Some(&v), known),
                Err(e) => {
                    assert!(known.is_none());
                    assert_eq!(e.code, code);
                    assert!(e.to_string().contains(&code.to_string()));
                }
            }
        )+
    }};
}

fn check_enum_codes(code: u32) {
    check_codes!(code;
        PrimitiveKind, ArmSide, ArmStatus, FaultKind, PixelFormat, FrameOrigin, KeypointKind,
        FrameSelectorKind, ImageRefKind, PerceptionStatus, Stage,
    );
}

// ---------------------------------------------------------------------------------------------
// Fixed containers in whole messages

const CABLE_LEN: usize = offset_of!(CableState, nodes);
const FAULT_REASON: usize = offset_of!(ArmState, fault_reason);
const REJECTION_REASON: usize = offset_of!(ArmState, rejection_reason);
const RESPONSE_REFINEMENTS: usize = offset_of!(PerceptionResponse, refinements);
const RESPONSE_DENSITY: usize = offset_of!(PerceptionResponse, density);
const RESPONSE_ERROR: usize = offset_of!(PerceptionResponse, error);
const REQUEST_COMPARISONS: usize = offset_of!(PerceptionRequest, comparisons);
const REQUEST_KEYFRAMES: usize = offset_of!(PerceptionRequest, known_keyframes);

fn stored_len(bytes: &[u8], offset: usize) -> usize {
    u32::from_ne_bytes(bytes[offset..offset + 4].try_into().unwrap()) as usize
}

/// A fixed vector reads no more than its capacity and says when its length is corrupt.
fn check_vec<T: Copy + iceoryx2::prelude::ZeroCopySend, const N: usize>(
    v: &bus::fixed::FixedVec<T, N>,
    stored: usize,
) {
    assert_eq!(v.len(), stored.min(N));
    assert_eq!(v.as_slice().len(), v.len());
    assert_eq!(v.iter().count(), v.len());
    assert_eq!(v.length_is_corrupt(), stored > N);
    assert_eq!(v.is_empty(), v.as_slice().is_empty());
}

/// A fixed string shows the longest valid UTF-8 prefix of its used bytes, never more.
fn check_str<const N: usize>(s: &FixedStr<N>, bytes: &[u8], offset: usize) {
    let used = &bytes[offset + 4..offset + 4 + stored_len(bytes, offset).min(N)];
    let want = match std::str::from_utf8(used) {
        Ok(t) => t,
        Err(e) => std::str::from_utf8(&used[..e.valid_up_to()]).unwrap(),
    };
    assert_eq!(s.as_str(), want);
    assert_eq!(s.is_empty(), want.is_empty());
    assert_eq!(format!("{s:?}"), format!("{want:?}"));
}

#[derive(Debug, Clone)]
enum RawMessage {
    Cable(Vec<u8>),
    State(Vec<u8>),
    Response(Vec<u8>),
    Request(Vec<u8>),
}

fn raw_message() -> impl Strategy<Value = RawMessage> {
    prop_oneof![
        raw_bytes::<CableState>(&[(CABLE_LEN, CABLE_MAX_NODES as u32)]).prop_map(RawMessage::Cable),
        raw_bytes::<ArmState>(&[(FAULT_REASON, 128), (REJECTION_REASON, 128)])
            .prop_map(RawMessage::State),
        raw_bytes::<PerceptionResponse>(&[
            (RESPONSE_REFINEMENTS, MAX_REFINEMENTS as u32),
            (RESPONSE_DENSITY, MAX_DENSITY_COMPARISONS as u32),
            (RESPONSE_ERROR, 128),
        ])
        .prop_map(RawMessage::Response),
        raw_bytes::<PerceptionRequest>(&[
            (REQUEST_COMPARISONS, MAX_DENSITY_COMPARISONS as u32),
            (REQUEST_KEYFRAMES, MAX_KEYFRAMES as u32),
        ])
        .prop_map(RawMessage::Request),
    ]
}

fn check_raw_message(m: &RawMessage) {
    match m {
        RawMessage::Cable(b) => {
            let c: CableState = from_bytes(b);
            check_vec(&c.nodes, stored_len(b, CABLE_LEN));
            assert_eq!(c.nodes.to_heapless().len(), c.nodes.len());
        }
        RawMessage::State(b) => {
            let s: ArmState = from_bytes(b);
            check_str(&s.fault_reason, b, FAULT_REASON);
            check_str(&s.rejection_reason, b, REJECTION_REASON);
            check_enum_codes(s.status);
            check_enum_codes(s.fault_kind);
        }
        RawMessage::Response(b) => {
            let r: PerceptionResponse = from_bytes(b);
            check_vec(&r.refinements, stored_len(b, RESPONSE_REFINEMENTS));
            check_vec(&r.density, stored_len(b, RESPONSE_DENSITY));
            check_str(&r.error, b, RESPONSE_ERROR);
            check_enum_codes(r.status);
        }
        RawMessage::Request(b) => {
            let r: PerceptionRequest = from_bytes(b);
            check_vec(&r.comparisons, stored_len(b, REQUEST_COMPARISONS));
            check_vec(&r.known_keyframes, stored_len(b, REQUEST_KEYFRAMES));
            check_enum_codes(r.frame.kind);
        }
    }
}

/// Every code a peer is likely to write, checked once (the random runs cover the rest).
#[test]
fn every_small_code_decodes_or_is_refused() {
    for code in 0..=4096 {
        check_enum_codes(code);
    }
    for code in [u32::MAX, u32::MAX - 1, 1 << 31, i32::MAX as u32] {
        check_enum_codes(code);
    }
}

// ---------------------------------------------------------------------------------------------
// The runs

proptest! {
    #![proptest_config(config(SUITE_CASES))]

    #[test]
    fn arm_commands(c in arm_command(), bounds in table_bounds()) {
        check_arm_command(&c, &bounds);
    }

    #[test]
    fn frame_headers(h in header()) {
        check_frame(&h);
    }

    #[test]
    fn enum_codes(code in any::<u32>()) {
        check_enum_codes(code);
    }

    #[test]
    fn raw_messages(m in raw_message()) {
        check_raw_message(&m);
    }
}

proptest! {
    #![proptest_config(config(MILLION))]

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn arm_commands_million(c in arm_command(), bounds in table_bounds()) {
        check_arm_command(&c, &bounds);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn frame_headers_million(h in header()) {
        check_frame(&h);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn enum_codes_million(code in any::<u32>()) {
        check_enum_codes(code);
    }

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn raw_messages_million(m in raw_message()) {
        check_raw_message(&m);
    }
}
