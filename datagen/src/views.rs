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

/// Renders the cable and the tools given (None: that tool is not drawn), in the renderer's
/// own look: what the simulated camera shows.
pub fn render_scene(
    points: &[Point],
    radius: f64,
    grippers: [Option<GripperView>; 2],
    camera: &CameraModel,
    appearance_seed: u64,
    rgb: &mut [u8],
) -> Result<(), String> {
    let appearance = Appearance::from_seed(appearance_seed);
    render_in(
        &appearance,
        points,
        radius,
        grippers,
        camera,
        appearance_seed,
        rgb,
    )
}

/// Renders the cable and the tools in `appearance` (frame index `appearance_seed` for the
/// renderer's own noise).
fn render_in(
    appearance: &Appearance,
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
    render(&scene, appearance, camera, appearance_seed, rgb).map_err(|e| e.to_string())
}

/// How far a real camera's frame may depart from the renderer's, drawn per frame of a
/// varied look: the models must not depend on the renderer's exact look. The ranges go past
/// the renderer's own (`Appearance::from_seed`) where a lab's camera does: dimmer or harsher
/// light, a tinted white balance, a mottled foam mat, a soft focus, a noisier sensor, and a
/// camera pose off by up to the registration's error.
#[derive(Debug, Clone, PartialEq)]
pub struct Variation {
    /// Scale of the focal length: the camera's height off by up to 1.5 % (4.8 px at the
    /// frame's edge, within `calibration.max_rms_error_px` = 2 px rms over the table).
    pub focal_scale: f64,
    /// Shift of the principal point, pixels (the registration's translation error).
    pub principal_shift_px: [f64; 2],
    pub light_scale: f64,
    pub ambient_scale: f64,
    /// Radians above the table (the renderer draws 0.6-1.4).
    pub light_elevation: f64,
    /// The table's pattern: amplitude and wavelengths (px) of the foam's mottling.
    pub table_pattern_amplitude: f64,
    pub table_pattern_wavelength_px: [f64; 2],
    /// White balance, per channel.
    pub tint: [f64; 3],
    /// Gaussian blur of the optics, pixels (0: sharp).
    pub blur_sigma_px: f64,
    /// Sensor noise after the blur, grey levels (the renderer draws 0.8-5).
    pub noise_sigma: f64,
    /// Seed of the noise.
    pub noise_seed: u64,
}

impl Variation {
    pub fn draw(rng: &mut Rng) -> Self {
        Self {
            focal_scale: rng.uniform(0.985, 1.015),
            principal_shift_px: [rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0)],
            light_scale: rng.uniform(0.6, 1.35),
            ambient_scale: rng.uniform(0.6, 1.5),
            light_elevation: rng.uniform(0.35, 1.5),
            table_pattern_amplitude: rng.uniform(0.05, 0.3),
            table_pattern_wavelength_px: [rng.uniform(30.0, 400.0), rng.uniform(30.0, 400.0)],
            tint: [
                rng.uniform(0.85, 1.15),
                rng.uniform(0.9, 1.1),
                rng.uniform(0.85, 1.15),
            ],
            blur_sigma_px: if rng.unit() < 0.25 {
                0.0
            } else {
                rng.uniform(0.4, 1.6)
            },
            noise_sigma: rng.uniform(1.0, 9.0),
            noise_seed: rng.next_u64(),
        }
    }

    /// The camera this frame is seen through.
    pub fn camera(&self, registered: &CameraModel) -> CameraModel {
        CameraModel {
            focal_px: registered.focal_px * self.focal_scale,
            principal: [
                registered.principal[0] + self.principal_shift_px[0],
                registered.principal[1] + self.principal_shift_px[1],
            ],
            ..*registered
        }
    }

    /// The renderer's appearance of `seed` with this frame's light and table; its noise is
    /// left to `finish`, after the blur, as a sensor adds it.
    pub fn appearance(&self, seed: u64) -> Appearance {
        let mut a = Appearance::from_seed(seed);
        let azimuth = a.light_dir[1].atan2(a.light_dir[0]);
        let (s, c) = self.light_elevation.sin_cos();
        a.light_dir = [c * azimuth.cos(), c * azimuth.sin(), s];
        a.light_intensity *= self.light_scale;
        a.ambient *= self.ambient_scale;
        a.table_pattern_amplitude = self.table_pattern_amplitude;
        a.table_pattern_wavelength_px = self.table_pattern_wavelength_px;
        a.noise_sigma = 0.0;
        a
    }

    /// The optics and the sensor on a rendered frame: blur, white balance, noise.
    pub fn finish(&self, rgb: &mut [u8], width: usize, height: usize) {
        if self.blur_sigma_px > 0.0 {
            gaussian_blur(rgb, width, height, self.blur_sigma_px);
        }
        let mut rng = Rng::new(self.noise_seed);
        for px in rgb.chunks_exact_mut(3) {
            for (c, v) in px.iter_mut().enumerate() {
                let x = *v as f64 * self.tint[c] + self.noise_sigma * rng.normal();
                *v = x.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Separable Gaussian blur of an RGB8 image in place, edges clamped.
fn gaussian_blur(rgb: &mut [u8], width: usize, height: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as isize;
    let mut kernel: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let mut tmp = vec![0f64; rgb.len()];
    let at = |x: isize, y: usize, c: usize, w: usize| {
        (y * w + x.clamp(0, w as isize - 1) as usize) * 3 + c
    };
    for y in 0..height {
        for x in 0..width {
            for c in 0..3 {
                tmp[(y * width + x) * 3 + c] = kernel
                    .iter()
                    .enumerate()
                    .map(|(k, w)| w * rgb[at(x as isize + k as isize - r, y, c, width)] as f64)
                    .sum();
            }
        }
    }
    for y in 0..height {
        for x in 0..width {
            for c in 0..3 {
                let v: f64 = kernel
                    .iter()
                    .enumerate()
                    .map(|(k, w)| {
                        let yy =
                            (y as isize + k as isize - r).clamp(0, height as isize - 1) as usize;
                        w * tmp[(yy * width + x) * 3 + c]
                    })
                    .sum();
                rgb[(y * width + x) * 3 + c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Renders the cable and the tools given in the renderer's look (`variation` None) or varied
/// by `variation`; `camera` is the one the frame is seen through (`Variation::camera` of the
/// registered one, for a varied frame: every label of the frame is computed through it).
pub fn render_scene_as(
    variation: Option<&Variation>,
    points: &[Point],
    radius: f64,
    grippers: [Option<GripperView>; 2],
    camera: &CameraModel,
    appearance_seed: u64,
    rgb: &mut [u8],
) -> Result<(), String> {
    let Some(v) = variation else {
        return render_scene(points, radius, grippers, camera, appearance_seed, rgb);
    };
    let appearance = v.appearance(appearance_seed);
    render_in(
        &appearance,
        points,
        radius,
        grippers,
        camera,
        appearance_seed,
        rgb,
    )?;
    v.finish(rgb, camera.width as usize, camera.height as usize);
    Ok(())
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

    #[test]
    fn a_varied_frame_differs_in_look_and_its_labels_follow_its_camera() {
        let points = straight(60);
        let mut rng = Rng::new(11);
        let v = Variation::draw(&mut rng);
        let seen = v.camera(&camera());
        let (mut plain, mut varied) = (vec![0u8; 640 * 480 * 3], vec![0u8; 640 * 480 * 3]);
        render_scene_as(
            None,
            &points,
            0.0025,
            [None, None],
            &camera(),
            5,
            &mut plain,
        )
        .unwrap();
        render_scene_as(
            Some(&v),
            &points,
            0.0025,
            [None, None],
            &seen,
            5,
            &mut varied,
        )
        .unwrap();
        let differing = plain.iter().zip(&varied).filter(|(a, b)| a != b).count();
        assert!(differing > plain.len() / 2, "{differing} bytes differ");
        // The label is where the varied camera sees the cable's end, not the registered one.
        let (k, k0) = (
            keypoints(&points, 0.0025, &seen),
            keypoints(&points, 0.0025, &camera()),
        );
        let end = seen.project(points[0]);
        assert_eq!(k.pixels[0], Some(end));
        let moved = (end[0] - k0.pixels[0].unwrap()[0]).hypot(end[1] - k0.pixels[0].unwrap()[1]);
        assert!(moved > 0.0 && moved < 10.0, "moved {moved} px");
    }

    #[test]
    fn the_blur_keeps_a_flat_image_and_spreads_a_point() {
        let mut flat = vec![77u8; 9 * 7 * 3];
        gaussian_blur(&mut flat, 9, 7, 1.2);
        assert!(flat.iter().all(|&v| v == 77));
        let mut dot = vec![0u8; 9 * 9 * 3];
        dot[(4 * 9 + 4) * 3] = 255;
        gaussian_blur(&mut dot, 9, 9, 1.0);
        let (centre, beside) = (dot[(4 * 9 + 4) * 3], dot[(4 * 9 + 5) * 3]);
        assert!(
            centre < 255 && beside > 0 && beside < centre,
            "{centre} {beside}"
        );
    }
}
