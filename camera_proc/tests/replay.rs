//! The replay source over a temp folder of PNGs written by OpenCV, with a corrupt file and a
//! wrong-sized one among them: good frames flow in name order, the bad ones are reported by
//! name and skipped, looping starts over (without re-reading the bad files), a one-shot replay
//! ends, and a missing or empty folder is a startup error.

use std::path::Path;

use bus::messages::FRAME_BYTES;
use camera_proc::{FrameSource, ReplaySource, SourceError};
use opencv::core::{Mat, Scalar, Vector};
use opencv::imgcodecs;

// temp_dir: a folder removed when the test ends, pass or fail.
use test_support::{TempDir, temp_dir};

/// A BGR image of one colour (OpenCV's channel order), written as PNG.
fn write_png(path: &Path, cols: i32, rows: i32, bgr: [f64; 3]) {
    let img = Mat::new_rows_cols_with_default(
        rows,
        cols,
        opencv::core::CV_8UC3,
        Scalar::new(bgr[0], bgr[1], bgr[2], 0.0),
    )
    .unwrap();
    assert!(imgcodecs::imwrite(path, &img, &Vector::new()).unwrap());
}

/// The good frames: their RGB colour once read back.
const A: [u8; 3] = [200, 20, 10];
const B: [u8; 3] = [30, 180, 40];
const C: [u8; 3] = [5, 60, 250];

fn bgr(rgb: [u8; 3]) -> [f64; 3] {
    [rgb[2] as f64, rgb[1] as f64, rgb[0] as f64]
}

fn folder(name: &str) -> TempDir {
    let dir = temp_dir(name);
    write_png(&dir.path().join("00_a.png"), 640, 480, bgr(A));
    write_png(&dir.path().join("01_b.png"), 640, 480, bgr(B));
    std::fs::write(
        dir.path().join("02_corrupt.png"),
        b"\x89PNG\r\n\x1a\nnot really",
    )
    .unwrap();
    write_png(&dir.path().join("03_small.png"), 320, 240, bgr(A));
    write_png(&dir.path().join("04_c.png"), 640, 480, bgr(C));
    std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
    dir
}

#[derive(Debug, PartialEq)]
enum Got {
    Frame([u8; 3]),
    Skipped(String),
    Ended,
}

fn next(src: &mut ReplaySource, buf: &mut [u8; FRAME_BYTES]) -> Got {
    match src.fill(buf) {
        Ok(_) => {
            let first = [buf[0], buf[1], buf[2]];
            let last = [
                buf[FRAME_BYTES - 3],
                buf[FRAME_BYTES - 2],
                buf[FRAME_BYTES - 1],
            ];
            assert_eq!(first, last, "the whole frame is written");
            Got::Frame(first)
        }
        Err(SourceError::Skipped(why)) => Got::Skipped(why),
        Err(SourceError::Ended) => Got::Ended,
        Err(e) => panic!("unexpected {e}"),
    }
}

fn skipped_naming(got: Got, file: &str) {
    match got {
        Got::Skipped(why) => assert!(why.contains(file), "{why}"),
        other => panic!("expected {file} skipped, got {other:?}"),
    }
}

#[test]
fn looping_replay_reports_and_skips_bad_files() {
    let dir = folder("camproc_replay_loop");
    let mut src = ReplaySource::open(dir.path(), true).unwrap();
    assert_eq!(src.files().len(), 5, "{:?}", src.files());
    let mut buf = vec![0u8; FRAME_BYTES].into_boxed_slice();
    let buf: &mut [u8; FRAME_BYTES] = (&mut buf[..]).try_into().unwrap();
    assert_eq!(next(&mut src, buf), Got::Frame(A));
    assert_eq!(next(&mut src, buf), Got::Frame(B));
    skipped_naming(next(&mut src, buf), "02_corrupt.png");
    match next(&mut src, buf) {
        Got::Skipped(why) => {
            assert!(
                why.contains("03_small.png") && why.contains("320x240"),
                "{why}"
            )
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(next(&mut src, buf), Got::Frame(C));
    // Second round: the bad files are passed over without a word.
    for _ in 0..2 {
        assert_eq!(next(&mut src, buf), Got::Frame(A));
        assert_eq!(next(&mut src, buf), Got::Frame(B));
        assert_eq!(next(&mut src, buf), Got::Frame(C));
    }
}

#[test]
fn one_shot_replay_ends_after_the_last_file() {
    let dir = folder("camproc_replay_once");
    let mut src = ReplaySource::open(dir.path(), false).unwrap();
    let mut buf = vec![0u8; FRAME_BYTES].into_boxed_slice();
    let buf: &mut [u8; FRAME_BYTES] = (&mut buf[..]).try_into().unwrap();
    let got: Vec<Got> = (0..7).map(|_| next(&mut src, buf)).collect();
    assert_eq!(got[0], Got::Frame(A));
    assert_eq!(got[1], Got::Frame(B));
    assert!(matches!(got[2], Got::Skipped(_)) && matches!(got[3], Got::Skipped(_)));
    assert_eq!(got[4], Got::Frame(C));
    assert_eq!(got[5], Got::Ended);
    assert_eq!(got[6], Got::Ended);
}

#[test]
fn missing_or_empty_folders_are_startup_errors() {
    let scratch = temp_dir("camproc_replay");
    let missing = scratch.path().join("camproc_replay_does_not_exist");
    let e = ReplaySource::open(&missing, true).unwrap_err();
    assert!(e.contains("camproc_replay_does_not_exist"), "{e}");
    let empty = temp_dir("camproc_replay_empty");
    std::fs::write(empty.path().join("notes.txt"), "no images here").unwrap();
    let e = ReplaySource::open(empty.path(), true).unwrap_err();
    assert!(e.contains("no image file"), "{e}");
}
