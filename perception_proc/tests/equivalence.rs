//! Acceptance (step 5): on held-out simulator frames, the Rust pipeline answers as the Python
//! reference (`training/untangle_train/reference.py`, the training code's own preprocessing and
//! decoders) does with the same ONNX models: the same keypoint pixels after decoding, LOKI's
//! angles within 0.5 degree and its refined points in the same pixel, the same density decisions.
//!
//! Needs the training venv (`scripts/setup.sh --training`, which the test command runs).

use crate::common;

use std::process::Command;

use bus::fixed::FixedVec;
use bus::messages::{
    DensityComparison, FRAME_BYTES, FrameSelector, FrameSelectorKind, ImageRef, PerceptionRequest,
    PerceptionResponse, PerceptionStatus,
};
use serde_json::Value;
use sim::knots::Tier;

use perception_proc::Perception;

/// Held-out seeds (training used 1-18): one frame per tier, then more tier-1 knots.
const FRAMES: [(Tier, u64); 6] = [
    (Tier::T1, 1001),
    (Tier::T2, 1001),
    (Tier::T3, 1001),
    (Tier::T4, 1001),
    (Tier::T5, 1001),
    (Tier::T1, 1002),
];

fn write_png(path: &std::path::Path, rgb: &[u8]) {
    use opencv::core::{Mat, Vector};
    use opencv::prelude::*;
    use opencv::{imgcodecs, imgproc};
    let flat = Mat::from_slice(rgb).unwrap();
    let img = flat.reshape(3, 480).unwrap();
    let mut bgr = Mat::default();
    imgproc::cvt_color_def(&img, &mut bgr, imgproc::COLOR_RGB2BGR).unwrap();
    assert!(imgcodecs::imwrite(path, &bgr, &Vector::new()).unwrap());
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

fn angle_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(180.0);
    d.min(180.0 - d)
}

#[test]
fn rust_pipeline_matches_the_python_reference() {
    let root = common::root();
    let python = root.join(".deps/venv/bin/python");
    assert!(
        python.is_file(),
        "{} missing: run `bash scripts/setup.sh --training` first",
        python.display()
    );
    let config = common::config("t_equivalence");
    let mut perception = Perception::start(&config).expect("models load");

    let scratch = test_support::temp_dir("perception_equivalence");
    let dir = scratch.path();
    let mut frames: Vec<_> = FRAMES
        .iter()
        .map(|&(tier, seed)| common::knot_frame(tier, seed, &config))
        .collect();
    for (i, frame) in frames.iter().enumerate() {
        write_png(
            &dir.join(format!("{i:02}.png")),
            &frame.pixels[..FRAME_BYTES],
        );
    }
    let reference = dir.join("reference.json");
    let status = Command::new(&python)
        .current_dir(root.join("training"))
        .args(["-m", "untangle_train.reference", "--threads"])
        .arg(config.perception.threads.to_string())
        .arg("--models")
        .arg(&config.perception.models_dir)
        .arg("--frames")
        .arg(dir)
        .arg("--out")
        .arg(&reference)
        .status()
        .expect("run the Python reference");
    assert!(status.success(), "reference.py failed");
    let reference: Value =
        serde_json::from_str(&std::fs::read_to_string(&reference).unwrap()).unwrap();
    let ref_frames = reference["frames"].as_array().unwrap();
    assert_eq!(ref_frames.len(), frames.len());

    let mut worst_point = 0.0f64;
    let mut worst_angle = 0.0f64;
    for (i, frame) in frames.iter_mut().enumerate() {
        frame.capture_time_ns = platform::clock::monotonic_ns();
        // Frame i is stored as keyframe i and compared with every earlier one and with I_ref,
        // the comparisons Python makes for its pairs (k, i) and for i vs I_ref.
        let mut comparisons = FixedVec::<DensityComparison, 6>::new();
        for k in 0..i {
            comparisons
                .push(DensityComparison {
                    first: ImageRef::keyframe(k as u32),
                    second: ImageRef::current(),
                })
                .unwrap();
        }
        comparisons
            .push(DensityComparison {
                first: ImageRef::current(),
                second: ImageRef::reference(),
            })
            .unwrap();
        let request = PerceptionRequest {
            request_id: i as u64 + 1,
            frame: FrameSelector {
                kind: FrameSelectorKind::NewestAfterTime.code(),
                value: 0,
            },
            refine_mask: 0b1111,
            comparisons,
            store_keyframe: 1,
            store_as_keyframe: i as u32,
            ..Default::default()
        };
        let mut response = PerceptionResponse::default();
        perception.answer(&request, frame, &mut response);
        assert_eq!(
            response.status,
            PerceptionStatus::Ok.code(),
            "{}",
            response.error.as_str()
        );

        let want = &ref_frames[i];
        for k in 0..4 {
            let p = want["hulk"]["points"][k].as_array().unwrap();
            let got = response.keypoints[k].point;
            let (x, y) = (f(&p[0]), f(&p[1]));
            assert_eq!(
                (got.x.floor(), got.y.floor()),
                (x.floor() as f32, y.floor() as f32),
                "frame {i} keypoint {k}: Rust {got:?}, Python ({x}, {y})"
            );
            worst_point = worst_point.max((got.x as f64 - x).hypot(got.y as f64 - y));
        }
        let loki = want["loki"].as_array().unwrap();
        assert_eq!(response.refinements.len(), 4);
        for (k, r) in response.refinements.iter().enumerate() {
            let w = &loki[k];
            let gap = angle_gap(r.angle_deg as f64, f(&w["angle_deg"]));
            assert!(
                gap <= 0.5,
                "frame {i} crop {k}: angle {} vs {}",
                r.angle_deg,
                w["angle_deg"]
            );
            worst_angle = worst_angle.max(gap);
            let refined = [r.coarse.x + r.offset.x, r.coarse.y + r.offset.y];
            let want_refined = w["refined"].as_array().unwrap();
            assert_eq!(
                (refined[0].floor(), refined[1].floor()),
                (
                    f(&want_refined[0]).floor() as f32,
                    f(&want_refined[1]).floor() as f32
                ),
                "frame {i} crop {k}: refined {refined:?} vs {want_refined:?}"
            );
        }
        assert!((response.descriptor.values[0] as f64 - f(&want["score"])).abs() < 1e-4);

        // Density decisions: pairs (k, i) of Python, then i vs I_ref.
        let density = response.density.as_slice();
        assert_eq!(density.len(), i + 1);
        for (k, d) in density[..i].iter().enumerate() {
            let pair = reference["pairs"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["i"] == k && p["j"] == i)
                .expect("pair in the reference");
            assert_eq!(
                d.first_denser == 1,
                pair["first_denser"].as_bool().unwrap(),
                "pair ({k}, {i})"
            );
            assert!((d.probability_first_denser as f64 - f(&pair["probability"])).abs() < 1e-4);
        }
        let vs_ref = &reference["vs_ref"][i];
        assert_eq!(
            density[i].first_denser == 1,
            vs_ref["first_denser"].as_bool().unwrap()
        );
    }
    eprintln!(
        "equivalence: {} frames; worst keypoint distance {worst_point:.2e} px, worst angle gap {worst_angle:.2e} deg",
        frames.len()
    );
}
