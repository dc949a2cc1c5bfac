//! `report FILE.mcap`: a recording written by record_proc's recorder reported: its channels,
//! the planner's decisions, each answered frame drawn with its annotations; a recording cut
//! short is reported up to its last complete chunk, and said to be.

use std::path::PathBuf;

use bus::messages::{
    ArmCommand, Frame, FrameOrigin, Keypoint, PerceptionAnswer, PerceptionStatus, PixelPoint,
    PrimitiveKind,
};
use record_proc::{Recorder, UnixClock};
use stack_config::StackConfig;

fn record(dir: &std::path::Path) -> PathBuf {
    let config = StackConfig::defaults().unwrap();
    let mut rec = Recorder::open(
        &dir.join("episode.mcap"),
        &config.record,
        &config.calibration,
        UnixClock::with_offset(0),
    )
    .unwrap();
    for seq in 0..3u64 {
        let mut f = Frame::boxed_blank();
        f.set_header(seq, (seq + 1) * 1_000_000_000, FrameOrigin::Simulated);
        f.pixels.fill(30);
        rec.frame(&f);
        let mut a = PerceptionAnswer::default();
        a.response.status = PerceptionStatus::Ok.code();
        a.response.frame_seq = seq;
        a.response.frame_capture_ns = f.capture_time_ns;
        a.response.keypoints[2] = Keypoint {
            point: PixelPoint::new(320.0, 240.0),
            confidence: 0.8,
            ..Default::default()
        };
        rec.answer(&a);
        rec.command(&ArmCommand {
            command_id: seq + 1,
            issued_ns: f.capture_time_ns + 1,
            primitive: PrimitiveKind::NodeDeletion.code(),
            based_on_frame_seq: seq,
            ..Default::default()
        });
    }
    let path = rec.path().to_path_buf();
    rec.close().unwrap();
    path
}

#[test]
fn a_recording_is_reported_with_its_frames_drawn() {
    let tmp = tempfile::Builder::new().prefix("whole").tempdir().unwrap();
    let dir = tmp.path();
    let path = record(dir);
    let s = report::write_recording_report(&path).unwrap();
    assert_eq!(s.figures_written, 3);
    let md = std::fs::read_to_string(&s.report_path).unwrap();
    assert!(md.contains("Closed cleanly"), "{md}");
    assert!(
        md.contains("`/camera/perceived` | foxglove.CompressedImage | 3"),
        "{md}"
    );
    assert!(md.contains("command 2: NodeDeletion"), "{md}");
    assert!(
        md.contains("\"perceived_written\":3"),
        "the recorder's counts: {md}"
    );
    // The pull keypoint is drawn where perception put it: the table there is no longer grey.
    let fig = opencv::imgcodecs::imread(
        dir.join("figures/episode_001.png").to_str().unwrap(),
        opencv::imgcodecs::IMREAD_COLOR,
    )
    .unwrap();
    use opencv::prelude::*;
    let px = *fig.at_2d::<opencv::core::Vec3b>(240, 320).unwrap();
    assert_ne!(px.0, [30, 30, 30], "nothing drawn at the keypoint");
}

#[test]
fn a_cut_recording_is_reported_as_cut_and_garbage_is_an_error() {
    let tmp = tempfile::Builder::new().prefix("cut").tempdir().unwrap();
    let dir = tmp.path();
    let path = record(dir);
    let whole = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &whole[..whole.len() * 3 / 4]).unwrap();
    let s = report::write_recording_report(&cut).unwrap();
    let md = std::fs::read_to_string(&s.report_path).unwrap();
    assert!(md.contains("Cut short"), "{md}");
    let garbage = dir.join("garbage.mcap");
    std::fs::write(&garbage, b"not a recording").unwrap();
    let err = report::write_recording_report(&garbage).unwrap_err();
    assert!(err.to_string().contains("garbage.mcap"), "{err}");
}
