//! Views of a cable state: a rigid placement on the table (rotation about the vertical, an
//! optional mirror, a translation) that keeps the whole cable inside the camera's view, the
//! HULK keypoints of the placed cable, and its rendering. Placements multiply the states the
//! physics produced; the labels are recomputed on the placed cable, so they stay exact.

use sim::oracle::bruce;
use sim::rng::Rng;
use sim::{Appearance, CameraModel, GripperView, Point, Scene, render};

/// Pixels kept free between the cable and the image border.
const MARGIN_PX: f64 = 14.0;
/// Placements tried before the state is rendered where the physics left it.
const PLACEMENT_TRIES: usize = 24;

/// The cable as placed for one view.
pub fn place(points: &[Point], camera: &CameraModel, rng: &mut Rng) -> Vec<Point> {
    place_with_tools(points, [None, None], camera, rng).0
}

/// The cable and the tools as placed for one view: the same rigid motion for both, so a tool
/// stays where it was over the cable.
pub fn place_with_tools(
    points: &[Point],
    tools: [Option<GripperView>; 2],
    camera: &CameraModel,
    rng: &mut Rng,
) -> (Vec<Point>, [Option<GripperView>; 2]) {
    let n = points.len() as f64;
    let cx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = points.iter().map(|p| p[1]).sum::<f64>() / n;
    for _ in 0..PLACEMENT_TRIES {
        let angle = rng.uniform(0.0, std::f64::consts::TAU);
        let mirror = rng.unit() < 0.5;
        let (s, c) = angle.sin_cos();
        // Points move about the cable's centre; directions (a tool's axes) only turn.
        let turn = |v: Point, about: [f64; 2]| {
            let x = if mirror {
                about[0] - v[0]
            } else {
                v[0] - about[0]
            };
            let y = v[1] - about[1];
            [c * x - s * y, s * x + c * y, v[2]]
        };
        let local: Vec<Point> = points.iter().map(|p| turn(*p, [cx, cy])).collect();
        let (lo, hi) = pixel_bounds(&local, camera);
        let (w, h) = (camera.width as f64, camera.height as f64);
        let free = [
            w - 2.0 * MARGIN_PX - (hi[0] - lo[0]),
            h - 2.0 * MARGIN_PX - (hi[1] - lo[1]),
        ];
        if free[0] < 0.0 || free[1] < 0.0 {
            continue;
        }
        // Pixel where the bounding box's top-left corner goes, then the table shift that puts it there.
        let target = [
            MARGIN_PX + rng.uniform(0.0, free[0]),
            MARGIN_PX + rng.uniform(0.0, free[1]),
        ];
        let scale = camera.pixels_per_metre_at_table();
        let shift = [(target[0] - lo[0]) / scale, -(target[1] - lo[1]) / scale];
        let moved = |p: Point| [p[0] + shift[0], p[1] + shift[1], p[2]];
        let placed_tools = tools.map(|t| {
            t.map(|t| GripperView {
                tip: moved(turn(t.tip, [cx, cy])),
                approach: turn(t.approach, [0.0, 0.0]),
                closing: turn(t.closing, [0.0, 0.0]),
                jaw_angle_rad: t.jaw_angle_rad,
            })
        });
        return (local.into_iter().map(moved).collect(), placed_tools);
    }
    (points.to_vec(), tools)
}

/// Smallest and largest pixel (u, v) of the cable's sphere centres.
fn pixel_bounds(points: &[Point], camera: &CameraModel) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in points {
        let uv = camera.project(*p);
        for k in 0..2 {
            lo[k] = lo[k].min(uv[k]);
            hi[k] = hi[k].max(uv[k]);
        }
    }
    (lo, hi)
}

/// The HULK keypoints of a placed cable, in pixels: left end, right end, pull, hold (pull and
/// hold None when no Node Deletion is left), with the cable ordered from the left end.
pub struct Keypoints {
    pub pixels: [Option<[f64; 2]>; 4],
    /// Grasp angles (jaw closing direction in the image, degrees in [0, 180)) at each keypoint.
    pub angles_deg: [Option<f64>; 4],
    /// The cable ordered from the left end (the one with the smaller image x).
    pub ordered: Vec<Point>,
}

pub fn keypoints(placed: &[Point], radius: f64, camera: &CameraModel) -> Keypoints {
    let mut ordered = placed.to_vec();
    let (first, last) = (
        camera.project(ordered[0]),
        camera.project(ordered[ordered.len() - 1]),
    );
    if first[0] > last[0] {
        ordered.reverse();
    }
    let n = ordered.len();
    let mut pixels = [None; 4];
    let mut angles_deg = [None; 4];
    pixels[0] = Some(camera.project(ordered[0]));
    angles_deg[0] = Some(grasp_angle_deg(&ordered, 0, camera));
    pixels[1] = Some(camera.project(ordered[n - 1]));
    angles_deg[1] = Some(grasp_angle_deg(&ordered, n - 1, camera));
    if let Ok(b) = bruce(&ordered, radius)
        && let Some(nd) = b.node_deletion
    {
        pixels[2] = Some(camera.project(nd.pull));
        angles_deg[2] = Some(grasp_angle_deg(&ordered, nd.pull_index, camera));
        pixels[3] = Some(camera.project(nd.hold));
        angles_deg[3] = Some(grasp_angle_deg(&ordered, nd.hold_index, camera));
    }
    Keypoints {
        pixels,
        angles_deg,
        ordered,
    }
}

/// 90 degrees plus the image orientation of the cable at sphere `i` (Sec. V-A), in [0, 180).
pub fn grasp_angle_deg(points: &[Point], i: usize, camera: &CameraModel) -> f64 {
    let a = camera.project(points[i.saturating_sub(2)]);
    let b = camera.project(points[(i + 2).min(points.len() - 1)]);
    let along = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees();
    (along + 90.0).rem_euclid(180.0)
}

/// Renders the cable alone (the arms are parked out of view while perception looks).
pub fn render_cable(
    points: &[Point],
    radius: f64,
    camera: &CameraModel,
    appearance_seed: u64,
    rgb: &mut [u8],
) -> Result<(), String> {
    render_scene(points, radius, [None, None], camera, appearance_seed, rgb)
}

/// Renders the cable and the tools given (None: that tool is not drawn).
pub fn render_scene(
    points: &[Point],
    radius: f64,
    grippers: [Option<GripperView>; 2],
    camera: &CameraModel,
    appearance_seed: u64,
    rgb: &mut [u8],
) -> Result<(), String> {
    let scene = Scene {
        nodes: points,
        radius,
        grippers,
    };
    render(
        &scene,
        &Appearance::from_seed(appearance_seed),
        camera,
        appearance_seed,
        rgb,
    )
    .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(n: usize) -> Vec<Point> {
        (0..n)
            .map(|i| [i as f64 * 0.00225 - 0.06, 0.0, 0.0025])
            .collect()
    }

    fn camera() -> CameraModel {
        CameraModel::top_down(2666.7, [320.0, 240.0], 0.6)
    }

    #[test]
    fn placements_stay_inside_the_view_and_keep_the_shape() {
        let points: Vec<Point> = straight(60);
        let mut rng = Rng::new(3);
        for _ in 0..20 {
            let placed = place(&points, &camera(), &mut rng);
            let (lo, hi) = pixel_bounds(&placed, &camera());
            assert!(
                lo[0] >= MARGIN_PX - 1e-6 && lo[1] >= MARGIN_PX - 1e-6,
                "{lo:?}"
            );
            assert!(hi[0] <= 640.0 - MARGIN_PX + 1e-6 && hi[1] <= 480.0 - MARGIN_PX + 1e-6);
            let d = |q: &[Point], i: usize, j: usize| {
                ((q[i][0] - q[j][0]).powi(2) + (q[i][1] - q[j][1]).powi(2)).sqrt()
            };
            assert!(
                (d(&placed, 0, 59) - d(&points, 0, 59)).abs() < 1e-9,
                "rigid"
            );
        }
    }

    #[test]
    fn the_left_end_is_the_one_with_the_smaller_image_x() {
        let mut points: Vec<Point> = straight(40);
        points.reverse();
        let k = keypoints(&points, 0.0025, &camera());
        let (l, r) = (k.pixels[0].unwrap(), k.pixels[1].unwrap());
        assert!(l[0] < r[0]);
        assert!(
            k.pixels[2].is_none(),
            "a straight cable has no Node Deletion"
        );
        // A cable along x: jaws close across it, along the image's y.
        assert!((k.angles_deg[0].unwrap() - 90.0).abs() < 1e-6);
    }
}
