//! The replay of a recording: frames recorded by record_proc's recorder come back pixel for
//! pixel, in order, each no sooner than its recorded time after the first; a recording cut
//! short replays up to its last complete chunk; a recording without frames on the topic is a
//! startup error that names the topics it has.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use bus::messages::{FRAME_BYTES, Frame, FrameOrigin, PerceptionAnswer, PerceptionStatus};
use camera_proc::{FrameSource, McapReplaySource, SourceError};
use record_proc::{Recorder, UnixClock, topics};
use stack_config::StackConfig;

fn frame(seq: u64, capture_ns: u64) -> Box<Frame> {
    let mut f = Frame::boxed_blank();
    f.set_header(seq, capture_ns, FrameOrigin::Simulated);
    for (i, p) in f.pixels.iter_mut().enumerate() {
        *p = ((i as u64 * 31 + seq * 17) % 253) as u8;
    }
    f
}

/// Records `n` frames 100 ms apart, perception answering about every one of them, and returns
/// the file and the frames.
fn record(dir: &std::path::Path, n: u64) -> (PathBuf, Vec<Box<Frame>>) {
    let config = StackConfig::defaults().unwrap();
    let mut rc = config.record.clone();
    rc.image_rate_hz = 100.0;
    let mut rec = Recorder::open(
        &dir.join("episode.mcap"),
        &rc,
        &config.calibration,
        UnixClock::now(),
    )
    .unwrap();
    let mut frames = vec![];
    for seq in 0..n {
        let f = frame(seq, 1_000_000_000 + seq * 100_000_000);
        rec.frame(&f);
        let mut a = PerceptionAnswer::default();
        a.response.status = PerceptionStatus::Ok.code();
        a.response.frame_seq = f.seq;
        a.response.frame_capture_ns = f.capture_time_ns;
        rec.answer(&a);
        frames.push(f);
    }
    let path = rec.path().to_path_buf();
    rec.close().unwrap();
    (path, frames)
}

/// The next frame, waiting while it is not due; the time it came.
fn next_frame(
    src: &mut McapReplaySource,
    buf: &mut [u8; FRAME_BYTES],
) -> Result<Instant, SourceError> {
    loop {
        match src.fill(buf) {
            Ok(_) => return Ok(Instant::now()),
            Err(SourceError::NotYet) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => return Err(e),
        }
    }
}

#[test]
fn recorded_frames_replay_exactly_at_their_recorded_spacing() {
    let tmp = tempfile::Builder::new().prefix("exact").tempdir().unwrap();
    let dir = tmp.path();
    let (path, frames) = record(dir, 5);
    for topic in [topics::PERCEIVED, topics::IMAGE] {
        let mut src = McapReplaySource::open(&path, topic, false).unwrap();
        assert_eq!(src.len(), 5, "{topic}");
        let mut buf = vec![0u8; FRAME_BYTES].into_boxed_slice();
        let buf: &mut [u8; FRAME_BYTES] = (&mut buf[..]).try_into().unwrap();
        let mut times = vec![];
        for f in &frames {
            times.push(next_frame(&mut src, buf).unwrap());
            assert!(buf[..] == f.pixels[..], "{topic}: frame {} differs", f.seq);
        }
        assert_eq!(next_frame(&mut src, buf), Err(SourceError::Ended));
        // Recorded 100 ms apart: never sooner (later only by this machine's scheduling).
        let spacing = times[4] - times[0];
        assert!(
            spacing >= Duration::from_millis(400),
            "{topic}: {spacing:?}"
        );
    }
}

#[test]
fn a_killed_recording_replays_up_to_its_last_chunk_and_an_empty_topic_is_refused() {
    let tmp = tempfile::Builder::new().prefix("cut").tempdir().unwrap();
    let dir = tmp.path();
    let (path, _) = record(dir, 12);
    let whole = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &whole[..whole.len() / 2]).unwrap();
    let src = McapReplaySource::open(&cut, topics::PERCEIVED, true).unwrap();
    assert!((1..12).contains(&src.len()), "{}", src.len());

    let err = McapReplaySource::open(&path, "/no/such/topic", true).unwrap_err();
    assert!(
        err.contains("/no/such/topic") && err.contains(topics::PERCEIVED),
        "{err}"
    );
    let err = McapReplaySource::open(&dir.join("missing.mcap"), topics::IMAGE, true).unwrap_err();
    assert!(err.contains("missing.mcap"), "{err}");
}
