//! The contour analysis of Sec. V-B: grayscale, binary threshold, the external contours
//! (Suzuki et al. through OpenCV), the largest one passing the area filter as the cable P, its
//! centre p_c (the contour point nearest the mean p̄), its far-left and far-right points (nearest
//! w_l, w_r), and the checks of Eq. 5 (wedged in a gripper) and Eq. 6 (leaving the workspace).
//!
//! Pixel coordinates follow the rest of the stack: pixel i covers [i, i + 1), so a contour point
//! at integer pixel (x, y) is reported at its centre (x + 0.5, y + 0.5).

use bus::messages::{ContourAnalysis, PixelPoint};
use opencv::core::{Mat, Point, Vec3b, Vector};
use opencv::imgproc;
use opencv::prelude::*;
use stack_config::StackConfig;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContourParams {
    /// Grey level above which a pixel counts as cable (the cable is brighter than the table).
    pub threshold: u8,
    /// Contours enclosing less than this area (pixels) are noise, not the cable.
    pub min_area_px: f64,
    pub w_l: PixelPoint,
    pub w_c: PixelPoint,
    pub w_r: PixelPoint,
    /// Eq. 5: wedged when ||p_c - g|| is below this.
    pub wedge_threshold_px: f32,
    /// Eq. 6: leaving when ||p_c - w_c|| is above this.
    pub leaving_workspace_px: f32,
}

impl ContourParams {
    pub fn from_config(c: &StackConfig) -> Self {
        Self {
            // The config parser keeps the threshold in 0..=255.
            threshold: u8::try_from(c.perception.binary_threshold).unwrap_or(u8::MAX),
            min_area_px: c.perception.min_contour_area_px,
            w_l: c.workspace.w_l,
            w_c: c.workspace.w_c,
            w_r: c.workspace.w_r,
            wedge_threshold_px: c.planner.wedge_threshold_px as f32,
            leaving_workspace_px: c.planner.leaving_workspace_px as f32,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ContourError {
    #[error("frame size {width}x{height}: width and height must both be positive")]
    ZeroSize { width: u32, height: u32 },
    #[error("frame size {width}x{height} is larger than OpenCV can address")]
    TooLarge { width: u32, height: u32 },
    #[error(
        "frame buffer holds {got} bytes, expected {expected} for {width}x{height} RGB8 (no row padding)"
    )]
    BufferLength {
        width: u32,
        height: u32,
        expected: usize,
        got: usize,
    },
    #[error("{side} gripper pixel ({x}, {y}) is not finite")]
    NonFiniteGripper { side: &'static str, x: f32, y: f32 },
    #[error("opencv {operation} failed: {message}")]
    OpenCv {
        operation: &'static str,
        message: String,
    },
}

/// Wraps an OpenCV error with the step that raised it.
fn cv<T>(operation: &'static str, r: opencv::Result<T>) -> Result<T, ContourError> {
    r.map_err(|e| ContourError::OpenCv {
        operation,
        message: e.to_string(),
    })
}

/// Side of the closing's elliptic kernel, pixels (the simulated cable is about 13 px wide).
const CLOSE_PX: i32 = 7;

pub struct ContourAnalyzer {
    params: ContourParams,
    // Reused between calls: OpenCV keeps a destination's buffer when its size and type match,
    // so a steady-state frame allocates only inside find_contours and a Mat header per
    // contour read.
    gray: Mat,
    binary: Mat,
    closed: Mat,
    close_kernel: Mat,
    // One CV_32SC2 Mat per contour: reading a contour's points is then a borrowed slice, where
    // a Vector<Vector<Point>> would copy each contour out.
    contours: Vector<Mat>,
}

impl ContourAnalyzer {
    pub fn new(params: ContourParams) -> Self {
        // OpenCV's pool splits each call over every core, where physics, rendering and ONNX
        // Runtime run too: a split call waits for its slowest share, and live the stage took
        // 3 to 10 times its idle time. On one thread its time is its own. (Process-wide: the
        // analyser is OpenCV's only user in the perception loop.)
        let _ = opencv::core::set_num_threads(1);
        Self {
            params,
            gray: Mat::default(),
            binary: Mat::default(),
            closed: Mat::default(),
            close_kernel: imgproc::get_structuring_element_def(
                imgproc::MORPH_ELLIPSE,
                opencv::core::Size::new(CLOSE_PX, CLOSE_PX),
            )
            .unwrap_or_default(),
            contours: Vector::new(),
        }
    }

    /// Analyses one RGB8 frame (`width * height * 3` bytes, row-major, no padding) with the
    /// grippers' jaw pixels `g_l`, `g_r`. No contour passing the area filter gives
    /// `found == 0` and every other field at its default: that is an answer, not an error.
    pub fn analyse(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        g_l: PixelPoint,
        g_r: PixelPoint,
    ) -> Result<ContourAnalysis, ContourError> {
        let (rows, cols) = check_frame(rgb.len(), width, height)?;
        for (side, g) in [("left", g_l), ("right", g_r)] {
            if !g.is_finite() {
                return Err(ContourError::NonFiniteGripper {
                    side,
                    x: g.x,
                    y: g.y,
                });
            }
        }

        // A borrowed header over the caller's bytes: no copy of the frame.
        let frame = cv(
            "wrapping the frame",
            Mat::new_rows_cols_with_bytes::<Vec3b>(rows, cols, rgb),
        )?;
        cv(
            "cvt_color",
            imgproc::cvt_color_def(&frame, &mut self.gray, imgproc::COLOR_RGB2GRAY),
        )?;
        // THRESH_BINARY: strictly brighter than the threshold becomes 255 (cable).
        cv(
            "threshold",
            imgproc::threshold(
                &self.gray,
                &mut self.binary,
                f64::from(self.params.threshold),
                255.0,
                imgproc::THRESH_BINARY,
            ),
        )?;
        // Not a cost worth a budget line: one pass over a binary image.
        let bright_px = cv("count_non_zero", opencv::core::count_non_zero(&self.binary))? as u32;
        let nothing_found = ContourAnalysis {
            bright_px,
            ..Default::default()
        };
        if bright_px == 0 {
            return Ok(nothing_found);
        }
        // The closing and the contour search run only where there is something bright, plus the
        // kernel's reach: these two steps cost the most, and a cable covers a small part of the
        // frame. Outside that box the closed image is zero, as a full-frame closing leaves it.
        let bright = cv("bounding_rect", imgproc::bounding_rect(&self.binary))?;
        let roi = grown_within(bright, CLOSE_PX, cols, rows);
        self.clear_closed(rows, cols)?;
        // Closing: the cable's shaded flank and dark texture marks fall under the threshold in
        // places and would cut its outline into pieces; a closing narrower than the cable joins
        // them again without merging strands further apart than CLOSE_PX.
        let border = cv("morphology_ex", imgproc::morphology_default_border_value())?;
        {
            let binary_roi = cv("roi", Mat::roi(&self.binary, roi))?;
            let mut closed_roi = cv("roi", Mat::roi_mut(&mut self.closed, roi))?;
            cv(
                "morphology_ex",
                imgproc::morphology_ex(
                    &binary_roi,
                    &mut closed_roi,
                    imgproc::MORPH_CLOSE,
                    &self.close_kernel,
                    Point::new(-1, -1),
                    1,
                    // Isolated: the box is the whole image to the closing, and its outside is
                    // zero (nothing bright lies there), as the full frame's border is.
                    opencv::core::BORDER_CONSTANT | opencv::core::BORDER_ISOLATED,
                    border,
                ),
            )?;
        }
        // RETR_EXTERNAL: the cable's outline only, not the holes between its strands;
        // CHAIN_APPROX_NONE: every boundary pixel, so p_c and the far points lie on the cable.
        // The offset puts the box's contours back in frame coordinates.
        {
            let closed_roi = cv("roi", Mat::roi(&self.closed, roi))?;
            cv(
                "find_contours",
                imgproc::find_contours(
                    &closed_roi,
                    &mut self.contours,
                    imgproc::RETR_EXTERNAL,
                    imgproc::CHAIN_APPROX_NONE,
                    Point::new(roi.x, roi.y),
                ),
            )?;
        }

        // The largest contour passing the area filter is the cable P.
        let mut best: Option<(usize, f64)> = None;
        for (i, contour) in self.contours.iter().enumerate() {
            let area = cv("contour_area", imgproc::contour_area(&contour, false))?;
            let larger = best.is_none_or(|(_, a)| area > a);
            if area >= self.params.min_area_px && larger {
                best = Some((i, area));
            }
        }
        let Some((index, area)) = best else {
            return Ok(nothing_found);
        };
        let contour = cv("reading a contour", self.contours.get(index))?;
        let points = cv("reading a contour", contour.data_typed::<Point>())?;
        if points.is_empty() {
            // find_contours emits no empty contour; checked so nothing below divides by zero.
            return Ok(nothing_found);
        }

        let centre_of = |p: &Point| PixelPoint::new(p.x as f32 + 0.5, p.y as f32 + 0.5);
        // p̄ in f64: a long contour's sum of coordinates loses precision in f32.
        let (mut sx, mut sy) = (0.0f64, 0.0f64);
        for p in points {
            sx += f64::from(p.x) + 0.5;
            sy += f64::from(p.y) + 0.5;
        }
        let n = points.len() as f64;
        let mean = PixelPoint::new((sx / n) as f32, (sy / n) as f32);
        let p_c = centre_of(nearest(points, mean));
        let far_left = centre_of(nearest(points, self.params.w_l));
        let far_right = centre_of(nearest(points, self.params.w_r));

        let dist_left = p_c.distance(&g_l);
        let dist_right = p_c.distance(&g_r);
        let dist_centre = p_c.distance(&self.params.w_c);
        let mut axis_deg = [0.0f32; 3];
        let mut axis_valid = 0u32;
        for (i, p) in [p_c, far_left, far_right].iter().enumerate() {
            if let Some(a) = self.cable_axis_deg(*p) {
                axis_deg[i] = a;
                axis_valid |= 1 << i;
            }
        }
        Ok(ContourAnalysis {
            found: 1,
            area_px: area as f32,
            bright_px,
            centre: p_c,
            far_left,
            far_right,
            dist_gripper_left_px: dist_left,
            dist_gripper_right_px: dist_right,
            dist_workspace_centre_px: dist_centre,
            // Eq. 5, per side.
            wedged_left: u32::from(dist_left < self.params.wedge_threshold_px),
            wedged_right: u32::from(dist_right < self.params.wedge_threshold_px),
            // Eq. 6.
            leaving_workspace: u32::from(dist_centre > self.params.leaving_workspace_px),
            axis_deg,
            axis_valid,
        })
    }

    /// Sets the closed image to `rows` x `cols` of zeros, reusing its buffer.
    fn clear_closed(&mut self, rows: i32, cols: i32) -> Result<(), ContourError> {
        if self.closed.rows() != rows
            || self.closed.cols() != cols
            || self.closed.typ() != opencv::core::CV_8UC1
        {
            self.closed = cv(
                "zeros",
                Mat::zeros(rows, cols, opencv::core::CV_8UC1).and_then(|m| m.to_mat()),
            )?;
        } else {
            cv(
                "set_to",
                self.closed
                    .set_to_def(&opencv::core::Scalar::all(0.0))
                    .map(|_| ()),
            )?;
        }
        Ok(())
    }

    /// Orientation in degrees [0, 180) of the cable pixels (thresholded and closed, from the last
    /// [`Self::analyse`]) in the AXIS_WINDOW_PX square around `at`: their first principal axis,
    /// the analytic grasp planning of Sec. IV-B. None with too few cable pixels there.
    pub fn cable_axis_deg(&self, at: PixelPoint) -> Option<f32> {
        if !at.is_finite() {
            return None;
        }
        let (rows, cols) = (self.closed.rows(), self.closed.cols());
        let mask = self.closed.data_bytes().ok()?;
        let half = AXIS_WINDOW_PX / 2;
        let (cx, cy) = (at.x.floor() as i32, at.y.floor() as i32);
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
        for y in (cy - half).max(0)..(cy + half + 1).min(rows) {
            for x in (cx - half).max(0)..(cx + half + 1).min(cols) {
                if mask[(y * cols + x) as usize] != 0 {
                    let (fx, fy) = (f64::from(x), f64::from(y));
                    n += 1.0;
                    sx += fx;
                    sy += fy;
                    sxx += fx * fx;
                    syy += fy * fy;
                    sxy += fx * fy;
                }
            }
        }
        if n < 20.0 {
            return None;
        }
        let (mx, my) = (sx / n, sy / n);
        let (cxx, cyy, cxy) = (sxx / n - mx * mx, syy / n - my * my, sxy / n - mx * my);
        let deg = (0.5 * (2.0 * cxy).atan2(cxx - cyy))
            .to_degrees()
            .rem_euclid(180.0);
        Some(deg as f32)
    }
}

/// `r` grown by `margin` on every side, clipped to the `cols` x `rows` image.
fn grown_within(r: opencv::core::Rect, margin: i32, cols: i32, rows: i32) -> opencv::core::Rect {
    let x0 = (r.x - margin).max(0);
    let y0 = (r.y - margin).max(0);
    let x1 = (r.x + r.width + margin).min(cols);
    let y1 = (r.y + r.height + margin).min(rows);
    opencv::core::Rect::new(x0, y0, x1 - x0, y1 - y0)
}

/// Side of the window of [`ContourAnalyzer::cable_axis_deg`], pixels (LOKI's crop).
const AXIS_WINDOW_PX: i32 = 60;

/// Checks the frame's size against the buffer; gives (rows, cols) for OpenCV.
fn check_frame(len: usize, width: u32, height: u32) -> Result<(i32, i32), ContourError> {
    if width == 0 || height == 0 {
        return Err(ContourError::ZeroSize { width, height });
    }
    let too_large = ContourError::TooLarge { width, height };
    let (Ok(rows), Ok(cols)) = (i32::try_from(height), i32::try_from(width)) else {
        return Err(too_large);
    };
    let Some(expected) = (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(3))
    else {
        return Err(too_large);
    };
    if len != expected {
        return Err(ContourError::BufferLength {
            width,
            height,
            expected,
            got: len,
        });
    }
    Ok((rows, cols))
}

/// The point of a non-empty contour whose pixel centre is nearest `target` (the first on ties).
fn nearest(points: &[Point], target: PixelPoint) -> &Point {
    let (tx, ty) = (f64::from(target.x), f64::from(target.y));
    let d2 = |p: &Point| {
        let dx = f64::from(p.x) + 0.5 - tx;
        let dy = f64::from(p.y) + 0.5 - ty;
        dx * dx + dy * dy
    };
    let mut best = &points[0];
    let mut best_d2 = d2(best);
    for p in &points[1..] {
        let d = d2(p);
        if d < best_d2 {
            best = p;
            best_d2 = d;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::messages::{FRAME_HEIGHT, FRAME_WIDTH};
    use opencv::core::{CV_8UC3, Rect, Scalar};

    const W: u32 = FRAME_WIDTH;
    const H: u32 = FRAME_HEIGHT;
    /// Gripper pixels far from anything drawn, for tests that are not about Eq. 5.
    const AWAY: PixelPoint = PixelPoint::new(-1000.0, -1000.0);

    fn analyzer() -> ContourAnalyzer {
        ContourAnalyzer::new(ContourParams::from_config(
            &StackConfig::defaults().unwrap(),
        ))
    }

    /// A dark table (grey 30) to draw on; channel order R, G, B as the analyser reads it.
    fn table(w: u32, h: u32) -> Mat {
        Mat::new_rows_cols_with_default(h as i32, w as i32, CV_8UC3, Scalar::all(30.0)).unwrap()
    }

    const BRIGHT: f64 = 200.0;

    fn bytes(img: &Mat) -> Vec<u8> {
        img.data_bytes().unwrap().to_vec()
    }

    fn rect(img: &mut Mat, x0: i32, y0: i32, x1: i32, y1: i32, grey: f64) {
        // Pixels x0..=x1, y0..=y1.
        let r = Rect::new(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
        imgproc::rectangle(
            img,
            r,
            Scalar::all(grey),
            imgproc::FILLED,
            imgproc::LINE_8,
            0,
        )
        .unwrap();
    }

    fn circle(img: &mut Mat, cx: i32, cy: i32, radius: i32, thickness: i32) {
        imgproc::circle(
            img,
            Point::new(cx, cy),
            radius,
            Scalar::all(BRIGHT),
            thickness,
            imgproc::LINE_8,
            0,
        )
        .unwrap();
    }

    fn run(img: &Mat, g_l: PixelPoint, g_r: PixelPoint) -> ContourAnalysis {
        let (w, h) = (img.cols() as u32, img.rows() as u32);
        analyzer().analyse(&bytes(img), w, h, g_l, g_r).unwrap()
    }

    /// Grey level of the pixel a reported (centre) coordinate falls in.
    fn grey_at(rgb: &[u8], w: u32, p: PixelPoint) -> u8 {
        let i = (p.y.floor() as usize * w as usize + p.x.floor() as usize) * 3;
        rgb[i]
    }

    fn near(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn centre_is_the_contour_point_nearest_the_mean() {
        // Pixels 200..=439 x 230..=249: the boundary's mean is (320, 240), the nearest boundary
        // pixel centres lie on the top or bottom edge, 9.5 px away.
        let mut img = table(W, H);
        rect(&mut img, 200, 230, 439, 249, BRIGHT);
        let a = run(&img, AWAY, AWAY);
        assert_eq!(a.found, 1);
        assert!(near(a.centre.x, 320.0, 0.5), "{a:?}");
        assert!(near((a.centre.y - 240.0).abs(), 9.5, 1e-4), "{a:?}");
        assert_eq!(grey_at(&bytes(&img), W, a.centre), BRIGHT as u8);
        // The polygon through the boundary pixel centres: 239 x 19.
        assert!(near(a.area_px, 239.0 * 19.0, 1e-3), "{a:?}");
    }

    #[test]
    fn centre_is_projected_onto_the_cable() {
        // A ring: the mean of its outline is the hole's centre, on the table; p_c must be on
        // the ring's outer edge, about 90 px from there.
        let mut img = table(W, H);
        circle(&mut img, 320, 240, 80, 20);
        let a = run(&img, AWAY, AWAY);
        assert_eq!(a.found, 1);
        assert_eq!(grey_at(&bytes(&img), W, a.centre), BRIGHT as u8, "{a:?}");
        let r = a.centre.distance(&PixelPoint::new(320.5, 240.5));
        assert!(
            near(r, 90.0, 2.0),
            "p_c {r} px from the ring's centre: {a:?}"
        );
    }

    #[test]
    fn far_points_are_the_extremes_towards_w_l_and_w_r() {
        // w_l = (120, 240), w_r = (520, 240) by default: the bar's upper corners are nearest.
        let mut img = table(W, H);
        rect(&mut img, 150, 280, 489, 319, BRIGHT);
        let a = run(&img, AWAY, AWAY);
        assert_eq!(a.found, 1);
        assert_eq!(a.far_left, PixelPoint::new(150.5, 280.5), "{a:?}");
        assert_eq!(a.far_right, PixelPoint::new(489.5, 280.5), "{a:?}");
    }

    #[test]
    fn wedge_check_eq5_per_side() {
        let mut img = table(W, H);
        rect(&mut img, 250, 230, 389, 249, BRIGHT);
        let p_c = run(&img, AWAY, AWAY).centre;
        let at = |dx: f32, dy: f32| PixelPoint::new(p_c.x + dx, p_c.y + dy);
        let (close, far) = (at(6.0, -8.0), at(-24.0, 32.0)); // 10 px and 40 px from p_c

        let a = run(&img, close, far);
        assert!(
            near(a.dist_gripper_left_px, 10.0, 1e-3) && near(a.dist_gripper_right_px, 40.0, 1e-3)
        );
        assert_eq!((a.wedged_left, a.wedged_right), (1, 0), "{a:?}");

        let a = run(&img, far, close);
        assert_eq!((a.wedged_left, a.wedged_right), (0, 1), "{a:?}");

        let a = run(&img, far, far);
        assert_eq!((a.wedged_left, a.wedged_right), (0, 0), "{a:?}");

        let a = run(&img, close, close);
        assert_eq!((a.wedged_left, a.wedged_right), (1, 1), "{a:?}");
    }

    #[test]
    fn leaving_workspace_check_eq6() {
        // w_c = (320, 240) by default; a disc of radius 30 there, then 250 px to the right.
        let mut img = table(W, H);
        circle(&mut img, 320, 240, 30, imgproc::FILLED);
        let a = run(&img, AWAY, AWAY);
        assert_eq!(a.found, 1);
        assert!(a.dist_workspace_centre_px < 32.0, "{a:?}");
        assert_eq!(a.leaving_workspace, 0);

        let mut img = table(W, H);
        circle(&mut img, 570, 240, 30, imgproc::FILLED);
        let a = run(&img, AWAY, AWAY);
        assert_eq!(a.found, 1);
        assert!(near(a.dist_workspace_centre_px, 250.0, 32.0), "{a:?}");
        assert_eq!(a.leaving_workspace, 1);
    }

    #[test]
    fn no_contour_gives_found_zero() {
        let empty = table(W, H);
        assert_eq!(run(&empty, AWAY, AWAY), ContourAnalysis::default());

        // A blob of about 200 px^2 is under the 400 px^2 filter; one of about 700 passes.
        let mut small = table(W, H);
        circle(&mut small, 300, 200, 8, imgproc::FILLED);
        let a = run(&small, AWAY, AWAY);
        assert_eq!(a.found, 0);
        // Its pixels are still counted: the frame's brightness is measured whether or not a
        // contour passes.
        assert!(a.bright_px > 150 && a.bright_px < 250, "{a:?}");
        assert_eq!(
            a,
            ContourAnalysis {
                bright_px: a.bright_px,
                ..Default::default()
            }
        );
        let mut larger = table(W, H);
        circle(&mut larger, 300, 200, 15, imgproc::FILLED);
        assert_eq!(run(&larger, AWAY, AWAY).found, 1);
    }

    #[test]
    fn largest_passing_contour_is_the_cable() {
        let mut img = table(W, H);
        circle(&mut img, 100, 100, 15, imgproc::FILLED);
        circle(&mut img, 400, 300, 40, imgproc::FILLED);
        let a = run(&img, AWAY, AWAY);
        assert_eq!(a.found, 1);
        let area = std::f32::consts::PI * 40.0 * 40.0;
        assert!(near(a.area_px, area, 0.06 * area), "{a:?}");
        assert!(
            a.centre.distance(&PixelPoint::new(400.5, 300.5)) < 41.0,
            "{a:?}"
        );
    }

    #[test]
    fn threshold_is_strict_and_channels_are_read_as_rgb() {
        // Grey exactly at the threshold (100) is table, one level above is cable.
        let mut at = table(W, H);
        rect(&mut at, 200, 200, 260, 260, 100.0);
        assert_eq!(run(&at, AWAY, AWAY).found, 0);
        let mut above = table(W, H);
        rect(&mut above, 200, 200, 260, 260, 101.0);
        assert_eq!(run(&above, AWAY, AWAY).found, 1);

        // R, G, B = 60, 60, 255 is grey 82 read as RGB, but 118 if read as BGR.
        let mut blue = table(W, H);
        let r = Rect::new(200, 200, 61, 61);
        let colour = Scalar::new(60.0, 60.0, 255.0, 0.0);
        imgproc::rectangle(&mut blue, r, colour, imgproc::FILLED, imgproc::LINE_8, 0).unwrap();
        assert_eq!(run(&blue, AWAY, AWAY).found, 0);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let mut an = analyzer();
        let frame = vec![0u8; (W * H * 3) as usize];
        let ok = PixelPoint::new(10.0, 10.0);

        let e = an.analyse(&frame[1..], W, H, ok, ok).unwrap_err();
        assert!(matches!(e, ContourError::BufferLength { got, .. } if got == frame.len() - 1));
        assert!(
            e.to_string().contains("921599 bytes, expected 921600"),
            "{e}"
        );

        let e = an.analyse(&frame, W, H + 1, ok, ok).unwrap_err();
        assert!(matches!(e, ContourError::BufferLength { .. }), "{e}");

        for (w, h) in [(0, H), (W, 0), (0, 0)] {
            let e = an.analyse(&[], w, h, ok, ok).unwrap_err();
            assert!(matches!(e, ContourError::ZeroSize { .. }), "{e}");
        }

        let e = an.analyse(&[], u32::MAX, u32::MAX, ok, ok).unwrap_err();
        assert!(matches!(e, ContourError::TooLarge { .. }), "{e}");

        let nan = PixelPoint::new(f32::NAN, 3.0);
        let inf = PixelPoint::new(1.0, f32::INFINITY);
        let e = an.analyse(&frame, W, H, nan, ok).unwrap_err();
        assert!(e.to_string().starts_with("left gripper pixel"), "{e}");
        let e = an.analyse(&frame, W, H, ok, inf).unwrap_err();
        assert!(e.to_string().starts_with("right gripper pixel"), "{e}");

        // The analyser still works after errors.
        assert_eq!(an.analyse(&frame, W, H, ok, ok).unwrap().found, 0);
    }

    #[test]
    fn reused_buffers_follow_the_frame_size() {
        let mut an = analyzer();
        let mut small = table(320, 240);
        rect(&mut small, 100, 100, 159, 139, BRIGHT);
        let mut full = table(W, H);
        rect(&mut full, 100, 100, 159, 139, BRIGHT);
        let a1 = an.analyse(&bytes(&small), 320, 240, AWAY, AWAY).unwrap();
        let a2 = an.analyse(&bytes(&full), W, H, AWAY, AWAY).unwrap();
        let a3 = an.analyse(&bytes(&small), 320, 240, AWAY, AWAY).unwrap();
        assert_eq!(a1.found, 1);
        assert_eq!(a1, a2);
        assert_eq!(a1, a3);
    }

    /// The default world's knot (tier and seed of the shipped config) as the live sim camera
    /// renders it, with its cable mask.
    fn default_sim_frame() -> (Vec<u8>, Vec<u8>) {
        use sim::cable::CableParams;
        use sim::knots::Tier;
        use sim::{Appearance, Scene, render, render_labels};

        let config = StackConfig::defaults().unwrap();
        let tier = Tier::from_number(config.world.tier).unwrap();
        let params = CableParams::default();
        let knot = test_support::knots::knot(tier, config.world.seed);
        let camera = calibration::sim_camera::camera_from_calibration(&config.calibration).unwrap();
        let scene = Scene {
            nodes: knot.cable.positions(),
            radius: params.radius,
            grippers: [None, None], // at their home poses, out of view
        };
        let appearance = Appearance::from_seed(config.world.seed);
        let mut rgb = vec![0u8; (W * H * 3) as usize];
        render(&scene, &appearance, &camera, 0, &mut rgb).unwrap();
        let mut mask = vec![0u8; (W * H) as usize];
        let mut segment = vec![0u16; (W * H) as usize];
        render_labels(&scene, &camera, &mut mask, &mut segment).unwrap();
        (rgb, mask)
    }

    fn grey(rgb: &[u8], w: u32, h: u32) -> Vec<u8> {
        let m = Mat::new_rows_cols_with_bytes::<Vec3b>(h as i32, w as i32, rgb).unwrap();
        let mut g = Mat::default();
        imgproc::cvt_color_def(&m, &mut g, imgproc::COLOR_RGB2GRAY).unwrap();
        g.data_bytes().unwrap().to_vec()
    }

    #[test]
    fn analyses_the_rendered_default_sim_cable() {
        let (rgb, mask) = default_sim_frame();
        let config = StackConfig::defaults().unwrap();
        let t = config.perception.binary_threshold as u8;
        let a = analyzer().analyse(&rgb, W, H, AWAY, AWAY).unwrap();
        assert_eq!(a.found, 1, "{a:?}");
        // The knot lies at the workspace centre.
        assert_eq!(a.leaving_workspace, 0, "{a:?}");

        // The thresholded and closed frame's 8-connected pieces (find_contours follows
        // 8-connected outlines): the three points lie on one piece, and that piece is cable.
        let binary: Vec<u8> = grey(&rgb, W, H)
            .iter()
            .map(|&v| if v > t { 255 } else { 0 })
            .collect();
        let bm = Mat::new_rows_cols_with_bytes::<u8>(H as i32, W as i32, &binary).unwrap();
        let kernel = imgproc::get_structuring_element_def(
            imgproc::MORPH_ELLIPSE,
            opencv::core::Size::new(CLOSE_PX, CLOSE_PX),
        )
        .unwrap();
        let mut closed = Mat::default();
        imgproc::morphology_ex_def(&bm, &mut closed, imgproc::MORPH_CLOSE, &kernel).unwrap();
        let mut labels = Mat::default();
        imgproc::connected_components(&closed, &mut labels, 8, opencv::core::CV_32S).unwrap();
        let labels = labels.data_typed::<i32>().unwrap();
        let idx = |p: PixelPoint| p.y.floor() as usize * W as usize + p.x.floor() as usize;
        let piece = labels[idx(a.centre)];
        assert_ne!(piece, 0, "p_c {:?} is not above the threshold", a.centre);
        assert_eq!(labels[idx(a.far_left)], piece);
        assert_eq!(labels[idx(a.far_right)], piece);
        let pixels: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == piece).collect();
        let on_cable = pixels.iter().filter(|&&i| mask[i] != 0).count();
        // Loose fibres at the ends are drawn but not in the mask.
        assert!(
            on_cable * 100 >= pixels.len() * 95,
            "{on_cable} of {}",
            pixels.len()
        );

        // p_c lies on the piece's outline: a 4-neighbour is outside the piece.
        let (cx, cy) = (a.centre.x.floor() as usize, a.centre.y.floor() as usize);
        let outside = |x: usize, y: usize| {
            x >= W as usize || y >= H as usize || labels[y * W as usize + x] != piece
        };
        assert!(
            outside(cx + 1, cy)
                || outside(cx.wrapping_sub(1), cy)
                || outside(cx, cy + 1)
                || outside(cx, cy.wrapping_sub(1)),
            "p_c {:?} is inside the piece",
            a.centre
        );

        // The far points are the piece's nearest pixels to w_l and w_r (the nearest pixels of a
        // region to a point outside it lie on its outline).
        for (far, w) in [
            (a.far_left, config.workspace.w_l),
            (a.far_right, config.workspace.w_r),
        ] {
            let best = pixels
                .iter()
                .map(|&i| {
                    let x = (i % W as usize) as f32 + 0.5;
                    let y = (i / W as usize) as f32 + 0.5;
                    PixelPoint::new(x, y).distance(&w)
                })
                .fold(f32::INFINITY, f32::min);
            let d = far.distance(&w);
            assert!(near(d, best, 1e-3), "{far:?}: {d} vs {best}");
        }
    }

    #[test]
    fn principal_axis_follows_the_cable() {
        // A bright diagonal bar at 30 degrees (image coordinates, y down).
        let (w, h) = (640usize, 480usize);
        let mut img = Mat::new_rows_cols_with_default(
            h as i32,
            w as i32,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(20.0),
        )
        .unwrap();
        let a = 30f64.to_radians();
        let (x0, y0) = (320.0, 240.0);
        let p1 = Point::new((x0 - 100.0 * a.cos()) as i32, (y0 - 100.0 * a.sin()) as i32);
        let p2 = Point::new((x0 + 100.0 * a.cos()) as i32, (y0 + 100.0 * a.sin()) as i32);
        imgproc::line(
            &mut img,
            p1,
            p2,
            opencv::core::Scalar::all(230.0),
            12,
            imgproc::LINE_8,
            0,
        )
        .unwrap();
        let rgb = img.data_bytes().unwrap().to_vec();
        let mut an = analyzer();
        let r = an.analyse(&rgb, w as u32, h as u32, AWAY, AWAY).unwrap();
        assert_eq!(r.found, 1);
        let axis = an.cable_axis_deg(PixelPoint::new(320.0, 240.0)).unwrap();
        assert!((axis - 30.0).abs() < 2.0, "{axis}");
        assert_eq!(r.axis_valid & 1, 1);
        assert!((r.axis_deg[0] - 30.0).abs() < 3.0, "{:?}", r.axis_deg);
        // Far from any cable: no axis.
        assert!(an.cable_axis_deg(PixelPoint::new(30.0, 30.0)).is_none());
    }
}
