//! The renderer: reproducible, the cable where the camera model puts it, strands occluding in
//! height order, grippers drawn, bad input refused with an error.

use sim::{Appearance, CameraModel, GripperView, RenderError, Scene, render, render_labels};

const R: f64 = 0.0025;
const SPACING: f64 = 0.00225;
const W: usize = 640;
const H: usize = 480;

fn camera() -> CameraModel {
    CameraModel::top_down(2666.7, [320.0, 240.0], 0.6)
}

/// Nodes every 2.25 mm along straight pieces between the waypoints.
fn polyline(waypoints: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let mut out = vec![waypoints[0]];
    for w in waypoints.windows(2) {
        let d: Vec<f64> = (0..3).map(|k| w[1][k] - w[0][k]).collect();
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let steps = (len / SPACING).round().max(1.0) as usize;
        for s in 1..=steps {
            let t = s as f64 / steps as f64;
            out.push([w[0][0] + t * d[0], w[0][1] + t * d[1], w[0][2] + t * d[2]]);
        }
    }
    out
}

fn straight() -> Vec<[f64; 3]> {
    polyline(&[[-0.075, 0.0, R], [0.075, 0.0, R]])
}

fn scene(nodes: &[[f64; 3]]) -> Scene<'_> {
    Scene {
        nodes,
        radius: R,
        grippers: [None, None],
    }
}

fn rgb(s: &Scene, seed: u64, frame: u64) -> Vec<u8> {
    let mut out = vec![0u8; W * H * 3];
    render(s, &Appearance::from_seed(seed), &camera(), frame, &mut out).unwrap();
    out
}

fn labels(s: &Scene) -> (Vec<u8>, Vec<u16>) {
    let mut mask = vec![0u8; W * H];
    let mut seg = vec![0u16; W * H];
    render_labels(s, &camera(), &mut mask, &mut seg).unwrap();
    (mask, seg)
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

fn pixel_of(p: [f64; 3]) -> usize {
    let [u, v] = camera().project(p);
    v as usize * W + u as usize
}

fn diff(a: &[u8], b: &[u8], idx: usize) -> i32 {
    (0..3)
        .map(|c| (a[3 * idx + c] as i32 - b[3 * idx + c] as i32).abs())
        .sum()
}

#[test]
fn same_inputs_give_identical_frames_and_seeds_change_them() {
    let nodes = straight();
    let s = scene(&nodes);
    let a = fnv(&rgb(&s, 42, 3));
    assert_eq!(a, fnv(&rgb(&s, 42, 3)));
    assert_ne!(a, fnv(&rgb(&s, 42, 4)), "the noise must change per frame");
    let seeds: Vec<u64> = (0..6).map(|seed| fnv(&rgb(&s, seed, 3))).collect();
    for i in 0..seeds.len() {
        for j in i + 1..seeds.len() {
            assert_ne!(seeds[i], seeds[j], "seeds {i} and {j}");
        }
    }
}

#[test]
fn cable_appears_where_projected_and_the_mask_matches() {
    let nodes = straight();
    let away: Vec<_> = nodes.iter().map(|p| [p[0] + 1.0, p[1], p[2]]).collect();
    for seed in 0..8 {
        let with = rgb(&scene(&nodes), seed, 0);
        let without = rgb(&scene(&away), seed, 0);
        for p in &nodes {
            let idx = pixel_of(*p);
            assert!(diff(&with, &without, idx) > 60, "seed {seed}, node {p:?}");
        }
        // Far from the cable only the noise differs (same seed, same frame: nothing).
        let far = pixel_of([0.0, 0.06, 0.0]);
        assert_eq!(diff(&with, &without, far), 0, "seed {seed}");
    }
    let (mask, seg) = labels(&scene(&nodes));
    for (i, p) in nodes.iter().enumerate() {
        let idx = pixel_of(*p);
        assert_eq!(mask[idx], 255);
        let id = seg[idx] as usize;
        // Node i joins segments i - 1 and i (ids i and i + 1).
        assert!(id == i || id == i + 1, "node {i}: {id}");
    }
    assert_eq!(mask[pixel_of([0.0, 0.02, 0.0])], 0);
    // About 0.155 m x 5 mm of cable: 413 x 13.3 px.
    let covered = mask.iter().filter(|&&m| m == 255).count();
    assert!((4500..7000).contains(&covered), "{covered} px");
    assert!(mask.iter().zip(&seg).all(|(&m, &s)| (m == 255) == (s > 0)));
}

/// A cable along x, then round and back down along y, crossing the first piece at the origin,
/// with the first piece at height `z_first` and the last at `z_last` at the crossing.
fn crossing(z_first: f64, z_last: f64) -> (Vec<[f64; 3]>, usize) {
    let first = polyline(&[[-0.05, 0.0, z_first], [0.04, 0.0, z_first]]);
    let n_first = first.len();
    let mut nodes = first;
    let rest = polyline(&[
        [0.04, 0.0, z_first],
        [0.04, 0.04, R],
        [0.0, 0.04, R],
        [0.0, 0.012, z_last],
        [0.0, -0.012, z_last],
        [0.0, -0.04, R],
    ]);
    nodes.extend_from_slice(&rest[1..]);
    (nodes, n_first)
}

#[test]
fn the_higher_strand_owns_the_crossing() {
    let at = pixel_of([0.0, 0.0, 3.0 * R]);
    let (nodes, n_first) = crossing(R, 3.0 * R);
    let (_, seg) = labels(&scene(&nodes));
    assert!(
        seg[at] as usize > n_first,
        "later strand on top: {}",
        seg[at]
    );
    let (nodes, n_first) = crossing(3.0 * R, R);
    let (_, seg) = labels(&scene(&nodes));
    let id = seg[at] as usize;
    assert!(id >= 1 && id < n_first, "first strand on top: {id}");
    // And the colour image agrees with the labels about what is in front: rendering either
    // order gives a cable pixel there.
    let img = rgb(&scene(&nodes), 5, 0);
    let away: Vec<_> = nodes.iter().map(|p| [p[0] + 1.0, p[1], p[2]]).collect();
    assert!(diff(&img, &rgb(&scene(&away), 5, 0), at) > 60);
}

fn gripper(tip: [f64; 3]) -> GripperView {
    // Pointing down, tilted 30 degrees towards +y, jaws opening along x.
    GripperView {
        tip,
        approach: [0.0, 0.5, -0.866],
        closing: [1.0, 0.0, 0.0],
        jaw_angle_rad: 0.6,
    }
}

#[test]
fn a_gripper_in_view_changes_pixels_and_hides_the_cable_below() {
    let nodes = straight();
    let plain = scene(&nodes);
    let mut with = plain;
    with.grippers[1] = Some(gripper([0.02, 0.0, 0.004]));
    let a = rgb(&plain, 9, 0);
    let b = rgb(&with, 9, 0);
    let changed = (0..W * H).filter(|&i| diff(&a, &b, i) > 40).count();
    assert!(changed > 300, "{changed} px changed");
    // Above the cable the gripper's shaft hides it from the labels.
    let (mask, _) = labels(&with);
    let (plain_mask, _) = labels(&plain);
    let hidden = (0..W * H)
        .filter(|&i| plain_mask[i] == 255 && mask[i] == 0)
        .count();
    assert!(hidden > 20, "{hidden} cable px hidden");
    // Out of view, a gripper changes nothing.
    let mut out_of_view = plain;
    out_of_view.grippers[0] = Some(gripper([0.5, 0.3, 0.004]));
    assert_eq!(fnv(&rgb(&out_of_view, 9, 0)), fnv(&a));
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let app = Appearance::from_seed(1);
    let cam = camera();
    let mut out = vec![0u8; W * H * 3];
    let mut nodes = straight();
    nodes[10][1] = f64::NAN;
    assert!(matches!(
        render(&scene(&nodes), &app, &cam, 0, &mut out),
        Err(RenderError::NotFinite(_))
    ));
    assert_eq!(
        render(&scene(&[]), &app, &cam, 0, &mut out),
        Err(RenderError::EmptyCable)
    );
    let good = straight();
    let mut short = vec![0u8; 100];
    assert!(matches!(
        render(&scene(&good), &app, &cam, 0, &mut short),
        Err(RenderError::BufferSize { .. })
    ));
    let mut bad_radius = scene(&good);
    bad_radius.radius = f64::NAN;
    assert!(render(&bad_radius, &app, &cam, 0, &mut out).is_err());
    let mut bad_gripper = scene(&good);
    let mut g = gripper([0.0, 0.0, 0.01]);
    g.approach = [0.0, 0.0, 0.0];
    bad_gripper.grippers[0] = Some(g);
    assert!(render(&bad_gripper, &app, &cam, 0, &mut out).is_err());
    g.approach = [0.0, 0.0, -1.0];
    g.jaw_angle_rad = f64::INFINITY;
    bad_gripper.grippers[0] = Some(g);
    assert!(render(&bad_gripper, &app, &cam, 0, &mut out).is_err());
    let high = [[0.0, 0.0, 0.7]];
    assert!(matches!(
        render(&scene(&high), &app, &cam, 0, &mut out),
        Err(RenderError::AboveCamera { .. })
    ));
    let mut broken_cam = cam;
    broken_cam.camera_height_m = -1.0;
    assert!(render(&scene(&good), &app, &broken_cam, 0, &mut out).is_err());
    let (mut mask, mut seg) = (vec![0u8; 10], vec![0u16; W * H]);
    assert!(render_labels(&scene(&good), &cam, &mut mask, &mut seg).is_err());
    // Extreme but finite coordinates render (nothing in view) without panicking.
    let wild = [[1e300, -1e300, 0.0], [0.0, 0.0, -1e12], [0.0, 0.0, R]];
    render(&scene(&wild), &app, &cam, 0, &mut out).unwrap();
    // One node alone is a sphere.
    render(&scene(&[[0.0, 0.0, R]]), &app, &cam, 0, &mut out).unwrap();
}
