//! The shipped HULK on held-out cable states, through the stack's own perception (ONNX Runtime,
//! the decode and the gates the planner sees), not through the training's Python.
//!
//! `models/heldout_states.jsonl` holds the validation split's resting states (knot seeds
//! 1001-1006, never trained on), written by datagen and copied by `scripts/train_all.sh`. Each
//! is placed and rendered once as datagen renders its frames (the default look), labelled by the
//! oracle, and answered by `Perception::answer`. The bounds are what the shipped models reached
//! (models/README.md): a regression in the models, the decode or the rendering fails here.

use bus::messages::{FRAME_BYTES, Frame, FrameOrigin, PerceptionRequest, PerceptionResponse};
use datagen::states::read_states;
use datagen::views::{keypoints, place, render_cable};
use perception_proc::Perception;
use platform::clock::monotonic_ns;
use sim::rng::Rng;
use stack_config::StackConfig;

/// Views rendered of each held-out state (199 states since step 3's eight moves per episode;
/// 189 of the frames have a Node Deletion).
const VIEWS: usize = 1;
/// Endpoint error median and p90, pixels, at most: the targets, which the shipped
/// models meet.
const ENDPOINT_MEDIAN_PX: f64 = 3.0;
const ENDPOINT_P90_PX: f64 = 10.0;
/// Shares of frames whose pull and hold lie within 10 px of the oracle's, at least: a guard
/// against regressions, below the 85 % target, which the shipped models miss.
const PULL_WITHIN_10PX: f64 = PULL_REACHED - MARGIN;
const HOLD_WITHIN_10PX: f64 = HOLD_REACHED - MARGIN;
/// What the shipped models reached on these frames (models/README.md: 84.7 % and 78.3 % of
/// 189; the target is 85 %), and the slack a retrain may lose before this test calls it
/// a regression. The models before step 3 reached 43.4 % and 43.4 % (endpoints p90 13.5 px),
/// and fail here; so do those of 09d4c6d, which these were fine-tuned from (77.8 % and 73.5 %).
const PULL_REACHED: f64 = 0.847;
const HOLD_REACHED: f64 = 0.783;
const MARGIN: f64 = 0.05;

fn within_10(errors: &[f64]) -> f64 {
    errors.iter().filter(|e| **e <= 10.0).count() as f64 / errors.len() as f64
}

/// The value at `q` of `v` by nearest rank (`q` 0.5: the upper median).
fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

#[test]
fn shipped_hulk_is_as_accurate_as_its_card_on_held_out_states() {
    // UNTANGLE_MODELS_UNDER_TEST: another models folder to measure (its bounds still apply).
    let models = std::env::var("UNTANGLE_MODELS_UNDER_TEST")
        .unwrap_or(concat!(env!("CARGO_MANIFEST_DIR"), "/../models").to_string());
    let mut config = StackConfig::defaults().unwrap();
    config.perception.models_dir = models.clone();
    let states = read_states(std::path::Path::new(&format!(
        "{models}/heldout_states.jsonl"
    )))
    .expect("models/heldout_states.jsonl (written by scripts/train_all.sh)");
    assert!(!states.is_empty());
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap();
    let mut perception = Perception::start(&config).expect("models");
    let mut frame = Frame::boxed_blank();

    let (mut ends, mut pulls, mut holds) = (Vec::new(), Vec::new(), Vec::new());
    for (i, state) in states.iter().enumerate() {
        for view in 0..VIEWS {
            let mut rng = Rng::new(0x4e1d0 ^ (i * VIEWS + view) as u64);
            let placed = place(&state.points, &camera, &mut rng);
            let truth = keypoints(&placed, state.radius, &camera);
            render_cable(
                &truth.ordered,
                state.radius,
                &camera,
                rng.next_u64(),
                &mut frame.pixels[..FRAME_BYTES],
            )
            .unwrap();
            frame.set_header(
                (i * VIEWS + view) as u64,
                monotonic_ns(),
                FrameOrigin::Simulated,
            );
            let mut answer = PerceptionResponse::default();
            perception.answer(
                &PerceptionRequest {
                    request_id: (i * VIEWS + view) as u64 + 1,
                    ..Default::default()
                },
                &frame,
                &mut answer,
            );
            for (k, truth) in truth.pixels.iter().enumerate() {
                let Some(t) = truth else { continue };
                let p = answer.keypoints[k].point;
                let error = ((p.x as f64 - t[0]).powi(2) + (p.y as f64 - t[1]).powi(2)).sqrt();
                // A NaN (no answer) is a miss, never a pass.
                let error = if error.is_finite() { error } else { f64::MAX };
                match k {
                    0 | 1 => ends.push(error),
                    2 => pulls.push(error),
                    _ => holds.push(error),
                }
            }
        }
    }
    assert!(
        pulls.len() >= 40 && holds.len() >= 40,
        "too few knotted frames"
    );
    let (end_median, end_p90) = (quantile(ends.clone(), 0.5), quantile(ends, 0.9));
    let (pull, hold) = (within_10(&pulls), within_10(&holds));
    eprintln!(
        "held-out HULK: endpoint median {end_median:.2} px, p90 {end_p90:.2} px; pull within 10 px {:.1} % of {}; hold {:.1} % of {}",
        100.0 * pull,
        pulls.len(),
        100.0 * hold,
        holds.len()
    );
    assert!(
        end_median <= ENDPOINT_MEDIAN_PX,
        "endpoint median {end_median:.2} px"
    );
    assert!(end_p90 <= ENDPOINT_P90_PX, "endpoint p90 {end_p90:.2} px");
    assert!(pull >= PULL_WITHIN_10PX, "pull within 10 px: {pull:.3}");
    assert!(hold >= HOLD_WITHIN_10PX, "hold within 10 px: {hold:.3}");
}
