//! A pinhole camera over the table. Its nominal pose is top-down: the optical axis is the table's
//! -z, the camera centre stands `camera_height_m` above the table point under the principal
//! point, image u runs with table x and image v against table y. A point above the table is
//! nearer the camera, so it appears farther from the principal point than its foot on the table
//! (perspective). [`CameraPose`] moves and turns it from there: a camera knocked out of place,
//! which the stack's registration must find.

use crate::Point;

/// Image size of the stack's camera.
pub const DEFAULT_WIDTH: u32 = 640;
pub const DEFAULT_HEIGHT: u32 = 480;

/// Where the camera stands against its nominal top-down pose: moved by `offset_m` (table frame)
/// and turned by `tilt_rad`, a rotation vector in the camera's own frame (x along image u, y
/// along image v, z the optical axis). Zero: the nominal camera.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CameraPose {
    pub offset_m: Point,
    pub tilt_rad: Point,
}

/// A 3x3 rotation, rows first.
pub type Rotation = [[f64; 3]; 3];

/// The rotation of rotation vector `w` (Rodrigues).
pub fn rotation_from_vector(w: Point) -> Rotation {
    let angle = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    if angle < 1e-15 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = [w[0] / angle, w[1] / angle, w[2] / angle];
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [
            t * k[0] * k[0] + c,
            t * k[0] * k[1] - s * k[2],
            t * k[0] * k[2] + s * k[1],
        ],
        [
            t * k[0] * k[1] + s * k[2],
            t * k[1] * k[1] + c,
            t * k[1] * k[2] - s * k[0],
        ],
        [
            t * k[0] * k[2] - s * k[1],
            t * k[1] * k[2] + s * k[0],
            t * k[2] * k[2] + c,
        ],
    ]
}

fn apply(r: &Rotation, v: Point) -> Point {
    [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

fn apply_transposed(r: &Rotation, v: Point) -> Point {
    [0, 1, 2].map(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

/// The nominal camera's axes in the table frame (its x, y, z as columns): x with table x, y
/// against table y, z (the optical axis) down. Its own inverse.
const NOMINAL: Rotation = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Pixel of the optical axis; the table origin lies under it.
    pub principal: [f64; 2],
    /// Height of the nominal camera centre above the table, metres.
    pub camera_height_m: f64,
    /// Where it stands against the nominal pose.
    pub pose: CameraPose,
}

impl CameraModel {
    /// A 640x480 camera that sees `pixels_per_metre_at_table` pixels per metre on the table
    /// plane, with the table origin at `principal_point`, `camera_height_m` above the table.
    pub fn top_down(
        pixels_per_metre_at_table: f64,
        principal_point: [f64; 2],
        camera_height_m: f64,
    ) -> Self {
        Self {
            width: DEFAULT_WIDTH,
            height: DEFAULT_HEIGHT,
            focal_px: pixels_per_metre_at_table * camera_height_m,
            principal: principal_point,
            camera_height_m,
            pose: CameraPose::default(),
        }
    }

    /// The camera centre in the table frame.
    pub fn centre(&self) -> Point {
        let o = self.pose.offset_m;
        [o[0], o[1], self.camera_height_m + o[2]]
    }

    /// The camera's axes in the table frame, as columns (x along image u, y along image v, z
    /// the optical axis): a table-frame direction d is `R^T d` in the camera's frame.
    pub fn rotation_in_table(&self) -> Rotation {
        let tilt = rotation_from_vector(self.pose.tilt_rad);
        [0, 1, 2].map(|i| [0, 1, 2].map(|j| (0..3).map(|k| NOMINAL[i][k] * tilt[k][j]).sum()))
    }

    /// A table-frame point in the camera's frame (z: its depth along the optical axis).
    pub fn to_camera(&self, p: Point) -> Point {
        let c = self.centre();
        apply_transposed(
            &self.rotation_in_table(),
            [p[0] - c[0], p[1] - c[1], p[2] - c[2]],
        )
    }

    /// Pixels per metre on the table plane (z = 0), under the camera centre.
    pub fn pixels_per_metre_at_table(&self) -> f64 {
        self.pixels_per_metre_at(0.0)
    }

    /// Pixels per metre at height `z` above the table, at the depth of a point that high under
    /// the camera centre (what the renderer sizes the cable and the tools by; a tilt of a few
    /// degrees changes it by under a thousandth across the view).
    pub fn pixels_per_metre_at(&self, z: f64) -> f64 {
        self.focal_px / (self.centre()[2] - z)
    }

    /// Pixel (u, v) of a table-frame point. Meaningful for points in front of the camera;
    /// [`Self::check`] and the renderer refuse points at or above its height.
    pub fn project(&self, p: Point) -> [f64; 2] {
        let c = self.to_camera(p);
        // As f / depth, then times the offset: for the nominal pose this is, bit for bit, the
        // top-down formula the kept datasets were rendered and labelled with.
        let s = self.focal_px / c[2];
        [self.principal[0] + s * c[0], self.principal[1] + s * c[1]]
    }

    /// The table point (z = 0) seen at pixel (u, v).
    pub fn unproject_table(&self, u: f64, v: f64) -> Point {
        if self.pose == CameraPose::default() {
            // The top-down formula, bit for bit (the kept datasets' labels).
            let s = self.pixels_per_metre_at_table();
            return [
                (u - self.principal[0]) / s,
                -(v - self.principal[1]) / s,
                0.0,
            ];
        }
        let ray = [
            (u - self.principal[0]) / self.focal_px,
            (v - self.principal[1]) / self.focal_px,
            1.0,
        ];
        let d = apply(&self.rotation_in_table(), ray);
        let c = self.centre();
        // The camera looks down (check()): d[2] < 0 for every pixel of its image.
        let t = -c[2] / d[2];
        [c[0] + t * d[0], c[1] + t * d[1], 0.0]
    }

    /// Why this camera cannot render, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        let finite = self.focal_px.is_finite()
            && self.camera_height_m.is_finite()
            && self.principal.iter().all(|v| v.is_finite())
            && self
                .pose
                .offset_m
                .iter()
                .chain(&self.pose.tilt_rad)
                .all(|v| v.is_finite());
        if !finite || self.focal_px <= 0.0 || self.camera_height_m <= 0.0 {
            return Err(format!(
                "focal {} px, height {} m, principal point {:?}: must be finite and positive",
                self.focal_px, self.camera_height_m, self.principal
            ));
        }
        let tilt = self.pose.tilt_rad;
        let tilt = (tilt[0] * tilt[0] + tilt[1] * tilt[1] + tilt[2] * tilt[2]).sqrt();
        if tilt > 0.5 || self.centre()[2] <= 0.0 {
            return Err(format!(
                "pose {:?}: the camera must stay above the table, turned less than 0.5 rad from looking straight down",
                self.pose
            ));
        }
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(format!(
                "image size {}x{}: must be 1..=16384 on each side",
                self.width, self.height
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stack_camera() -> CameraModel {
        CameraModel::top_down(2666.7, [320.0, 240.0], 0.6)
    }

    #[test]
    fn table_points_follow_the_calibration() {
        let c = stack_camera();
        let p = c.project([0.12, 0.09, 0.0]);
        assert!(
            (p[0] - 640.0).abs() < 0.01 && (p[1] - 0.0).abs() < 0.01,
            "{p:?}"
        );
        let back = c.unproject_table(p[0], p[1]);
        assert!((back[0] - 0.12).abs() < 1e-9 && (back[1] - 0.09).abs() < 1e-9);
    }

    #[test]
    fn raised_points_move_away_from_the_centre() {
        let c = stack_camera();
        let low = c.project([0.05, 0.0, 0.0]);
        let high = c.project([0.05, 0.0, 0.1]);
        assert!(high[0] > low[0] + 10.0, "{low:?} {high:?}");
    }

    /// The nominal pose is the top-down camera's formulas exactly; a moved camera sees the
    /// table where its pose says, and unprojects it back.
    #[test]
    fn a_moved_camera_projects_and_unprojects_consistently() {
        let c = stack_camera();
        for p in [[0.1, -0.05, 0.0], [0.02, 0.03, 0.04]] {
            let s = c.focal_px / (c.camera_height_m - p[2]);
            let want = [320.0 + s * p[0], 240.0 - s * p[1]];
            let got = c.project(p);
            assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9);
        }
        let mut moved = c;
        moved.pose = CameraPose {
            offset_m: [0.01, 0.0, 0.0],
            tilt_rad: [0.0, 2f64.to_radians(), 0.0],
        };
        assert!(moved.check().is_ok());
        // Turned about image v (y): the image shifts along u by about f * tan(2 deg).
        let o = moved.project([0.0, 0.0, 0.0]);
        let shift = c.focal_px * 2f64.to_radians().tan();
        assert!(
            (o[0] - (320.0 - 0.01 * c.focal_px / 0.6 - shift)).abs() < 1.0,
            "{o:?}"
        );
        for (u, v) in [(10.0, 20.0), (600.0, 400.0), (320.0, 240.0)] {
            let p = moved.unproject_table(u, v);
            let back = moved.project(p);
            assert!((back[0] - u).abs() < 1e-6 && (back[1] - v).abs() < 1e-6);
        }
        let r = moved.rotation_in_table();
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        assert!((det - 1.0).abs() < 1e-12, "a rotation");
    }

    #[test]
    fn bad_cameras_are_named() {
        let mut c = stack_camera();
        c.focal_px = f64::NAN;
        assert!(c.check().is_err());
        let mut c = stack_camera();
        c.width = 0;
        assert!(c.check().is_err());
        let mut c = stack_camera();
        c.pose.tilt_rad = [0.6, 0.0, 0.0];
        assert!(c.check().is_err());
        assert!(stack_camera().check().is_ok());
    }
}
