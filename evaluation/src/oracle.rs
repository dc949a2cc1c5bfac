//! Policy O: the planner's perception replaced by the simulator's ground truth. The planner,
//! commander, primitives and world stay the same; only the answer to each `PerceptionRequest`
//! comes from the true cable instead of the models, so O measures what Algorithm 1 can do when
//! perception is perfect (the ceiling the learned policies are compared with).
//!
//! What each field holds:
//! - HULK's keypoints: BRUCE on the true cable (the labels HULK was trained on,
//!   `datagen::views::keypoints`), projected through the stack's camera model;
//! - refinements: the true point (zero offset) and the grasp angle across the true cable there
//!   (LOKI's label);
//! - density: true crossing counts (see [`first_denser`]), and "untangled" against I_ref from
//!   the simulator's success predicate;
//! - contour: p_c, far-left and far-right on the true cable's projection, Eq. 5 and Eq. 6 from
//!   them with the stack's thresholds.

use std::collections::BTreeMap;

use bus::fixed::FixedStr;
use bus::messages::{
    ContourAnalysis, DensityDescriptor, DensityResult, ImageRef, ImageRefKind, Keypoint,
    KeypointKind, PerceptionRequest, PerceptionResponse, PerceptionStatus, PixelPoint, Refinement,
};
use datagen::views::{grasp_angle_deg, keypoints};
use sim::topology::{CableGraph, is_untangled};
use sim::{CameraModel, Point};
use stack_config::StackConfig;

/// The stack's settings the oracle's contour checks use (the same as perception's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleParams {
    pub w_l: PixelPoint,
    pub w_c: PixelPoint,
    pub w_r: PixelPoint,
    /// Eq. 5: wedged when ||p_c - g|| is below this.
    pub wedge_threshold_px: f32,
    /// Eq. 6: leaving when ||p_c - w_c|| is above this.
    pub leaving_workspace_px: f32,
}

impl OracleParams {
    pub fn from_config(c: &StackConfig) -> Self {
        Self {
            w_l: c.workspace.w_l,
            w_c: c.workspace.w_c,
            w_r: c.workspace.w_r,
            wedge_threshold_px: c.planner.wedge_threshold_px as f32,
            leaving_workspace_px: c.planner.leaving_workspace_px as f32,
        }
    }
}

/// What the oracle knows of one image for a density comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
enum TrueDensity {
    /// I_ref: a knot-free cable with a single crossing.
    Reference,
    State {
        crossings: u32,
        /// The simulator's success predicate; for a keyframe (only its crossing count travels
        /// back in the request) at most one crossing stands in for it.
        untangled: bool,
    },
}

/// The ground-truth d(first, second). Against I_ref: I_ref is denser exactly when the other
/// state satisfies the success predicate (Eq. 4's "untangled"). Between two states: the first
/// is denser when it has at least as many crossings; Table I's caption ends a trial when "the
/// cable is equally or more dense after 5 untangling actions", and Eq. 3's "two successive
/// actions have not effectively loosened the knot" is the same reading of d.
fn first_denser(first: TrueDensity, second: TrueDensity) -> bool {
    match (first, second) {
        (TrueDensity::Reference, TrueDensity::Reference) => false,
        (TrueDensity::Reference, TrueDensity::State { untangled, .. }) => untangled,
        (TrueDensity::State { untangled, .. }, TrueDensity::Reference) => !untangled,
        (TrueDensity::State { crossings: a, .. }, TrueDensity::State { crossings: b, .. }) => {
            a >= b
        }
    }
}

/// The crossing counts of the keyframes t' the oracle knows, per episode: those the planner
/// asked it to store and those the planner carries in its requests (its copy wins), as
/// perception's keyframe store keeps them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KeyframeCounts {
    crossings: BTreeMap<u32, u32>,
}

impl KeyframeCounts {
    /// Takes in the planner's copy (its descriptors carry the crossing counts the oracle gave).
    fn absorb(&mut self, request: &PerceptionRequest) {
        for d in request.known_keyframes.iter() {
            if d.valid == 1 && d.values[0].is_finite() {
                self.crossings
                    .insert(d.keyframe, d.values[0].max(0.0).round() as u32);
            }
        }
    }
}

/// The image a comparison names, as the oracle knows it; None for a keyframe neither stored nor
/// carried (perception answers UnknownKeyframe to that too).
fn true_density(
    image: ImageRef,
    request: &PerceptionRequest,
    current: TrueDensity,
    keyframes: &KeyframeCounts,
) -> Option<TrueDensity> {
    match ImageRefKind::try_from(image.kind).ok()? {
        ImageRefKind::Current => Some(current),
        ImageRefKind::Reference => Some(TrueDensity::Reference),
        ImageRefKind::Keyframe => {
            if request.store_keyframe == 1 && request.store_as_keyframe == image.keyframe {
                return Some(current);
            }
            keyframes
                .crossings
                .get(&image.keyframe)
                .map(|&crossings| TrueDensity::State {
                    crossings,
                    untangled: crossings <= 1,
                })
        }
    }
}

fn pixel(p: [f64; 2]) -> PixelPoint {
    PixelPoint::new(p[0] as f32, p[1] as f32)
}

/// The cable's orientation in the image at sphere `i`, degrees in [0, 180): LOKI's grasp angle
/// less the 90 degrees that put the jaws across it.
fn axis_deg(points: &[Point], i: usize, camera: &CameraModel) -> f32 {
    (grasp_angle_deg(points, i, camera) - 90.0).rem_euclid(180.0) as f32
}

/// Index of the projected point nearest `to`.
fn nearest(projected: &[PixelPoint], to: PixelPoint) -> usize {
    (0..projected.len())
        .min_by(|&a, &b| {
            projected[a]
                .distance(&to)
                .total_cmp(&projected[b].distance(&to))
        })
        .unwrap_or(0)
}

/// The contour analysis of Sec. V-B on the true cable's projection: p_c is the cable point
/// nearest the mean of the projected cable, the far points those nearest w_l and w_r; Eq. 5 and
/// Eq. 6 as perception computes them, from these points. Also returns the sphere indices of
/// p_c, far-left and far-right (for their grasp angles).
fn true_contour(
    ordered: &[Point],
    camera: &CameraModel,
    radius: f64,
    params: &OracleParams,
    grippers: [PixelPoint; 2],
) -> (ContourAnalysis, [usize; 3]) {
    let projected: Vec<PixelPoint> = ordered.iter().map(|p| pixel(camera.project(*p))).collect();
    let n = projected.len().max(1) as f64;
    let (sx, sy) = projected.iter().fold((0.0f64, 0.0f64), |(x, y), p| {
        (x + f64::from(p.x), y + f64::from(p.y))
    });
    let mean = PixelPoint::new((sx / n) as f32, (sy / n) as f32);
    let idx = [
        nearest(&projected, mean),
        nearest(&projected, params.w_l),
        nearest(&projected, params.w_r),
    ];
    let [centre, far_left, far_right] = idx.map(|i| projected[i]);
    let length_px: f64 = projected
        .windows(2)
        .map(|w| f64::from(w[0].distance(&w[1])))
        .sum();
    let dist_left = centre.distance(&grippers[0]);
    let dist_right = centre.distance(&grippers[1]);
    let dist_centre = centre.distance(&params.w_c);
    // The cable's silhouette: its projected length times its diameter in pixels.
    let area_px = length_px * 2.0 * radius * camera.pixels_per_metre_at_table();
    let contour = ContourAnalysis {
        found: 1,
        area_px: area_px as f32,
        bright_px: area_px as u32,
        centre,
        far_left,
        far_right,
        dist_gripper_left_px: dist_left,
        dist_gripper_right_px: dist_right,
        dist_workspace_centre_px: dist_centre,
        wedged_left: u32::from(dist_left < params.wedge_threshold_px),
        wedged_right: u32::from(dist_right < params.wedge_threshold_px),
        leaving_workspace: u32::from(dist_centre > params.leaving_workspace_px),
        axis_deg: idx.map(|i| axis_deg(ordered, i, camera)),
        axis_valid: 0b111,
    };
    (contour, idx)
}

/// O+3px and O+10px: every refined grasp point of `answer` moved by Gaussian noise of
/// `sigma_px` per image axis. The planner grasps at the coarse point plus the refinement's
/// offset, so this is the noise on the points it acts on, after refinement.
pub fn add_grasp_noise(answer: &mut PerceptionResponse, sigma_px: f32, rng: &mut sim::rng::Rng) {
    for r in answer.refinements.as_mut_slice() {
        r.offset.x += sigma_px * rng.normal() as f32;
        r.offset.y += sigma_px * rng.normal() as f32;
    }
}

/// The ground-truth answer to `request` for the cable `points` (sphere radius `radius`) as
/// `camera` sees it. `frame_seq` and `capture_ns` name the frame rendered for it; `keyframes` is
/// the episode's store, updated as the request says.
#[allow(clippy::too_many_arguments)]
pub fn oracle_answer(
    request: &PerceptionRequest,
    keyframes: &mut KeyframeCounts,
    points: &[Point],
    radius: f64,
    camera: &CameraModel,
    params: &OracleParams,
    frame_seq: u64,
    capture_ns: u64,
) -> PerceptionResponse {
    let mut r = PerceptionResponse {
        request_id: request.request_id,
        frame_seq,
        frame_capture_ns: capture_ns,
        ..Default::default()
    };
    let finite: Vec<Point> = points
        .iter()
        .copied()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .collect();
    if finite.len() < 2 {
        r.status = PerceptionStatus::BadFrame.code();
        r.error = FixedStr::truncated("the simulated cable has fewer than two finite points");
        return r;
    }
    // Ordered from the left end (smaller image x), as HULK's labels are.
    let k = keypoints(&finite, radius, camera);
    let ordered = &k.ordered;
    let grippers = [request.gripper_left_px, request.gripper_right_px];
    let (contour, contour_idx) = true_contour(ordered, camera, radius, params, grippers);
    r.contour = contour;

    // Without an under-crossing BRUCE plans no Node Deletion; the planner checks every keypoint
    // is finite, so pull and hold fall back on p_c (with zero confidence). Eq. 4 ends such an
    // episode before a Node Deletion is planned: no crossing is untangled.
    for (i, kp) in r.keypoints.iter_mut().enumerate() {
        let (point, angle, confidence) = match (k.pixels[i], k.angles_deg[i]) {
            (Some(p), Some(a)) => (pixel(p), a as f32, 1.0),
            _ => (
                contour.centre,
                (contour.axis_deg[0] + 90.0).rem_euclid(180.0),
                0.0,
            ),
        };
        *kp = Keypoint {
            point,
            confidence,
            axis_deg: (angle - 90.0).rem_euclid(180.0),
            axis_valid: 1,
        };
    }

    // LOKI's answer: no offset (the point is already on the cable), the angle across it.
    for &kind_enum in KeypointKind::ALL {
        if !request.wants_refinement(kind_enum) {
            continue;
        }
        let kind = kind_enum.code();
        let (coarse, angle_deg) = match kind_enum {
            KeypointKind::Left | KeypointKind::Right | KeypointKind::Pull | KeypointKind::Hold => {
                let kp = &r.keypoints[kind as usize];
                (kp.point, (kp.axis_deg + 90.0).rem_euclid(180.0))
            }
            KeypointKind::Centre | KeypointKind::FarLeft | KeypointKind::FarRight => {
                let j = (kind - KeypointKind::Centre.code()) as usize;
                let p = [contour.centre, contour.far_left, contour.far_right][j];
                (p, grasp_angle_deg(ordered, contour_idx[j], camera) as f32)
            }
        };
        let _ = r.refinements.push(Refinement {
            kind,
            coarse,
            offset: PixelPoint::new(0.0, 0.0),
            angle_deg,
            confidence: 1.0,
        });
    }

    let crossings = CableGraph::from_cable(&finite, radius).crossing_count() as u32;
    let current = TrueDensity::State {
        crossings,
        untangled: is_untangled(&finite, radius),
    };
    // The descriptor carries the crossing count: the planner keeps it as the keyframe's score
    // and sends it back, so later comparisons against that keyframe need no other store.
    r.descriptor = DensityDescriptor {
        keyframe: request.store_as_keyframe,
        valid: 1,
        frame_seq,
        ..Default::default()
    };
    r.descriptor.values[0] = crossings as f32;
    keyframes.absorb(request);
    for c in request.comparisons.iter() {
        let (Some(first), Some(second)) = (
            true_density(c.first, request, current, keyframes),
            true_density(c.second, request, current, keyframes),
        ) else {
            r.status = PerceptionStatus::UnknownKeyframe.code();
            r.error = FixedStr::truncated("a comparison names a keyframe the oracle does not know");
            return r;
        };
        let denser = first_denser(first, second);
        let _ = r.density.push(DensityResult {
            comparison: *c,
            probability_first_denser: if denser { 1.0 } else { 0.0 },
            first_denser: u32::from(denser),
        });
    }
    if request.store_keyframe == 1 {
        keyframes
            .crossings
            .insert(request.store_as_keyframe, crossings);
    }
    r.status = PerceptionStatus::Ok.code();
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::fixed::FixedVec;
    use bus::messages::DensityComparison;

    fn camera() -> CameraModel {
        let config = StackConfig::defaults().unwrap();
        calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap()
    }

    /// The oracle's answer to `request` with no keyframe stored, on frame 1.
    fn answer_once(
        request: &PerceptionRequest,
        points: &[Point],
        params: &OracleParams,
    ) -> PerceptionResponse {
        oracle_answer(
            request,
            &mut KeyframeCounts::default(),
            points,
            R,
            &camera(),
            params,
            1,
            1,
        )
    }

    fn params() -> OracleParams {
        OracleParams::from_config(&StackConfig::defaults().unwrap())
    }

    const R: f64 = 0.002;

    #[test]
    fn grasp_noise_moves_every_refined_point_by_its_sigma_and_repeats_with_its_seed() {
        let mut answer = PerceptionResponse::default();
        for kind in 0..4 {
            let _ = answer.refinements.push(Refinement {
                kind,
                ..Default::default()
            });
        }
        let noisy = |sigma: f32, seed: u64| {
            let mut a = answer;
            let mut rng = sim::rng::Rng::new(seed);
            let mut squares = 0.0f64;
            for _ in 0..250 {
                a.refinements = answer.refinements;
                add_grasp_noise(&mut a, sigma, &mut rng);
                squares += a
                    .refinements
                    .iter()
                    .map(|r| f64::from(r.offset.x).powi(2) + f64::from(r.offset.y).powi(2))
                    .sum::<f64>();
            }
            ((squares / (250.0 * 8.0)).sqrt(), a.refinements)
        };
        let (rms10, last10) = noisy(10.0, 1);
        assert!((9.0..11.0).contains(&rms10), "rms {rms10}");
        let (rms3, _) = noisy(3.0, 1);
        assert!((2.7..3.3).contains(&rms3), "rms {rms3}");
        assert_eq!(noisy(10.0, 1).1, last10, "the same seed, the same noise");
        assert_ne!(noisy(10.0, 2).1, last10);
        assert_eq!(noisy(0.0, 1).0, 0.0);
    }

    /// A straight cable along x on the table, from x0 to x1 (m), spheres every 2 r.
    fn straight(x0: f64, x1: f64) -> Vec<Point> {
        let n = ((x1 - x0) / (2.0 * R)).round() as usize;
        (0..=n)
            .map(|i| [x0 + (x1 - x0) * i as f64 / n as f64, 0.0, R])
            .collect()
    }

    fn img(kind: ImageRefKind, keyframe: u32) -> ImageRef {
        ImageRef {
            kind: kind.code(),
            keyframe,
        }
    }

    #[test]
    fn densities_follow_the_true_crossing_counts() {
        let s = |crossings, untangled| TrueDensity::State {
            crossings,
            untangled,
        };
        // Eq. 4 "untangled": I_ref is denser exactly when the success predicate holds.
        assert!(first_denser(TrueDensity::Reference, s(1, true)));
        assert!(!first_denser(TrueDensity::Reference, s(3, false)));
        assert!(!first_denser(TrueDensity::Reference, s(1, false)));
        // Equally or more crossings is denser (no progress, poor action).
        assert!(first_denser(s(3, false), s(3, false)));
        assert!(first_denser(s(4, false), s(3, false)));
        assert!(!first_denser(s(2, false), s(3, false)));
    }

    #[test]
    fn a_straight_cable_is_answered_from_the_truth() {
        let cam = camera();
        let points = straight(-0.05, 0.05);
        let mut request = PerceptionRequest {
            request_id: 7,
            refine_mask: 0b111_1111,
            store_keyframe: 1,
            store_as_keyframe: 0,
            ..Default::default()
        };
        let mut known = FixedVec::new();
        let mut kf = DensityDescriptor {
            keyframe: 3,
            valid: 1,
            ..Default::default()
        };
        kf.values[0] = 2.0;
        let _ = known.push(kf);
        request.known_keyframes = known;
        let comparisons = [
            DensityComparison {
                first: img(ImageRefKind::Reference, 0),
                second: img(ImageRefKind::Current, 0),
            },
            DensityComparison {
                first: img(ImageRefKind::Current, 0),
                second: img(ImageRefKind::Keyframe, 3),
            },
        ];
        request.comparisons = FixedVec::from_slice(&comparisons).unwrap();
        let a = oracle_answer(
            &request,
            &mut KeyframeCounts::default(),
            &points,
            R,
            &cam,
            &params(),
            11,
            22,
        );
        assert_eq!(
            a.status,
            PerceptionStatus::Ok.code(),
            "{}",
            a.error.as_str()
        );
        assert_eq!((a.request_id, a.frame_seq), (7, 11));
        // The ends, left one at the smaller image x, where the camera sees them.
        let left = cam.project(points[0]);
        let right = cam.project(*points.last().unwrap());
        let kl = a.keypoints[KeypointKind::Left.code() as usize];
        let kr = a.keypoints[KeypointKind::Right.code() as usize];
        assert!((kl.point.x as f64 - left[0]).abs() < 1e-3, "{kl:?}");
        assert!((kr.point.x as f64 - right[0]).abs() < 1e-3, "{kr:?}");
        // No crossing: pull and hold fall back on p_c with no confidence.
        let pull = a.keypoints[KeypointKind::Pull.code() as usize];
        assert_eq!((pull.point, pull.confidence), (a.contour.centre, 0.0));
        // Along x the cable's axis is 0 degrees, the jaws close across it at 90.
        assert!(kl.axis_deg.abs() < 1e-3 || (kl.axis_deg - 180.0).abs() < 1e-3);
        assert_eq!(a.refinements.len(), 7);
        for r in a.refinements.iter() {
            assert!((r.angle_deg - 90.0).abs() < 1e-3, "{r:?}");
            assert_eq!(r.offset, PixelPoint::new(0.0, 0.0));
        }
        // Untangled by I_ref; 0 crossings now is not as dense as the 2 of keyframe 3.
        assert_eq!(a.density.len(), 2);
        assert_eq!(a.density.as_slice()[0].first_denser, 1);
        assert_eq!(a.density.as_slice()[1].first_denser, 0);
        assert_eq!((a.descriptor.valid, a.descriptor.values[0]), (1, 0.0));
        // p_c is the sphere nearest the middle of the cable (within one sphere spacing, about
        // 5.4 px here), the far points its ends.
        let mid = 0.5 * (left[0] + right[0]);
        let spacing = (right[0] - left[0]) / (points.len() - 1) as f64;
        assert!(
            (a.contour.centre.x as f64 - mid).abs() <= spacing,
            "{:?}",
            a.contour
        );
        assert_eq!(a.contour.far_left, kl.point);
        assert_eq!(a.contour.far_right, kr.point);
    }

    /// One loop (a prolate cycloid, 1 cm scale) crossing itself once, rising along its length so
    /// the later pass lies over the earlier one.
    fn single_loop() -> Vec<Point> {
        let n = 400;
        (0..=n)
            .map(|i| {
                // Crosses itself at t = +-1.895, where t - 2 sin t = 0.
                let t = -3.0 + 6.0 * i as f64 / n as f64;
                let s = 0.01;
                [
                    s * (t - 2.0 * t.sin()),
                    -s * 2.0 * t.cos(),
                    R * (1.0 + 3.0 * i as f64 / n as f64),
                ]
            })
            .collect()
    }

    #[test]
    fn pull_and_hold_are_bruce_s_on_the_true_cable() {
        let cam = camera();
        let points = single_loop();
        assert_eq!(CableGraph::from_cable(&points, R).crossing_count(), 1);
        let request = PerceptionRequest {
            refine_mask: (1 << KeypointKind::Pull.code()) | (1 << KeypointKind::Hold.code()),
            ..Default::default()
        };
        let a = answer_once(&request, &points, &params());
        assert_eq!(
            a.status,
            PerceptionStatus::Ok.code(),
            "{}",
            a.error.as_str()
        );
        let b = sim::oracle::bruce(&points, R).unwrap();
        let nd = b.node_deletion.expect("an under-crossing");
        for (kind, truth) in [(KeypointKind::Pull, nd.pull), (KeypointKind::Hold, nd.hold)] {
            let k = a.keypoints[kind.code() as usize];
            let p = cam.project(truth);
            assert!(
                (k.point.x as f64 - p[0]).abs() < 1e-3 && (k.point.y as f64 - p[1]).abs() < 1e-3,
                "{kind:?}: {k:?} against {p:?}"
            );
            assert_eq!(k.confidence, 1.0);
            // LOKI's answer there: the same point, the jaws across the cable's axis.
            let r = a
                .refinements
                .iter()
                .find(|r| r.kind == kind.code())
                .unwrap();
            assert_eq!((r.coarse, r.offset), (k.point, PixelPoint::new(0.0, 0.0)));
            let across = (r.angle_deg - k.axis_deg).rem_euclid(180.0);
            assert!((across - 90.0).abs() < 1e-3, "{r:?} {k:?}");
        }
        // Only what was asked is refined.
        assert_eq!(a.refinements.len(), 2);
    }

    #[test]
    fn eq_5_and_eq_6_from_the_true_centre() {
        let cam = camera();
        let p = params();
        let points = straight(-0.05, 0.05);
        let centre = pixel(cam.project(points[points.len() / 2]));
        let request = PerceptionRequest {
            gripper_left_px: centre,
            gripper_right_px: PixelPoint::new(centre.x + 500.0, centre.y),
            ..Default::default()
        };
        let a = answer_once(&request, &points, &p);
        assert_eq!((a.contour.wedged_left, a.contour.wedged_right), (1, 0));
        let near_wc = a.contour.dist_workspace_centre_px < p.leaving_workspace_px;
        assert_eq!(a.contour.leaving_workspace, u32::from(!near_wc));
        // The same cable moved far from w_c is leaving the workspace.
        let far: Vec<Point> = points.iter().map(|q| [q[0] + 1.0, q[1], q[2]]).collect();
        let a = answer_once(&request, &far, &p);
        assert_eq!(a.contour.leaving_workspace, 1);
    }

    #[test]
    fn an_unknown_keyframe_is_refused() {
        let cam = camera();
        let request = PerceptionRequest {
            comparisons: FixedVec::from_slice(&[DensityComparison {
                first: img(ImageRefKind::Current, 0),
                second: img(ImageRefKind::Keyframe, 4),
            }])
            .unwrap(),
            ..Default::default()
        };
        let a = answer_once(&request, &straight(-0.05, 0.05), &params());
        assert_eq!(a.status, PerceptionStatus::UnknownKeyframe.code());
        // Once stored, keyframe 4 is known to later requests of the episode, carried or not
        // (the planner's copy can miss it: perception keeps its own store too).
        let mut store = KeyframeCounts::default();
        let stored = PerceptionRequest {
            store_keyframe: 1,
            store_as_keyframe: 4,
            ..Default::default()
        };
        let cable = straight(-0.05, 0.05);
        let a = oracle_answer(&stored, &mut store, &cable, R, &cam, &params(), 1, 1);
        assert_eq!(a.status, PerceptionStatus::Ok.code());
        let a = oracle_answer(&request, &mut store, &cable, R, &cam, &params(), 2, 2);
        assert_eq!(
            a.status,
            PerceptionStatus::Ok.code(),
            "{}",
            a.error.as_str()
        );
        // 0 crossings now, 0 then: equally dense.
        assert_eq!(a.density.as_slice()[0].first_denser, 1);
        let a = answer_once(&request, &[[0.0; 3]], &params());
        assert_eq!(a.status, PerceptionStatus::BadFrame.code());
    }
}
