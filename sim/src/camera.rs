//! A top-down pinhole camera over the table: the optical axis is the table's -z, the camera
//! centre stands `camera_height_m` above the table point under the principal point, image u runs
//! with table x and image v against table y. A point above the table is nearer the camera, so it
//! appears farther from the principal point than its foot on the table (perspective).

use crate::Point;

/// Image size of the stack's camera.
pub const DEFAULT_WIDTH: u32 = 640;
pub const DEFAULT_HEIGHT: u32 = 480;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Pixel of the optical axis; the table origin lies under it.
    pub principal: [f64; 2],
    /// Height of the camera centre above the table, metres.
    pub camera_height_m: f64,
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
        }
    }

    /// Pixels per metre on the table plane (z = 0).
    pub fn pixels_per_metre_at_table(&self) -> f64 {
        self.focal_px / self.camera_height_m
    }

    /// Pixels per metre at height `z` above the table.
    pub fn pixels_per_metre_at(&self, z: f64) -> f64 {
        self.focal_px / (self.camera_height_m - z)
    }

    /// Pixel (u, v) of a table-frame point. Meaningful for points below the camera
    /// (z < camera_height_m); [`Self::check`] and the renderer refuse others.
    pub fn project(&self, p: Point) -> [f64; 2] {
        let s = self.pixels_per_metre_at(p[2]);
        [self.principal[0] + s * p[0], self.principal[1] - s * p[1]]
    }

    /// The table point (z = 0) seen at pixel (u, v).
    pub fn unproject_table(&self, u: f64, v: f64) -> Point {
        let s = self.pixels_per_metre_at_table();
        [
            (u - self.principal[0]) / s,
            -(v - self.principal[1]) / s,
            0.0,
        ]
    }

    /// Why this camera cannot render, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        let finite = self.focal_px.is_finite()
            && self.camera_height_m.is_finite()
            && self.principal.iter().all(|v| v.is_finite());
        if !finite || self.focal_px <= 0.0 || self.camera_height_m <= 0.0 {
            return Err(format!(
                "focal {} px, height {} m, principal point {:?}: must be finite and positive",
                self.focal_px, self.camera_height_m, self.principal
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

    #[test]
    fn bad_cameras_are_named() {
        let mut c = stack_camera();
        c.focal_px = f64::NAN;
        assert!(c.check().is_err());
        let mut c = stack_camera();
        c.width = 0;
        assert!(c.check().is_err());
        assert!(stack_camera().check().is_ok());
    }
}
