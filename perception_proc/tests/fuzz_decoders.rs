//! Fuzzing of the perception request's validation, `pipeline::check_request` (what every query
//! passes before any model runs): the planner's request arrives through shared memory, where a
//! faulty peer can write any bytes (`PlainData`), so every input must give a typed
//! `QueryError` or pass with the rules the check states holding, never a panic. Inputs are
//! requests built near the valid ones (codes, masks and flags on and past their ends, NaN and
//! infinite jaw pixels, keyframes stored, carried, invalid or missing) and whole requests of
//! random bytes with sound and corrupt list lengths. The short run is part of the suite; the
//! `*_million` test runs 10^6 cases, in release:
//! `cargo test --release -p perception_proc --test fuzz_decoders -- --ignored --test-threads 1`.

use std::mem::{offset_of, size_of};

use bus::fixed::FixedVec;
use bus::messages::*;
use perception_proc::QueryError;
use perception_proc::keyframes::KeyframeStore;
use perception_proc::pipeline::check_request;
use proptest::prelude::*;
use test_support::fuzz::{MILLION, config, from_bytes};

const SUITE_CASES: u32 = 1_000;
/// Every `KeypointKind` code, as refine-mask bits.
const KNOWN_KEYPOINTS_MASK: u32 = (1 << 7) - 1;

fn wild_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -10.0f32..700.0,
        2 => any::<f32>(),
        1 => prop::sample::select(vec![
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN_POSITIVE,
            -0.0,
        ]),
    ]
}

fn small_or_any() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 0u32..10, 1 => any::<u32>()]
}

fn flag() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 0u32..2, 1 => 2u32..4, 1 => any::<u32>()]
}

fn descriptor() -> impl Strategy<Value = DensityDescriptor> {
    (
        small_or_any(),
        flag(),
        any::<u64>(),
        prop::array::uniform16(wild_f32()),
    )
        .prop_map(|(keyframe, valid, frame_seq, values)| DensityDescriptor {
            keyframe,
            valid,
            frame_seq,
            values,
        })
}

fn image_ref() -> impl Strategy<Value = ImageRef> {
    (
        prop_oneof![8 => 1u32..4, 1 => 0u32..6, 1 => any::<u32>()],
        small_or_any(),
    )
        .prop_map(|(kind, keyframe)| ImageRef { kind, keyframe })
}

fn built_request() -> impl Strategy<Value = PerceptionRequest> {
    let comparisons = prop::collection::vec(
        (image_ref(), image_ref()).prop_map(|(first, second)| DensityComparison { first, second }),
        0..=MAX_DENSITY_COMPARISONS,
    );
    let known = prop::collection::vec(descriptor(), 0..=MAX_KEYFRAMES);
    let mask = prop_oneof![6 => 0u32..=KNOWN_KEYPOINTS_MASK, 1 => 0u32..512, 1 => any::<u32>()];
    (
        prop::array::uniform3(any::<u64>()),
        (
            prop_oneof![0u32..4, any::<u32>()],
            any::<u64>(),
            any::<u32>(),
        ),
        mask,
        comparisons,
        (flag(), small_or_any()),
        known,
        prop::array::uniform4(wild_f32()),
    )
        .prop_map(
            |(ids, selector, refine_mask, comparisons, store, known, g)| PerceptionRequest {
                request_id: ids[0],
                episode_id: ids[1],
                sent_ns: ids[2],
                frame: FrameSelector {
                    kind: selector.0,
                    value: selector.1,
                },
                frame_wait_ms: selector.2,
                refine_mask,
                comparisons: FixedVec::from_slice(&comparisons).unwrap(),
                store_keyframe: store.0,
                store_as_keyframe: store.1,
                known_keyframes: FixedVec::from_slice(&known).unwrap(),
                gripper_left_px: PixelPoint::new(g[0], g[1]),
                gripper_right_px: PixelPoint::new(g[2], g[3]),
            },
        )
}

const COMPARISONS: usize = offset_of!(PerceptionRequest, comparisons);
const KNOWN: usize = offset_of!(PerceptionRequest, known_keyframes);

/// A whole request of random bytes; the list lengths mostly within or just past capacity.
fn raw_request() -> impl Strategy<Value = PerceptionRequest> {
    let len = || prop_oneof![6 => 0u32..12, 1 => any::<u32>()];
    (
        prop::collection::vec(any::<u8>(), size_of::<PerceptionRequest>()),
        len(),
        len(),
        any::<bool>(),
    )
        .prop_map(|(mut b, comparisons, known, tame)| {
            b[COMPARISONS..COMPARISONS + 4].copy_from_slice(&comparisons.to_ne_bytes());
            b[KNOWN..KNOWN + 4].copy_from_slice(&known.to_ne_bytes());
            let mut r: PerceptionRequest = from_bytes(&b);
            if tame {
                // The flags random bytes would never get right, so that the checks after them run.
                r.refine_mask &= KNOWN_KEYPOINTS_MASK;
                r.store_keyframe &= 1;
                r.gripper_left_px = PixelPoint::new(1.0, 2.0);
                r.gripper_right_px = PixelPoint::new(3.0, 4.0);
            }
            r
        })
}

/// The keyframes perception stored from earlier requests of the episode.
fn store() -> impl Strategy<Value = KeyframeStore> {
    prop::collection::vec(descriptor(), 0..12).prop_map(|ds| {
        let mut s = KeyframeStore::default();
        for d in ds {
            s.insert(d);
        }
        s
    })
}

fn request() -> impl Strategy<Value = PerceptionRequest> {
    prop_oneof![4 => built_request(), 1 => raw_request()]
}

/// The rules `check_request` states, checked here on their own.
fn check(r: &PerceptionRequest, keyframes: &KeyframeStore) {
    let lists_sound = !r.comparisons.length_is_corrupt() && !r.known_keyframes.length_is_corrupt();
    let basic = lists_sound
        && r.refine_mask & !KNOWN_KEYPOINTS_MASK == 0
        && r.store_keyframe <= 1
        && r.gripper_left_px.is_finite()
        && r.gripper_right_px.is_finite();
    let resolves = |k: u32| {
        keyframes.get(k).is_some()
            || r.known_keyframes
                .iter()
                .any(|d| d.valid == 1 && d.keyframe == k)
    };
    let sides = || r.comparisons.iter().flat_map(|c| [c.first, c.second]);
    let sides_sound = sides().all(|s| match ImageRefKind::try_from(s.kind) {
        Ok(ImageRefKind::Keyframe) => resolves(s.keyframe),
        Ok(_) => true,
        Err(_) => false,
    });
    match check_request(r, keyframes) {
        Ok(()) => {
            assert!(basic && sides_sound);
            // What the pipeline does next with an accepted request.
            for kind in KeypointKind::ALL {
                let _ = r.wants_refinement(*kind);
            }
        }
        Err(QueryError::UnknownKeyframe(k)) => {
            assert!(basic);
            assert!(sides().any(|s| {
                ImageRefKind::try_from(s.kind) == Ok(ImageRefKind::Keyframe)
                    && s.keyframe == k
                    && !resolves(k)
            }));
        }
        Err(QueryError::BadRequest(_)) => assert!(!(basic && sides_sound)),
        Err(e) => panic!("check_request gave {e:?}"),
    }
}

proptest! {
    #![proptest_config(config(SUITE_CASES))]

    #[test]
    fn perception_requests(r in request(), keyframes in store()) {
        check(&r, &keyframes);
    }
}

proptest! {
    #![proptest_config(config(MILLION))]

    #[test]
    #[ignore = "10^6 cases: run in release with --ignored"]
    fn perception_requests_million(r in request(), keyframes in store()) {
        check(&r, &keyframes);
    }
}
