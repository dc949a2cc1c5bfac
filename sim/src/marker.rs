//! The camera registration's marker: an ArUco marker (OpenCV's DICT_4X4_50, id 0) printed on a
//! white flag fixed to a tool, as jhu-dvrk/dvrk_camera_registration has one taped to the PSM.
//! The flag stands out from the shaft above the wrist, square to the shaft, facing back up it:
//! seen from above whenever the tool points down into the view.
//!
//! Drawn over the rendered scene (the flag is nearer the camera than the cable and the jaws),
//! each pixel the mean of 4x4 samples, so its edges fall where they should to a fraction of a
//! pixel.

use crate::Point;
use crate::camera::CameraModel;
use crate::render::GripperView;

/// DICT_4X4_50's marker 0 (OpenCV's bytes 181, 50), rows top to bottom, 1 white.
pub const MARKER_BITS: [[u8; 4]; 4] = [[1, 0, 1, 1], [0, 1, 0, 1], [0, 0, 1, 1], [0, 0, 1, 0]];
/// The marker's id in DICT_4X4_50.
pub const MARKER_ID: i32 = 0;
/// The marker's side, its black border included (6 cells of 4 mm).
pub const MARKER_SIDE_M: f64 = 0.024;
/// The white flag around it: one cell more on each side (the quiet zone a detector needs).
const FLAG_CELLS: f64 = 8.0;
/// Where the flag's centre sits on the tool: this far up the shaft from the jaw tip, and this
/// far out from the shaft's axis (along the approach axis crossed with the closing axis).
pub const FLAG_UP_M: f64 = 0.035;
pub const FLAG_OUT_M: f64 = 0.022;

/// The marker's pose in the table frame: its centre, and its axes (x to the right of the
/// printed marker, y down it); the printed side faces `x` cross `y`'s opposite, towards whoever
/// reads x right and y down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerPose {
    pub centre: Point,
    pub x_axis: Point,
    pub y_axis: Point,
}

fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: Point, b: Point) -> Point {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: Point, k: f64) -> Point {
    [a[0] * k, a[1] * k, a[2] * k]
}
fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: Point, b: Point) -> Point {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn normalise(a: Point) -> Option<Point> {
    let n = dot(a, a).sqrt();
    (n > 1e-12).then(|| scale(a, 1.0 / n))
}

impl MarkerPose {
    /// The flag on tool `g`: None for a tool whose axes are degenerate.
    pub fn on_tool(g: &GripperView) -> Option<Self> {
        let approach = normalise(g.approach)?;
        let closing = normalise(sub(g.closing, scale(approach, dot(g.closing, approach))))?;
        let out = cross(approach, closing);
        let centre = add(
            sub(g.tip, scale(approach, FLAG_UP_M)),
            scale(out, FLAG_OUT_M),
        );
        // Printed side towards the shaft's top: x, y and the approach axis right-handed.
        Some(Self {
            centre,
            x_axis: closing,
            y_axis: out,
        })
    }

    /// The marker's four corners (its black border's), table frame, in OpenCV's order:
    /// top-left, top-right, bottom-right, bottom-left.
    pub fn corners(&self) -> [Point; 4] {
        let h = MARKER_SIDE_M / 2.0;
        [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(x, y)| {
            add(
                self.centre,
                add(scale(self.x_axis, x), scale(self.y_axis, y)),
            )
        })
    }

    /// Grey level at marker-plane coordinates (x, y) from the centre, metres: the marker's
    /// cells, its white flag; None off the flag.
    fn shade(x: f64, y: f64) -> Option<f64> {
        let cell = MARKER_SIDE_M / 6.0;
        let (cx, cy) = (x / cell + 3.0, y / cell + 3.0);
        let margin = (FLAG_CELLS - 6.0) / 2.0;
        if cx < -margin || cy < -margin || cx >= 6.0 + margin || cy >= 6.0 + margin {
            return None;
        }
        if !(0.0..6.0).contains(&cx) || !(0.0..6.0).contains(&cy) {
            return Some(1.0);
        }
        let (col, row) = (cx as usize, cy as usize);
        if col == 0 || row == 0 || col == 5 || row == 5 {
            return Some(0.0);
        }
        Some(f64::from(MARKER_BITS[row - 1][col - 1]))
    }
}

/// White and black as the camera sees the printed flag (paper under the lab's light).
const WHITE: [f64; 3] = [235.0, 235.0, 230.0];
const BLACK: [f64; 3] = [25.0, 25.0, 28.0];
const SAMPLES: usize = 4;

/// Draws the flag and its marker over `rgb` (the camera's image, rows of RGB). A flag seen
/// edge-on or from behind is not drawn (its printed side faces away).
pub fn draw(marker: &MarkerPose, camera: &CameraModel, rgb: &mut [u8]) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if rgb.len() != w * h * 3 {
        return;
    }
    let normal = cross(marker.x_axis, marker.y_axis);
    let eye = camera.centre();
    // The printed side is seen when the camera is on the side the normal points away from
    // (x right and y down, read from in front: the normal points into the flag).
    if dot(normal, sub(marker.centre, eye)) <= 0.0 {
        return;
    }
    let reach = MARKER_SIDE_M / 6.0 * FLAG_CELLS / 2.0;
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y)| {
        camera.project(add(
            marker.centre,
            add(
                scale(marker.x_axis, x * reach),
                scale(marker.y_axis, y * reach),
            ),
        ))
    });
    let lo = |k: usize| corners.iter().map(|c| c[k]).fold(f64::INFINITY, f64::min);
    let hi = |k: usize| {
        corners
            .iter()
            .map(|c| c[k])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let (u0, u1) = (lo(0).floor().max(0.0), hi(0).ceil().min(w as f64 - 1.0));
    let (v0, v1) = (lo(1).floor().max(0.0), hi(1).ceil().min(h as f64 - 1.0));
    if !(u0 <= u1 && v0 <= v1) {
        return;
    }
    let r = camera.rotation_in_table();
    for v in v0 as usize..=v1 as usize {
        for u in u0 as usize..=u1 as usize {
            let (mut on, mut white) = (0usize, 0.0);
            for sv in 0..SAMPLES {
                for su in 0..SAMPLES {
                    let pu = u as f64 + (su as f64 + 0.5) / SAMPLES as f64 - 0.5;
                    let pv = v as f64 + (sv as f64 + 0.5) / SAMPLES as f64 - 0.5;
                    let ray_c = [
                        (pu - camera.principal[0]) / camera.focal_px,
                        (pv - camera.principal[1]) / camera.focal_px,
                        1.0,
                    ];
                    let d = [0, 1, 2].map(|i| dot(r[i], ray_c));
                    let denom = dot(normal, d);
                    if denom.abs() < 1e-12 {
                        continue;
                    }
                    let t = dot(normal, sub(marker.centre, eye)) / denom;
                    let p = sub(add(eye, scale(d, t)), marker.centre);
                    if let Some(g) = MarkerPose::shade(dot(p, marker.x_axis), dot(p, marker.y_axis))
                    {
                        on += 1;
                        white += g;
                    }
                }
            }
            if on == 0 {
                continue;
            }
            // Partly covered pixels blend with what is behind the flag's edge.
            let cover = on as f64 / (SAMPLES * SAMPLES) as f64;
            let g = white / on as f64;
            let i = (v * w + u) * 3;
            for (k, px) in rgb[i..i + 3].iter_mut().enumerate() {
                let flag = BLACK[k] + (WHITE[k] - BLACK[k]) * g;
                *px = (f64::from(*px) * (1.0 - cover) + flag * cover).round() as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn down_tool(tip: Point) -> GripperView {
        GripperView {
            tip,
            approach: [0.0, 0.0, -1.0],
            closing: [1.0, 0.0, 0.0],
            jaw_angle_rad: 0.3,
        }
    }

    #[test]
    fn a_tool_pointing_down_shows_its_flag_face_up() {
        let camera = CameraModel::top_down(2666.7, [320.0, 240.0], 0.6);
        let m = MarkerPose::on_tool(&down_tool([0.0, 0.0, 0.01])).unwrap();
        assert!((m.centre[2] - 0.045).abs() < 1e-12, "{m:?}");
        let mut rgb = vec![100u8; 640 * 480 * 3];
        draw(&m, &camera, &mut rgb);
        // The marker's border is black, the flag around it white, its centre a cell's colour.
        let at = |p: Point| {
            let uv = camera.project(p);
            rgb[(uv[1] as usize * 640 + uv[0] as usize) * 3]
        };
        let c = m.corners();
        let inside = |k: usize, f: f64| add(c[k], scale(sub(m.centre, c[k]), f));
        assert!(at(inside(0, 0.08)) < 40, "the black border");
        let outside = add(c[0], scale(sub(c[0], m.centre), 0.1));
        assert!(at(outside) > 220, "the white flag");
        let far = camera.project([0.1, 0.08, 0.0]);
        assert_eq!(
            rgb[(far[1] as usize * 640 + far[0] as usize) * 3],
            100,
            "the rest untouched"
        );
        // Seen from below (a tool pointing up), nothing is drawn.
        let mut up = down_tool([0.0, 0.0, 0.01]);
        up.approach = [0.0, 0.0, 1.0];
        let m = MarkerPose::on_tool(&up).unwrap();
        let mut rgb2 = vec![100u8; 640 * 480 * 3];
        draw(&m, &camera, &mut rgb2);
        assert!(rgb2.iter().all(|&b| b == 100));
    }
}
