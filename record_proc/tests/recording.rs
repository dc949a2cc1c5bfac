//! The recorder fed plain messages, its file read back with the `mcap` crate's reader: every
//! channel has its schema, counts match, times go forward per channel, the frames decode to
//! the very pixels recorded.

use std::collections::BTreeMap;

use bus::messages::{
    ArmCommand, ArmState, CableNode, CableState, Frame, FrameOrigin, PerceptionAnswer,
    PerceptionStatus, PrimitiveKind,
};
use foxglove::Decode;
use foxglove::messages::CompressedImage;
use mcap::read::Options;
use record_proc::{Recorder, UnixClock, topics};
use stack_config::StackConfig;

fn frame(seq: u64, capture_ns: u64) -> Box<Frame> {
    let mut f = Frame::boxed_blank();
    f.set_header(seq, capture_ns, FrameOrigin::Simulated);
    for (i, p) in f.pixels.iter_mut().enumerate() {
        *p = ((i as u64 * 7 + seq * 13) % 256) as u8;
    }
    f
}

fn png_pixels(png: &[u8]) -> Vec<u8> {
    let decoder = png::Decoder::new(std::io::Cursor::new(png));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    buf
}

struct Read {
    /// topic -> (schema name, schema encoding, message encoding)
    channels: BTreeMap<String, (String, String, String)>,
    /// topic -> log times in file order
    times: BTreeMap<String, Vec<u64>>,
    /// topic -> payloads
    data: BTreeMap<String, Vec<Vec<u8>>>,
}

fn read_back(bytes: &[u8], options: enumset::EnumSet<Options>) -> (Read, Option<String>) {
    let mut read = Read {
        channels: BTreeMap::new(),
        times: BTreeMap::new(),
        data: BTreeMap::new(),
    };
    let mut error = None;
    for m in mcap::MessageStream::new_with_options(bytes, options).unwrap() {
        match m {
            Ok(m) => {
                let schema = m
                    .channel
                    .schema
                    .as_ref()
                    .expect("every channel has a schema");
                read.channels.insert(
                    m.channel.topic.clone(),
                    (
                        schema.name.clone(),
                        schema.encoding.clone(),
                        m.channel.message_encoding.clone(),
                    ),
                );
                read.times
                    .entry(m.channel.topic.clone())
                    .or_default()
                    .push(m.log_time);
                read.data
                    .entry(m.channel.topic.clone())
                    .or_default()
                    .push(m.data.into_owned());
            }
            Err(e) => {
                error = Some(e.to_string());
                break;
            }
        }
    }
    (read, error)
}

#[test]
fn a_recording_reads_back_with_schemas_counts_ordered_times_and_exact_frames() {
    let tmp = tempfile::Builder::new()
        .prefix("readback")
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    let config = StackConfig::defaults().unwrap();
    let mut rc = config.record.clone();
    rc.image_rate_hz = 5.0;
    let mut rec = Recorder::open(
        &dir.join("episode.mcap"),
        &rc,
        &config.calibration,
        UnixClock::with_offset(1_700_000_000_000_000_000),
    )
    .unwrap();

    let mut answered = vec![];
    for seq in 1..=30u64 {
        let capture = seq * 33_333_333;
        let f = frame(seq, capture);
        rec.frame(&f);
        // Ten states per frame, as arm_proc's 100 Hz against the camera's 30.
        for k in 0..3 {
            let mut s = ArmState {
                seq: seq * 3 + k,
                time_ns: capture + k * 10_000_000,
                ..Default::default()
            };
            s.arms[0].valid = 1;
            s.arms[0].tip_rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
            rec.state(&s);
        }
        if seq % 10 == 5 {
            let mut a = PerceptionAnswer::default();
            a.response.status = PerceptionStatus::Ok.code();
            a.response.frame_seq = seq;
            a.response.frame_capture_ns = capture;
            a.answered_ns = capture + 5_000_000;
            rec.answer(&a);
            // Asked twice about one frame: the frame is written once.
            rec.answer(&a);
            answered.push(f);
            let c = ArmCommand {
                command_id: seq,
                issued_ns: capture + 6_000_000,
                primitive: PrimitiveKind::NodeDeletion.code(),
                based_on_frame_seq: seq,
                ..Default::default()
            };
            rec.command(&c);
        }
        let mut cable = CableState {
            seq,
            published_ns: capture,
            radius_m: 0.002,
            ..Default::default()
        };
        for i in 0..10 {
            cable
                .nodes
                .push(CableNode {
                    position: [i as f32 * 0.01, 0.0, 0.002],
                })
                .unwrap();
        }
        rec.cable(&cable);
    }
    // An answer about a frame long gone from the hold is counted, not invented.
    let mut late = PerceptionAnswer::default();
    late.response.status = PerceptionStatus::Ok.code();
    late.response.frame_seq = 999;
    late.response.frame_capture_ns = 1;
    rec.answer(&late);
    let path = rec.path().to_path_buf();
    let stats = rec.close().unwrap();

    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("closed: a summary");
    assert!(!summary.chunk_indexes.is_empty());
    let (read, error) = read_back(&bytes, enumset::EnumSet::empty());
    assert_eq!(error, None);

    let count = |t: &str| read.data.get(t).map_or(0, |v| v.len() as u64);
    assert_eq!(count(topics::IMAGE), stats.frames.written);
    assert_eq!(stats.frames.received, 30);
    assert_eq!(
        stats.frames.written + stats.frames.thinned,
        stats.frames.received
    );
    assert!(
        (5..=7).contains(&stats.frames.written),
        "1 s of frames at 5 Hz: {}",
        stats.frames.written
    );
    assert_eq!(count(topics::PERCEIVED), 3);
    assert_eq!(stats.perceived_frames_missed, 1);
    assert_eq!(count(topics::PERCEPTION), 7);
    assert_eq!(count(topics::PERCEPTION_ANNOTATIONS), 7);
    assert_eq!(count(topics::COMMANDS), 3);
    assert_eq!(count(topics::DECISIONS), 3);
    assert_eq!(count(topics::COMMAND_ANNOTATIONS), 3);
    assert_eq!(count(topics::ARM_STATE), 90);
    assert_eq!(count(topics::TF), 90);
    assert_eq!(stats.states.dropped, 0);
    assert_eq!(count(topics::CABLE), stats.cable.written);
    assert_eq!(stats.cable.written + stats.cable.thinned, 30);

    for (topic, want) in [
        (topics::IMAGE, "foxglove.CompressedImage"),
        (topics::PERCEIVED, "foxglove.CompressedImage"),
        (topics::PERCEPTION_ANNOTATIONS, "foxglove.ImageAnnotations"),
        (topics::COMMAND_ANNOTATIONS, "foxglove.ImageAnnotations"),
        (topics::DECISIONS, "foxglove.Log"),
        (topics::TF, "foxglove.FrameTransforms"),
        (topics::CABLE, "foxglove.SceneUpdate"),
    ] {
        let (name, encoding, msg) = &read.channels[topic];
        assert_eq!(
            (name.as_str(), encoding.as_str(), msg.as_str()),
            (want, "protobuf", "protobuf"),
            "{topic}"
        );
    }
    for topic in [topics::ARM_STATE, topics::COMMANDS, topics::PERCEPTION] {
        let (_, encoding, msg) = &read.channels[topic];
        assert_eq!((encoding.as_str(), msg.as_str()), ("jsonschema", "json"));
    }
    for (topic, times) in &read.times {
        assert!(
            times.windows(2).all(|w| w[0] <= w[1]),
            "{topic}: log times go back"
        );
    }
    // Frame times are the capture times, shifted to unix time.
    let first_image = read.times[topics::IMAGE][0];
    assert_eq!(first_image, 1_700_000_000_000_000_000 + 33_333_333);

    // The perceived frames are exactly the frames perception answered about.
    for (png, want) in read.data[topics::PERCEIVED].iter().zip(&answered) {
        let image = CompressedImage::decode(png.as_slice()).unwrap();
        assert_eq!(image.format, "png");
        assert_eq!(png_pixels(&image.data), want.pixels.to_vec());
    }
    // The arm state is JSON a reader can parse, seq included.
    let states: Vec<serde_json::Value> = read.data[topics::ARM_STATE]
        .iter()
        .map(|b| serde_json::from_slice(b).unwrap())
        .collect();
    assert_eq!(states[0]["seq"], 3);

    // A second recorder asked for the same file writes beside it, never over it.
    let again = Recorder::open(
        &dir.join("episode.mcap"),
        &rc,
        &config.calibration,
        UnixClock::now(),
    )
    .unwrap();
    assert_eq!(again.path(), dir.join("episode-1.mcap"));
    again.close().unwrap();
}

#[test]
fn a_file_cut_short_reads_up_to_its_last_complete_chunk() {
    let tmp = tempfile::Builder::new().prefix("cut").tempdir().unwrap();
    let dir = tmp.path();
    let config = StackConfig::defaults().unwrap();
    let mut rc = config.record.clone();
    rc.image_rate_hz = 30.0;
    rc.flush_ms = 10.0;
    let mut rec = Recorder::open(
        &dir.join("cut.mcap"),
        &rc,
        &config.calibration,
        UnixClock::with_offset(0),
    )
    .unwrap();
    for seq in 1..=20u64 {
        rec.frame(&frame(seq, seq * 40_000_000));
        rec.flush_if_due(seq * 40_000_000).unwrap();
    }
    let path = rec.path().to_path_buf();
    rec.close().unwrap();
    let whole = std::fs::read(&path).unwrap();
    // As a SIGKILL leaves it: no summary, no footer, and a last chunk cut in the middle.
    let cut = &whole[..whole.len() * 2 / 3];
    let (read, error) = read_back(cut, Options::IgnoreEndMagic.into());
    assert!(error.is_some(), "the cut chunk is an error, not a message");
    let images = read.data.get(topics::IMAGE).map_or(0, |v| v.len());
    assert!(
        (8..20).contains(&images),
        "the complete chunks before the cut: {images} frames"
    );
    for png in &read.data[topics::IMAGE] {
        let image = CompressedImage::decode(png.as_slice()).unwrap();
        assert_eq!(png_pixels(&image.data).len(), bus::messages::FRAME_BYTES);
    }
}

/// The Foxglove layout of deploy/foxglove names only topics the recorder writes, and every
/// panel it lays out is configured: a renamed topic fails here, not in front of a lab.
#[test]
fn the_foxglove_layout_names_the_recorders_topics() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/foxglove/untangle.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let known = [
        topics::IMAGE,
        topics::PERCEIVED,
        topics::PERCEPTION_ANNOTATIONS,
        topics::PERCEPTION,
        topics::COMMAND_ANNOTATIONS,
        topics::DECISIONS,
        topics::COMMANDS,
        topics::ARM_STATE,
        topics::TF,
        topics::CABLE,
    ];
    let mut named = vec![];
    fn walk(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) if s.starts_with('/') => out.push(s.clone()),
            serde_json::Value::Object(m) => {
                for (k, v) in m {
                    if k.starts_with('/') {
                        out.push(k.clone());
                    }
                    walk(v, out);
                }
            }
            serde_json::Value::Array(a) => a.iter().for_each(|v| walk(v, out)),
            _ => {}
        }
    }
    walk(&layout["configById"], &mut named);
    assert!(named.len() >= 8, "{named:?}");
    for topic in &named {
        // A message path: the topic, then '.' and the field.
        let t = topic.split('.').next().unwrap();
        assert!(
            known.contains(&t),
            "the layout names {t}, which is not recorded"
        );
    }
    let mut panels = vec![];
    fn leaves(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) => out.push(s.clone()),
            serde_json::Value::Object(m) => {
                for k in ["first", "second"] {
                    leaves(&m[k], out);
                }
            }
            _ => panic!("a layout node is a panel id or a split"),
        }
    }
    leaves(&layout["layout"], &mut panels);
    for p in &panels {
        assert!(
            layout["configById"].get(p).is_some(),
            "panel {p} is not configured"
        );
    }
}
