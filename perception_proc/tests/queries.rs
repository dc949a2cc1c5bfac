//! The query pipeline with the shipped models: what one step of Algorithm 1 gets, the keyframe
//! store and its rebuild after a restart, budgets, and an error answer for each kind of bad
//! input, never a panic.

use crate::common;

use bus::fixed::FixedVec;
use bus::messages::{
    DensityComparison, DensityDescriptor, Frame, ImageRef, KeypointKind, PerceptionRequest,
    PerceptionResponse, PerceptionStatus, PixelPoint, Stage,
};
use platform::clock::monotonic_ns;
use sim::knots::Tier;

use perception_proc::Perception;

fn keyframe(t: u32) -> ImageRef {
    ImageRef::keyframe(t)
}
fn current() -> ImageRef {
    ImageRef::current()
}
fn reference() -> ImageRef {
    ImageRef::reference()
}
fn compare(first: ImageRef, second: ImageRef) -> DensityComparison {
    DensityComparison { first, second }
}

/// Answers `request` about `frame`, stamped as just captured.
fn ask(
    p: &mut Perception,
    request: &PerceptionRequest,
    frame: &mut bus::messages::Frame,
) -> PerceptionResponse {
    frame.capture_time_ns = monotonic_ns();
    let mut response = PerceptionResponse::default();
    p.answer(request, frame, &mut response);
    response
}

#[test]
fn one_step_of_algorithm_1_and_the_keyframe_store() {
    let config = common::config("t_queries");
    let mut p = Perception::start(&config).unwrap();
    let mut before = common::knot_frame(Tier::T3, 1003, &config);
    let mut after = common::knot_frame(Tier::T1, 1004, &config);

    // Step t' = 0: store the frame, refine every point (HULK's and the contour's).
    let first = PerceptionRequest {
        request_id: 1,
        refine_mask: (1 << 7) - 1,
        comparisons: FixedVec::from_slice(&[compare(current(), reference())]).unwrap(),
        store_keyframe: 1,
        store_as_keyframe: 0,
        gripper_left_px: PixelPoint::new(20.0, 460.0),
        gripper_right_px: PixelPoint::new(620.0, 460.0),
        ..Default::default()
    };
    let r0 = ask(&mut p, &first, &mut before);
    assert_eq!(
        r0.status,
        PerceptionStatus::Ok.code(),
        "{}",
        r0.error.as_str()
    );
    assert_eq!(r0.request_id, 1);
    assert_eq!(r0.frame_seq, 1003);
    for k in &r0.keypoints {
        assert!(
            k.point.is_finite()
                && (0.0..640.0).contains(&k.point.x)
                && (0.0..480.0).contains(&k.point.y)
        );
        assert!((0.0..=1.0).contains(&k.confidence));
    }
    assert_eq!(r0.contour.found, 1, "a knotted cable has a contour");
    let kinds: Vec<u32> = r0.refinements.iter().map(|r| r.kind).collect();
    assert_eq!(kinds, (0..7).collect::<Vec<u32>>());
    for r in r0.refinements.iter() {
        assert!((0.0..180.0).contains(&r.angle_deg), "{r:?}");
        // The refined point lies in the crop around the coarse one.
        assert!(
            r.offset.x.abs() <= 60.0 && r.offset.y.abs() <= 60.0,
            "{r:?}"
        );
    }
    let centre = r0
        .refinements
        .iter()
        .find(|r| r.kind == KeypointKind::Centre.code())
        .unwrap();
    assert_eq!(centre.coarse, r0.contour.centre);
    assert_eq!(r0.descriptor.keyframe, 0);
    assert_eq!(r0.descriptor.valid, 1);
    assert_eq!(p.keyframes().len(), 1);
    for stage in Stage::ALL {
        assert!(
            r0.timings.stage_ns[stage.code() as usize] > 0,
            "{stage:?} ran"
        );
    }
    assert!(r0.timings.total_ns >= r0.timings.stage_ns.iter().sum::<u64>());

    // Step t' = 1: compare with the stored keyframe both ways; the two probabilities add to 1.
    let second = PerceptionRequest {
        request_id: 2,
        comparisons: FixedVec::from_slice(&[
            compare(current(), keyframe(0)),
            compare(keyframe(0), current()),
            compare(current(), reference()),
        ])
        .unwrap(),
        store_keyframe: 1,
        store_as_keyframe: 1,
        ..Default::default()
    };
    let r1 = ask(&mut p, &second, &mut after);
    assert_eq!(
        r1.status,
        PerceptionStatus::Ok.code(),
        "{}",
        r1.error.as_str()
    );
    let d = r1.density.as_slice();
    assert_eq!(d.len(), 3);
    assert!((d[0].probability_first_denser + d[1].probability_first_denser - 1.0).abs() < 1e-5);
    assert_ne!(d[0].first_denser, d[1].first_denser);
    assert_eq!(r1.refinements.len(), 0, "no refinement asked for");
    assert_eq!(r1.timings.stage_ns[Stage::Loki.code() as usize], 0);

    // A restarted process knows no keyframe until the planner's copy comes with the request.
    let mut restarted = Perception::start(&config).unwrap();
    let third = PerceptionRequest {
        request_id: 3,
        comparisons: FixedVec::from_slice(&[compare(current(), keyframe(0))]).unwrap(),
        ..Default::default()
    };
    let refused = ask(&mut restarted, &third, &mut after);
    assert_eq!(refused.status, PerceptionStatus::UnknownKeyframe.code());
    assert!(
        refused.error.as_str().contains("keyframe 0"),
        "{}",
        refused.error.as_str()
    );
    let known: [DensityDescriptor; 2] = [r0.descriptor, r1.descriptor];
    let rebuilt = PerceptionRequest {
        known_keyframes: FixedVec::from_slice(&known).unwrap(),
        ..third
    };
    let r3 = ask(&mut restarted, &rebuilt, &mut after);
    assert_eq!(
        r3.status,
        PerceptionStatus::Ok.code(),
        "{}",
        r3.error.as_str()
    );
    assert_eq!(
        r3.density.as_slice()[0].probability_first_denser,
        d[0].probability_first_denser
    );
    assert_eq!(restarted.keyframes().len(), 2);
}

/// A frame of the camera's `pattern` backend: colour bars, no cable.
fn colour_bars() -> Box<bus::messages::Frame> {
    use camera_proc::source::FrameSource;
    let mut frame = bus::messages::Frame::boxed_blank();
    let mut pattern = camera_proc::pattern::PatternSource::new();
    let pixels = (&mut frame.pixels[..bus::messages::FRAME_BYTES])
        .try_into()
        .expect("a frame's pixels");
    let capture = pattern.fill(pixels).expect("the pattern fills any frame");
    frame.set_header(1, capture, pattern.origin());
    frame
}

#[test]
fn a_frame_without_a_cable_is_answered_no_cable_and_says_why() {
    let config = common::config("t_no_cable");
    let mut p = Perception::start(&config).unwrap();
    let ask_all = PerceptionRequest {
        request_id: 3,
        refine_mask: (1 << 7) - 1,
        comparisons: FixedVec::from_slice(&[compare(reference(), current())]).unwrap(),
        ..Default::default()
    };

    // The test pattern: bright everywhere, so its contour is no cable's.
    let r = ask(&mut p, &ask_all, &mut colour_bars());
    assert_eq!(r.status, PerceptionStatus::NoCable.code(), "{r:?}");
    assert!(
        r.error.as_str().contains("not a cable on a dark table"),
        "{}",
        r.error.as_str()
    );
    assert!(r.contour.bright_px > config.perception.max_bright_px);
    // Nothing was refined or compared; what HULK saw is kept for the journal.
    assert!(r.refinements.is_empty() && r.density.is_empty());
    assert!(r.keypoints.iter().all(|k| k.point.is_finite()));

    // An empty table: no contour.
    let mut empty = Frame::boxed_blank();
    empty.set_header(2, monotonic_ns(), bus::messages::FrameOrigin::Simulated);
    let r = ask(&mut p, &ask_all, &mut empty);
    assert_eq!(r.status, PerceptionStatus::NoCable.code());
    assert_eq!(
        r.error.as_str(),
        "no cable in view: no contour on the table"
    );

    // A cable on the table, of two tiers: answered, and far inside the brightness limit.
    for (tier, seed) in [(Tier::T1, 1005), (Tier::T3, 1003)] {
        let mut frame = common::knot_frame(tier, seed, &config);
        let r = ask(&mut p, &ask_all, &mut frame);
        assert_eq!(
            r.status,
            PerceptionStatus::Ok.code(),
            "{}",
            r.error.as_str()
        );
        assert!(
            r.contour.bright_px < config.perception.max_bright_px / 2,
            "{:?} seed {seed}: {} bright px",
            tier,
            r.contour.bright_px
        );
    }
}

#[test]
fn bad_input_gets_an_error_answer() {
    let config = common::config("t_bad_input");
    let mut p = Perception::start(&config).unwrap();
    let mut good = common::knot_frame(Tier::T1, 1005, &config);
    let ok = PerceptionRequest {
        request_id: 9,
        ..Default::default()
    };
    assert_eq!(
        ask(&mut p, &ok, &mut good).status,
        PerceptionStatus::Ok.code()
    );

    let mut wrong_size = common::knot_frame(Tier::T1, 1005, &config);
    wrong_size.width = 320;
    let r = ask(&mut p, &ok, &mut wrong_size);
    assert_eq!(r.status, PerceptionStatus::BadFrame.code());
    assert_eq!(r.request_id, 9);
    assert!(r.error.as_str().contains("320"), "{}", r.error.as_str());

    let mut wrong_format = common::knot_frame(Tier::T1, 1005, &config);
    wrong_format.format = 77;
    assert_eq!(
        ask(&mut p, &ok, &mut wrong_format).status,
        PerceptionStatus::BadFrame.code()
    );

    let mut stale = common::knot_frame(Tier::T1, 1005, &config);
    stale.capture_time_ns = monotonic_ns().saturating_sub(10_000_000_000);
    let mut r = PerceptionResponse::default();
    p.answer(&ok, &stale, &mut r);
    assert_eq!(r.status, PerceptionStatus::StaleFrame.code());

    let unknown = PerceptionRequest {
        comparisons: FixedVec::from_slice(&[compare(current(), keyframe(4))]).unwrap(),
        ..ok
    };
    let r = ask(&mut p, &unknown, &mut good);
    assert_eq!(r.status, PerceptionStatus::UnknownKeyframe.code());
    assert!(r.error.as_str().contains('4'));

    let nan_gripper = PerceptionRequest {
        gripper_left_px: PixelPoint::new(f32::NAN, 0.0),
        ..ok
    };
    assert_eq!(
        ask(&mut p, &nan_gripper, &mut good).status,
        PerceptionStatus::BadRequest.code()
    );

    let bad_mask = PerceptionRequest {
        refine_mask: 1 << 12,
        ..ok
    };
    assert_eq!(
        ask(&mut p, &bad_mask, &mut good).status,
        PerceptionStatus::BadRequest.code()
    );

    let bad_ref = PerceptionRequest {
        comparisons: FixedVec::from_slice(&[compare(
            ImageRef {
                kind: 99,
                keyframe: 0,
            },
            current(),
        )])
        .unwrap(),
        ..ok
    };
    assert_eq!(
        ask(&mut p, &bad_ref, &mut good).status,
        PerceptionStatus::BadRequest.code()
    );

    // A NaN descriptor from the planner is not taken in: the keyframe stays unknown.
    let mut nan_desc = DensityDescriptor {
        keyframe: 2,
        valid: 1,
        ..Default::default()
    };
    nan_desc.values[0] = f32::NAN;
    let nan_known = PerceptionRequest {
        known_keyframes: FixedVec::from_slice(&[nan_desc]).unwrap(),
        comparisons: FixedVec::from_slice(&[compare(current(), keyframe(2))]).unwrap(),
        ..ok
    };
    assert_eq!(
        ask(&mut p, &nan_known, &mut good).status,
        PerceptionStatus::UnknownKeyframe.code()
    );

    // After all that, it still answers.
    assert_eq!(
        ask(&mut p, &ok, &mut good).status,
        PerceptionStatus::Ok.code()
    );
    assert_eq!(p.stats.errors, 8);
}

#[test]
fn a_stage_over_budget_is_flagged_and_counted() {
    let mut config = common::config("t_budget");
    config.perception.budget_hulk_ms = 0.01;
    let mut p = Perception::start(&config).unwrap();
    let mut frame = common::knot_frame(Tier::T2, 1006, &config);
    let r = ask(&mut p, &PerceptionRequest::default(), &mut frame);
    assert_eq!(r.status, PerceptionStatus::Ok.code());
    assert!(r.timings.over_budget(Stage::Hulk));
    assert_eq!(p.stats.over_budget[Stage::Hulk.code() as usize], 1);
}

#[test]
fn keyframes_belong_to_their_episode() {
    let config = common::config("t_episodes");
    let mut p = Perception::start(&config).unwrap();
    let mut frame = common::knot_frame(Tier::T1, 1007, &config);
    let store = PerceptionRequest {
        episode_id: 1,
        store_keyframe: 1,
        store_as_keyframe: 0,
        ..Default::default()
    };
    assert_eq!(
        ask(&mut p, &store, &mut frame).status,
        PerceptionStatus::Ok.code()
    );
    let compare_0 = PerceptionRequest {
        comparisons: FixedVec::from_slice(&[compare(current(), keyframe(0))]).unwrap(),
        ..store
    };
    assert_eq!(
        ask(&mut p, &compare_0, &mut frame).status,
        PerceptionStatus::Ok.code()
    );
    // The next episode's keyframe 0 is not the last one's.
    let next = PerceptionRequest {
        episode_id: 2,
        ..compare_0
    };
    assert_eq!(
        ask(&mut p, &next, &mut frame).status,
        PerceptionStatus::UnknownKeyframe.code()
    );
}
