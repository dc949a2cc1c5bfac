//! The simulated camera image: a shaded cable (capsules between the node spheres, z-buffered so
//! an over-strand hides the under-strand), its soft shadow, the grippers in view and sensor
//! noise, rasterised over each primitive's bounding box only. Also the labels of the same view
//! (cable mask, segment ids) for datasets.
//!
//! Deterministic: the same scene, appearance, camera and frame index give the same bytes. No
//! allocation per pixel or per frame: the depth and shadow buffers live in a thread-local
//! scratch that is reused.

use std::cell::RefCell;

use crate::Point;
use crate::appearance::{Appearance, CableTexture};
use crate::camera::CameraModel;
use crate::rng::Rng;

/// Jaw length, from the pivot to the tip (the dVRK's large needle driver is about 9 mm).
pub const JAW_LENGTH_M: f64 = 0.009;
const JAW_RADIUS_PIVOT_M: f64 = 0.0013;
const JAW_RADIUS_TIP_M: f64 = 0.0007;
const WRIST_LENGTH_M: f64 = 0.007;
const WRIST_RADIUS_M: f64 = 0.0026;
const SHAFT_LENGTH_M: f64 = 0.15;
const SHAFT_RADIUS_M: f64 = 0.0042;
/// The shaft is cut this far below the camera, so it never reaches the image plane.
const SHAFT_CLEARANCE_M: f64 = 0.05;
const FIBRE_RADIUS_M: f64 = 0.00025;

/// A tool tip as the camera sees it (see `bus::messages::GripperPose`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperView {
    /// Tip of the closed jaws, table frame, metres.
    pub tip: Point,
    /// Direction the jaws point (wrist to tip); normalised by the renderer.
    pub approach: Point,
    /// Direction the jaws open along; made orthogonal to `approach` by the renderer.
    pub closing: Point,
    /// Opening angle between the jaws, radians.
    pub jaw_angle_rad: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Sphere centres, left end (index 0) to right end.
    pub nodes: &'a [Point],
    /// Cable radius, metres.
    pub radius: f64,
    /// Left and right tools; None when not drawn.
    pub grippers: [Option<GripperView>; 2],
}

#[derive(Debug, Clone, PartialEq)]
pub enum RenderError {
    BufferSize {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    EmptyCable,
    NotFinite(String),
    AboveCamera {
        node: usize,
        z: f64,
    },
    BadRadius(f64),
    BadGripper {
        gripper: usize,
        why: &'static str,
    },
    BadCamera(String),
    TooManyNodes(usize),
}

impl std::fmt::Display for RenderError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BufferSize {
                what,
                expected,
                got,
            } => write!(f, "{what} buffer holds {got} bytes, expected {expected}"),
            Self::EmptyCable => write!(f, "the cable has no nodes"),
            Self::NotFinite(what) => write!(f, "{what} holds a NaN or infinite value"),
            Self::AboveCamera { node, z } => {
                write!(f, "cable node {node} at z = {z} m is not below the camera")
            }
            Self::BadRadius(r) => write!(f, "cable radius {r} m: must be in (0, 0.05]"),
            Self::BadGripper { gripper, why } => write!(f, "gripper {gripper}: {why}"),
            Self::BadCamera(why) => write!(f, "camera: {why}"),
            Self::TooManyNodes(n) => write!(f, "{n} cable nodes: at most 65534"),
        }
    }
}

impl std::error::Error for RenderError {}

/// Renders the scene as RGB8 (stride 3 * width) into `out_rgb`.
pub fn render(
    scene: &Scene,
    appearance: &Appearance,
    camera: &CameraModel,
    frame_index: u64,
    out_rgb: &mut [u8],
) -> Result<(), RenderError> {
    let grippers = check(scene, camera)?;
    let (w, h) = (camera.width as usize, camera.height as usize);
    check_len("rgb", out_rgb.len(), w * h * 3)?;
    SCRATCH.with(|s| {
        let mut s = s.borrow_mut();
        s.prepare(w, h);
        let light = Light::new(appearance);
        draw_shadows(
            scene,
            &grippers,
            camera,
            appearance,
            &light,
            &mut s.shadow,
            w,
            h,
        );
        draw_table(appearance, camera, &light, &mut s, out_rgb);
        let depth = &mut s.depth;
        draw_cable(scene, camera, appearance, &light, depth, out_rgb, w, h);
        for g in grippers.iter().flatten() {
            draw_gripper(g, camera, &light, depth, out_rgb, w, h);
        }
    });
    add_noise(appearance, frame_index, out_rgb);
    Ok(())
}

/// Labels of the same view: `mask` 255 where the cable is visible, 0 elsewhere; `segment` the
/// index + 1 of the cable segment (node i to i + 1) on top at that pixel, 0 for background or a
/// gripper in front. Loose fibres at the ends are not labelled.
pub fn render_labels(
    scene: &Scene,
    camera: &CameraModel,
    mask: &mut [u8],
    segment: &mut [u16],
) -> Result<(), RenderError> {
    let grippers = check(scene, camera)?;
    let (w, h) = (camera.width as usize, camera.height as usize);
    check_len("mask", mask.len(), w * h)?;
    check_len("segment", segment.len(), w * h)?;
    mask.fill(0);
    segment.fill(0);
    SCRATCH.with(|s| {
        let mut s = s.borrow_mut();
        s.prepare(w, h);
        let depth = &mut s.depth;
        for_each_segment(scene, |i, a, b, _| {
            let cap = Capsule::new(camera, a, b, scene.radius, scene.radius);
            raster(&cap, w, h, |idx, hit| {
                if hit.height > depth[idx] {
                    depth[idx] = hit.height;
                    mask[idx] = 255;
                    segment[idx] = (i + 1) as u16;
                }
            });
        });
        for g in grippers.iter().flatten() {
            for part in gripper_parts(g, camera) {
                raster(&part.capsule, w, h, |idx, hit| {
                    if hit.height > depth[idx] {
                        depth[idx] = hit.height;
                        mask[idx] = 0;
                        segment[idx] = 0;
                    }
                });
            }
        }
    });
    Ok(())
}

fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), RenderError> {
    if got != expected {
        return Err(RenderError::BufferSize {
            what,
            expected,
            got,
        });
    }
    Ok(())
}

/// A gripper with its axes made unit and orthogonal.
#[derive(Debug, Clone, Copy)]
struct Tool {
    tip: Point,
    approach: Point,
    closing: Point,
    jaw_angle: f64,
}

fn check(scene: &Scene, camera: &CameraModel) -> Result<[Option<Tool>; 2], RenderError> {
    camera.check().map_err(RenderError::BadCamera)?;
    if scene.nodes.is_empty() {
        return Err(RenderError::EmptyCable);
    }
    if scene.nodes.len() > u16::MAX as usize - 1 {
        return Err(RenderError::TooManyNodes(scene.nodes.len()));
    }
    if !(scene.radius > 0.0 && scene.radius <= 0.05) {
        return Err(RenderError::BadRadius(scene.radius));
    }
    for (i, p) in scene.nodes.iter().enumerate() {
        if !p.iter().all(|v| v.is_finite()) {
            return Err(RenderError::NotFinite(format!("cable node {i}")));
        }
        if p[2] + scene.radius >= camera.camera_height_m * 0.9 {
            return Err(RenderError::AboveCamera { node: i, z: p[2] });
        }
    }
    let mut tools = [None, None];
    for (k, g) in scene.grippers.iter().enumerate() {
        let Some(g) = g else { continue };
        let all = g.tip.iter().chain(&g.approach).chain(&g.closing);
        if !(all.copied().all(f64::is_finite) && g.jaw_angle_rad.is_finite()) {
            return Err(RenderError::NotFinite(format!("gripper {k}")));
        }
        let approach = normalise(g.approach).ok_or(RenderError::BadGripper {
            gripper: k,
            why: "approach axis has zero length",
        })?;
        let c = g.closing;
        let along = dot(c, approach);
        let closing = normalise(sub(c, scale(approach, along))).ok_or(RenderError::BadGripper {
            gripper: k,
            why: "closing axis is zero or parallel to the approach axis",
        })?;
        if g.tip[2] >= camera.camera_height_m * 0.9 {
            return Err(RenderError::BadGripper {
                gripper: k,
                why: "tip is not below the camera",
            });
        }
        tools[k] = Some(Tool {
            tip: g.tip,
            approach,
            closing,
            jaw_angle: g.jaw_angle_rad.clamp(0.0, std::f64::consts::PI),
        });
    }
    Ok(tools)
}

#[derive(Default)]
struct Scratch {
    /// Height (metres above the table) of the nearest surface drawn at each pixel.
    depth: Vec<f32>,
    /// Light reaching the table at each pixel, 255 = unshadowed.
    shadow: Vec<u8>,
    /// Per column and per row factors of the table's pattern.
    cols: Vec<[f32; 3]>,
    rows: Vec<[f32; 3]>,
}

impl Scratch {
    fn prepare(&mut self, w: usize, h: usize) {
        self.depth.clear();
        self.depth.resize(w * h, f32::NEG_INFINITY);
        self.shadow.clear();
        self.shadow.resize(w * h, 255);
        self.cols.resize(w, [0.0; 3]);
        self.rows.resize(h, [0.0; 3]);
    }
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

struct Light {
    dir: Point,
    /// Blinn half vector between the light and the (vertical) view direction.
    half: Point,
    intensity: f64,
    ambient: f64,
}

impl Light {
    fn new(a: &Appearance) -> Self {
        let dir = normalise(a.light_dir).unwrap_or([0.0, 0.0, 1.0]);
        let half = normalise(add(dir, [0.0, 0.0, 1.0])).unwrap_or([0.0, 0.0, 1.0]);
        Self {
            dir,
            half,
            intensity: a.light_intensity,
            ambient: a.ambient,
        }
    }

    /// (diffuse + ambient, highlight) for a unit normal.
    fn shade(&self, n: Point, shininess: i32) -> (f64, f64) {
        let diffuse = dot(n, self.dir).max(0.0);
        let spec = dot(n, self.half).max(0.0).powi(shininess);
        (
            self.ambient + self.intensity * diffuse,
            self.intensity * spec,
        )
    }

    /// Where the shadow of `p` falls on the table.
    fn shadow_of(&self, p: Point) -> Point {
        let k = p[2] / self.dir[2].max(0.2);
        [p[0] - k * self.dir[0], p[1] - k * self.dir[1], 0.0]
    }
}

/// A capsule (two spheres and the cone between them) in the image: end pixels, radii in pixels
/// and metres, axis heights.
struct Capsule {
    a: [f64; 2],
    d: [f64; 2],
    inv_len2: f64,
    ra_px: f64,
    rb_px: f64,
    za: f64,
    zb: f64,
    ra_m: f64,
    rb_m: f64,
}

impl Capsule {
    fn new(cam: &CameraModel, a: Point, b: Point, ra_m: f64, rb_m: f64) -> Self {
        let pa = cam.project(a);
        let pb = cam.project(b);
        let d = [pb[0] - pa[0], pb[1] - pa[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        Self {
            a: pa,
            d,
            inv_len2: if len2 > 1e-12 { 1.0 / len2 } else { 0.0 },
            ra_px: ra_m * cam.pixels_per_metre_at(a[2]),
            rb_px: rb_m * cam.pixels_per_metre_at(b[2]),
            za: a[2],
            zb: b[2],
            ra_m,
            rb_m,
        }
    }

    /// Unit direction of the axis in the image.
    fn dir(&self) -> [f64; 2] {
        let s = self.inv_len2.sqrt();
        [self.d[0] * s, self.d[1] * s]
    }
}

/// What a pixel sees of a capsule.
struct Hit {
    /// Position along the axis, 0 at `a`, 1 at `b`.
    t: f64,
    /// Unit surface normal, table frame.
    normal: Point,
    /// Height of the surface, metres.
    height: f32,
}

/// Calls `visit(pixel index, hit)` for every pixel centre inside the capsule's outline.
fn raster(c: &Capsule, w: usize, h: usize, mut visit: impl FnMut(usize, &Hit)) {
    let r = c.ra_px.max(c.rb_px);
    let b = [c.a[0] + c.d[0], c.a[1] + c.d[1]];
    let x0 = (c.a[0].min(b[0]) - r).floor().max(0.0);
    let x1 = (c.a[0].max(b[0]) + r).ceil().min(w as f64);
    let y0 = (c.a[1].min(b[1]) - r).floor().max(0.0);
    let y1 = (c.a[1].max(b[1]) + r).ceil().min(h as f64);
    if !(x0 < x1 && y0 < y1) {
        return; // out of view (or NaN: never drawn)
    }
    let (x0, x1, y0, y1) = (x0 as usize, x1 as usize, y0 as usize, y1 as usize);
    for y in y0..y1 {
        let py = y as f64 + 0.5 - c.a[1];
        for x in x0..x1 {
            let px = x as f64 + 0.5 - c.a[0];
            let t = ((px * c.d[0] + py * c.d[1]) * c.inv_len2).clamp(0.0, 1.0);
            let ox = px - t * c.d[0];
            let oy = py - t * c.d[1];
            let rad = c.ra_px + t * (c.rb_px - c.ra_px);
            let d2 = ox * ox + oy * oy;
            if d2 >= rad * rad {
                continue;
            }
            let inv = 1.0 / rad;
            let nz = (1.0 - d2 * inv * inv).max(0.0).sqrt();
            let r_m = c.ra_m + t * (c.rb_m - c.ra_m);
            let hit = Hit {
                t,
                // Image v runs against table y.
                normal: [ox * inv, -oy * inv, nz],
                height: (c.za + t * (c.zb - c.za) + r_m * nz) as f32,
            };
            visit(y * w + x, &hit);
        }
    }
}

/// Calls `f(segment index, start, end, arc length at start)` for each segment; a single node
/// is one segment of zero length (a sphere).
fn for_each_segment(scene: &Scene, mut f: impl FnMut(usize, Point, Point, f64)) {
    let n = scene.nodes.len();
    let mut arc = 0.0;
    for i in 0..(n - 1).max(1) {
        let a = scene.nodes[i];
        let b = scene.nodes[(i + 1).min(n - 1)];
        f(i, a, b, arc);
        arc += norm(sub(b, a));
    }
}

#[allow(clippy::too_many_arguments)]
fn draw_shadows(
    scene: &Scene,
    grippers: &[Option<Tool>; 2],
    cam: &CameraModel,
    a: &Appearance,
    light: &Light,
    shadow: &mut [u8],
    w: usize,
    h: usize,
) {
    let strength = a.shadow_strength.clamp(0.0, 1.0);
    // A penumbra wider than the object: the shadow fades out towards its edge.
    let mut cast = |p: Point, q: Point, rp: f64, rq: f64| {
        let spread = 1.35;
        let cap = Capsule::new(
            cam,
            light.shadow_of(p),
            light.shadow_of(q),
            rp * spread,
            rq * spread,
        );
        raster(&cap, w, h, |idx, hit| {
            let core = hit.normal[2]; // 1 at the axis, 0 at the edge
            let lit = 1.0 - strength * core.min(0.7) / 0.7;
            let v = (lit * 255.0) as u8;
            if v < shadow[idx] {
                shadow[idx] = v;
            }
        });
    };
    for_each_segment(scene, |_, p, q, _| cast(p, q, scene.radius, scene.radius));
    for g in grippers.iter().flatten() {
        for part in gripper_parts(g, cam).iter().filter(|p| !p.is_shaft) {
            cast(part.from, part.to, part.capsule.ra_m, part.capsule.rb_m);
        }
    }
}

fn draw_table(a: &Appearance, cam: &CameraModel, light: &Light, s: &mut Scratch, out: &mut [u8]) {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let tau = std::f64::consts::TAU;
    let [lu, lv] = a.table_pattern_wavelength_px.map(|l| l.max(1.0));
    let [pu, pv] = a.table_pattern_phase;
    let amp = a.table_pattern_amplitude;
    // Separable terms (a product wave, two single waves and a vignette): per-pixel work is a
    // few multiplications.
    for (u, c) in s.cols.iter_mut().enumerate() {
        let x = u as f64;
        let e = (x - cam.principal[0]) / w as f64;
        *c = [
            (tau * x / lu + pu).cos() as f32,
            (0.5 * amp * (0.61 * tau * x / lv + pv).sin()) as f32,
            (1.0 - 0.25 * e * e) as f32,
        ];
    }
    let flat = light.shade([0.0, 0.0, 1.0], 1).0 * 0.85;
    for (v, r) in s.rows.iter_mut().enumerate() {
        let y = v as f64;
        let e = (y - cam.principal[1]) / h as f64;
        *r = [
            (amp * (tau * y / lv + pv).cos()) as f32,
            (0.5 * amp * (0.73 * tau * y / lu + pu).sin()) as f32,
            ((1.0 - 0.25 * e * e) * flat) as f32,
        ];
    }
    // Albedo times the shadow byte (0..255) gives the 8-bit value.
    let base = a.table_rgb.map(|c| c as f32);
    for (v, (row_out, row_shadow)) in out
        .chunks_exact_mut(3 * w)
        .zip(s.shadow.chunks_exact(w))
        .enumerate()
    {
        let r = s.rows[v];
        for ((px, c), &sh) in row_out.chunks_exact_mut(3).zip(&s.cols).zip(row_shadow) {
            let m = (1.0 + c[0] * r[0] + c[1] + r[1]) * c[2] * r[2] * sh as f32;
            px[0] = (base[0] * m) as u8;
            px[1] = (base[1] * m) as u8;
            px[2] = (base[2] * m) as u8;
        }
    }
}

fn write_rgb(out: &mut [u8], idx: usize, rgb: [f64; 3]) {
    let o = &mut out[3 * idx..3 * idx + 3];
    o[0] = rgb[0] as u8;
    o[1] = rgb[1] as u8;
    o[2] = rgb[2] as u8;
}

#[allow(clippy::too_many_arguments)]
fn draw_cable(
    scene: &Scene,
    cam: &CameraModel,
    a: &Appearance,
    light: &Light,
    depth: &mut [f32],
    out: &mut [u8],
    w: usize,
    h: usize,
) {
    let r = scene.radius;
    let cable = a.cable_rgb.map(|c| c * 255.0);
    let mark = a.cable_secondary_rgb.map(|c| c * 255.0);
    let spec = a.specular * 255.0;
    let quarter_turn = std::f64::consts::FRAC_PI_2;
    for_each_segment(scene, |_, p, q, arc| {
        let cap = Capsule::new(cam, p, q, r, r);
        let dir = cap.dir();
        let seg_len = norm(sub(q, p));
        raster(&cap, w, h, |idx, hit| {
            if hit.height <= depth[idx] {
                return;
            }
            depth[idx] = hit.height;
            let n = hit.normal;
            // Cable coordinates: arc length and angle around the axis seen from above.
            let s = arc + hit.t * seg_len;
            let across = (n[0] * dir[1] + n[1] * dir[0]).clamp(-1.0, 1.0);
            let angle = across * quarter_turn;
            let marked = match a.texture {
                CableTexture::Plain => false,
                CableTexture::Helix { pitch_m, duty } => {
                    frac(s / pitch_m + angle / std::f64::consts::TAU) < duty
                }
                CableTexture::Braid { pitch_m, duty } => {
                    let k = angle / std::f64::consts::TAU;
                    (frac(s / pitch_m + k) < duty) != (frac(s / pitch_m - k) < duty)
                }
                CableTexture::Tracer { half_width } => (across - 0.35).abs() < half_width,
            };
            let albedo = if marked { mark } else { cable };
            let (diffuse, highlight) = light.shade(n, 24);
            // Darker towards the silhouette: the rim sees less of the room.
            let rim = 0.75 + 0.25 * n[2];
            let k = diffuse * rim;
            write_rgb(
                out,
                idx,
                [
                    albedo[0] * k + spec * highlight,
                    albedo[1] * k + spec * highlight,
                    albedo[2] * k + spec * highlight,
                ],
            );
        });
    });
    draw_fibres(scene, cam, a, light, depth, out, w, h);
}

/// Loose fibres splaying out of each cut end.
#[allow(clippy::too_many_arguments)]
fn draw_fibres(
    scene: &Scene,
    cam: &CameraModel,
    a: &Appearance,
    light: &Light,
    depth: &mut [f32],
    out: &mut [u8],
    w: usize,
    h: usize,
) {
    let n = scene.nodes.len();
    if n < 2 || a.fray_fibres == 0 {
        return;
    }
    let r = scene.radius;
    let colour = a.cable_rgb.map(|c| (c * 1.1).min(1.0) * 255.0);
    for (end, inner, stream) in [(0, 1, 0u64), (n - 1, n - 2, 1)] {
        let e = scene.nodes[end];
        let Some(out_dir) = normalise(sub(e, scene.nodes[inner])) else {
            continue;
        };
        let side = normalise([-out_dir[1], out_dir[0], 0.0]).unwrap_or([0.0, 1.0, 0.0]);
        let mut rng = Rng::new(a.seed).fork(0xF1B2_E000 + stream);
        for _ in 0..a.fray_fibres {
            let spread = rng.uniform(-0.7, 0.7);
            let len = a.fray_length_m * rng.uniform(0.3, 1.0);
            let offset = rng.uniform(-0.7, 0.7) * r;
            let start = add(add(e, scale(out_dir, 0.6 * r)), scale(side, offset));
            let d = add(scale(out_dir, spread.cos()), scale(side, spread.sin()));
            let mut stop = add(start, scale(d, len));
            stop[2] = (e[2] - 0.6 * r).max(FIBRE_RADIUS_M);
            let cap = Capsule::new(cam, start, stop, FIBRE_RADIUS_M, FIBRE_RADIUS_M);
            raster(&cap, w, h, |idx, hit| {
                if hit.height <= depth[idx] {
                    return;
                }
                depth[idx] = hit.height;
                let (k, _) = light.shade(hit.normal, 1);
                write_rgb(out, idx, colour.map(|c| c * k));
            });
        }
    }
}

struct Part {
    from: Point,
    to: Point,
    capsule: Capsule,
    is_shaft: bool,
    /// Albedo 0..1 and highlight strength.
    albedo: f64,
    shine: f64,
}

/// The jaws, wrist and shaft of a tool as capsules.
fn gripper_parts(g: &Tool, cam: &CameraModel) -> [Part; 4] {
    let pivot = sub(g.tip, scale(g.approach, JAW_LENGTH_M));
    let half = 0.5 * g.jaw_angle;
    let jaw = |side: f64| {
        let d = add(
            scale(g.approach, half.cos()),
            scale(g.closing, side * half.sin()),
        );
        add(pivot, scale(d, JAW_LENGTH_M))
    };
    let wrist_end = sub(pivot, scale(g.approach, WRIST_LENGTH_M));
    let mut shaft_end = sub(wrist_end, scale(g.approach, SHAFT_LENGTH_M));
    let ceiling = cam.camera_height_m - SHAFT_CLEARANCE_M;
    if shaft_end[2] > ceiling {
        // Cut where the shaft would come too near the camera.
        let rise = wrist_end[2] - shaft_end[2];
        let k = if rise.abs() > 1e-9 {
            ((wrist_end[2] - ceiling) / rise).clamp(0.0, 1.0)
        } else {
            0.0
        };
        shaft_end = add(wrist_end, scale(sub(shaft_end, wrist_end), k));
    }
    let part = |from: Point, to: Point, ra: f64, rb: f64, is_shaft, albedo, shine| Part {
        from,
        to,
        capsule: Capsule::new(cam, from, to, ra, rb),
        is_shaft,
        albedo,
        shine,
    };
    [
        part(
            wrist_end,
            shaft_end,
            SHAFT_RADIUS_M,
            SHAFT_RADIUS_M,
            true,
            0.42,
            0.9,
        ),
        part(
            pivot,
            wrist_end,
            WRIST_RADIUS_M,
            WRIST_RADIUS_M,
            false,
            0.3,
            0.8,
        ),
        part(
            pivot,
            jaw(1.0),
            JAW_RADIUS_PIVOT_M,
            JAW_RADIUS_TIP_M,
            false,
            0.12,
            0.7,
        ),
        part(
            pivot,
            jaw(-1.0),
            JAW_RADIUS_PIVOT_M,
            JAW_RADIUS_TIP_M,
            false,
            0.12,
            0.7,
        ),
    ]
}

#[allow(clippy::too_many_arguments)]
fn draw_gripper(
    g: &Tool,
    cam: &CameraModel,
    light: &Light,
    depth: &mut [f32],
    out: &mut [u8],
    w: usize,
    h: usize,
) {
    // Slightly bluish steel, whatever the scene's colours.
    let tint = [0.95, 0.98, 1.05];
    for part in gripper_parts(g, cam) {
        raster(&part.capsule, w, h, |idx, hit| {
            if hit.height <= depth[idx] {
                return;
            }
            depth[idx] = hit.height;
            let (diffuse, highlight) = light.shade(hit.normal, 40);
            let base = part.albedo * diffuse * 255.0;
            let shine = part.shine * highlight * 255.0;
            write_rgb(out, idx, tint.map(|t| base * t + shine));
        });
    }
}

/// Adds sensor noise: a triangular distribution (sum of two uniform bytes) per channel from one
/// 64-bit hash per pixel of (seed, frame, pixel), so frames are reproducible bit for bit.
fn add_noise(a: &Appearance, frame_index: u64, out: &mut [u8]) {
    // The sum of two uniform bytes has a standard deviation of about 104.5.
    let k = (a.noise_sigma.clamp(0.0, 64.0) * 256.0 / 104.5) as i32;
    if k == 0 {
        return;
    }
    let base = mix64(a.seed ^ mix64(frame_index.wrapping_add(0x005E_ED0F_F00D)));
    for (i, px) in out.chunks_exact_mut(3).enumerate() {
        let hsh = mix64(base.wrapping_add((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)));
        for (c, v) in px.iter_mut().enumerate() {
            let b = hsh >> (16 * c);
            let n = (b & 0xff) as i32 + ((b >> 8) & 0xff) as i32 - 255;
            *v = (*v as i32 + ((n * k) >> 8)).clamp(0, 255) as u8;
        }
    }
}

/// SplitMix64's finaliser: a fast, well-mixed hash of one word.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn frac(x: f64) -> f64 {
    x - x.floor()
}

fn add(a: Point, b: Point) -> Point {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn scale(a: Point, k: f64) -> Point {
    [a[0] * k, a[1] * k, a[2] * k]
}

fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: Point) -> f64 {
    dot(a, a).sqrt()
}

fn normalise(a: Point) -> Option<Point> {
    let n = norm(a);
    (n > 1e-9 && n.is_finite()).then(|| scale(a, 1.0 / n))
}
