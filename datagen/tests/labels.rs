//! The labels agree with the pixels: every HULK keypoint of a placed, rendered knot lies on the
//! cable as the renderer's own label image sees it, and the grasp angle at it is across the
//! cable there.

use datagen::episodes::{Phase, episode, knot_world};
use datagen::views::{keypoints, place};
use sim::knots::Tier;
use sim::rng::Rng;
use sim::{Scene, render_labels};
use stack_config::StackConfig;

/// Segments either side of a keypoint's that belong to its own strand: the 1.6 cable widths
/// checked along the closing direction span about 3.6 segments.
const OWN_SEGMENTS: u16 = 6;

/// The segment label (index + 1, 0 for none) at pixel `p`.
fn segment_at(segment: &[u16], p: [f64; 2]) -> u16 {
    let (i, j) = (p[0].floor() as usize, p[1].floor() as usize);
    if i < 640 && j < 480 {
        segment[j * 640 + i]
    } else {
        0
    }
}

#[test]
fn keypoints_lie_on_the_rendered_cable() {
    let config = StackConfig::defaults().unwrap();
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap();
    let mut rng = Rng::new(7);
    let (mut checked, mut across) = (0, 0);
    for tier in [Tier::T1, Tier::T4] {
        let states = episode(
            &config,
            knot_world(tier, 2, Some(&test_support::knots::dir())).unwrap(),
            tier,
            2,
            0,
            false,
        )
        .unwrap();
        for state in &states {
            for _ in 0..3 {
                let placed = place(&state.points, &camera, &mut rng);
                let kp = keypoints(&placed, state.radius, &camera);
                let scene = Scene {
                    nodes: &kp.ordered,
                    radius: state.radius,
                    grippers: [None, None],
                };
                let mut mask = vec![0u8; 640 * 480];
                let mut segment = vec![0u16; 640 * 480];
                render_labels(&scene, &camera, &mut mask, &mut segment).unwrap();
                let on_cable = |p: [f64; 2]| {
                    let (i, j) = (p[0].floor() as usize, p[1].floor() as usize);
                    i < 640 && j < 480 && mask[j * 640 + i] == 255
                };
                for (k, p) in kp.pixels.iter().enumerate() {
                    let p = p.unwrap_or_else(|| panic!("{tier:?}: keypoint {k} exists on a knot"));
                    assert!(
                        on_cable(p),
                        "{tier:?}: keypoint {k} at {p:?} is off the cable"
                    );
                    // Two pixels along the jaws' closing direction, still on the cable; a few
                    // radii along it, off the cable (the jaws close across the cable).
                    let a = kp.angles_deg[k].unwrap().to_radians();
                    let step = |d: f64| [p[0] + d * a.cos(), p[1] + d * a.sin()];
                    let width_px = 2.0 * state.radius * camera.pixels_per_metre_at_table();
                    let off = [step(1.6 * width_px), step(-1.6 * width_px)];
                    if k >= 2 {
                        // Pull and hold lie near crossings: another strand may be right there.
                        continue;
                    }
                    // At an end, closing along the cable would land on its own strand on the
                    // inward side. Another strand there is not the end's (a tight knot's short
                    // tail can lie against the knot, or under a strand of it): only the end's
                    // own segments count, the first (label 1) or the last.
                    let own = if k == 0 {
                        1
                    } else {
                        (kp.ordered.len() - 1) as u16
                    };
                    let on_own_strand = |q: [f64; 2]| {
                        on_cable(q) && segment_at(&segment, q).abs_diff(own) <= OWN_SEGMENTS
                    };
                    across += off.iter().all(|&q| !on_own_strand(q)) as usize;
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 12, "checked {checked} end angles");
    // An end's tail can curl back along the closing direction; most do not.
    assert!(
        across * 10 >= checked * 8,
        "the jaws close across the cable at {across} of {checked} ends"
    );
}

#[test]
fn a_move_gives_approach_frames_with_both_tools_open_over_the_cable() {
    let config = StackConfig::defaults().unwrap();
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap();
    let tier = Tier::T1;
    let states = episode(
        &config,
        knot_world(tier, 2, Some(&test_support::knots::dir())).unwrap(),
        tier,
        2,
        1,
        true,
    )
    .unwrap();
    let rest: Vec<_> = states.iter().filter(|s| s.phase == Phase::Rest).collect();
    let approach: Vec<_> = states
        .iter()
        .filter(|s| s.phase == Phase::Approach)
        .collect();
    assert_eq!(
        rest.len(),
        2,
        "the knot and the state after its Node Deletion"
    );
    assert_eq!(approach.len(), 2, "two frames of the move's approach");
    assert!(rest.iter().all(|s| s.tools == [None, None]));
    for s in &approach {
        assert_eq!(s.step, 0, "taken before the move's first jaw closed");
        for t in s.tools.iter() {
            let t = t.expect("both tools in the frame");
            assert!(
                t.jaw_angle_rad > 0.0,
                "jaws open during the approach: {t:?}"
            );
        }
        // At least one tool tip is in the camera's view, near the cable.
        let in_view = s.tools.iter().flatten().any(|t| {
            let [u, v] = camera.project(t.tip);
            (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v)
        });
        assert!(in_view, "no tool tip in view: {:?}", s.tools);
        // The state is the world's at that frame, so it differs from the rest state before it
        // by at most a nudge.
        let before = rest[0];
        let moved = s
            .points
            .iter()
            .zip(&before.points)
            .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
            .fold(0.0f64, f64::max);
        assert!(
            moved < 0.02,
            "the cable moved {moved} m before a jaw closed"
        );
    }
}
