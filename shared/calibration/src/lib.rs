//! Pixel <-> table calibration for a fixed top-down camera over a flat table: a homography
//! fitted from point pairs (pixel, table x/y) plus the table height, as DVRK.md describes
//! (touch points on the table with each PSM tip, find them in the image).

#[cfg(feature = "sim")]
pub mod sim_camera;

use nalgebra::{DMatrix, Matrix3, SymmetricEigen, Vector3};

/// Table coordinates in metres: x, y on the table plane, z = the table height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePoint {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("{pixel} pixel points but {table} table points: they must pair up")]
    CountMismatch { pixel: usize, table: usize },
    #[error("{0} point pairs, a homography needs at least 4")]
    TooFewPoints(usize),
    #[error("point pair {0} holds a NaN or infinite coordinate")]
    NotFinite(usize),
    #[error(
        "the points are degenerate (collinear or repeated): they do not determine a homography"
    )]
    Degenerate,
    #[error("the pixel {0:?} maps to infinity under this calibration")]
    AtInfinity([f64; 2]),
    #[error("the table point {0:?} lies behind the registered camera")]
    BehindCamera([f64; 2]),
}

/// A registered camera (what `register` found): a pinhole with its intrinsics, its centre and
/// its axes (x along image u, y along v, z its optical axis) in the table frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    pub focal_px: f64,
    pub principal: [f64; 2],
    pub centre: [f64; 3],
    /// The camera's axes in the table frame, as a rotation vector (axis times angle, rad).
    pub rotation: [f64; 3],
}

impl Pinhole {
    /// The pixel of table point `p`; None behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let r = nalgebra::Rotation3::new(Vector3::from(self.rotation));
        let q = r.inverse() * (Vector3::from(p) - Vector3::from(self.centre));
        if q.z <= 1e-9 {
            return None;
        }
        Some([
            self.principal[0] + self.focal_px * q.x / q.z,
            self.principal[1] + self.focal_px * q.y / q.z,
        ])
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pixel_to_table: Matrix3<f64>,
    table_to_pixel: Matrix3<f64>,
    pub table_height_m: f64,
    /// Root-mean-square reprojection error of the fitted points, pixels.
    pub rms_error_px: f64,
}

impl Calibration {
    /// Fits the homography by the normalised direct linear transform (Hartley): both point sets
    /// are centred and scaled before the fit, so a pixel scale of hundreds and a table scale of
    /// centimetres do not ruin the conditioning.
    pub fn fit(
        pixel: &[[f64; 2]],
        table: &[[f64; 2]],
        table_height_m: f64,
    ) -> Result<Self, CalibrationError> {
        if pixel.len() != table.len() {
            return Err(CalibrationError::CountMismatch {
                pixel: pixel.len(),
                table: table.len(),
            });
        }
        if pixel.len() < 4 {
            return Err(CalibrationError::TooFewPoints(pixel.len()));
        }
        if let Some(i) = (0..pixel.len())
            .find(|&i| !(pixel[i].iter().chain(table[i].iter())).all(|v| v.is_finite()))
        {
            return Err(CalibrationError::NotFinite(i));
        }
        let (tp, pixel_n) = normalise(pixel).ok_or(CalibrationError::Degenerate)?;
        let (tt, table_n) = normalise(table).ok_or(CalibrationError::Degenerate)?;
        let h_n = dlt(&pixel_n, &table_n)?;
        let tt_inv = tt.try_inverse().ok_or(CalibrationError::Degenerate)?;
        let pixel_to_table = tt_inv * h_n * tp;
        let table_to_pixel = pixel_to_table
            .try_inverse()
            .ok_or(CalibrationError::Degenerate)?;
        let mut cal = Self {
            pixel_to_table: pixel_to_table / pixel_to_table[(2, 2)],
            table_to_pixel: table_to_pixel / table_to_pixel[(2, 2)],
            table_height_m,
            rms_error_px: 0.0,
        };
        let mut sum_sq = 0.0;
        for (p, t) in pixel.iter().zip(table) {
            let back = cal
                .table_to_pixel(t[0], t[1])
                .ok_or(CalibrationError::Degenerate)?;
            sum_sq += (back[0] - p[0]).powi(2) + (back[1] - p[1]).powi(2);
        }
        cal.rms_error_px = (sum_sq / pixel.len() as f64).sqrt();
        Ok(cal)
    }

    /// The table point under pixel (u, v); an error for the horizon line of the homography.
    pub fn pixel_to_table(&self, u: f64, v: f64) -> Result<TablePoint, CalibrationError> {
        let [x, y] =
            apply(&self.pixel_to_table, u, v).ok_or(CalibrationError::AtInfinity([u, v]))?;
        Ok(TablePoint {
            x,
            y,
            z: self.table_height_m,
        })
    }

    /// The pixel over table point (x, y); None when it maps to infinity.
    pub fn table_to_pixel(&self, x: f64, y: f64) -> Option<[f64; 2]> {
        apply(&self.table_to_pixel, x, y)
    }

    /// Metres per pixel near pixel (u, v), the mean of the two axes: how far 1 px moves on the table.
    pub fn metres_per_pixel_at(&self, u: f64, v: f64) -> Result<f64, CalibrationError> {
        let o = self.pixel_to_table(u, v)?;
        let ux = self.pixel_to_table(u + 1.0, v)?;
        let vy = self.pixel_to_table(u, v + 1.0)?;
        let dx = ((ux.x - o.x).powi(2) + (ux.y - o.y).powi(2)).sqrt();
        let dy = ((vy.x - o.x).powi(2) + (vy.y - o.y).powi(2)).sqrt();
        Ok(0.5 * (dx + dy))
    }
}

impl Calibration {
    /// The pixel <-> table map of a registered camera at the table plane: a plane seen through
    /// a pinhole is a homography, fitted exactly from the camera's pixels of `table` points.
    pub fn from_pinhole(
        camera: &Pinhole,
        table: &[[f64; 2]],
        table_height_m: f64,
    ) -> Result<Self, CalibrationError> {
        let pixels = table
            .iter()
            .map(|t| {
                camera
                    .project([t[0], t[1], table_height_m])
                    .ok_or(CalibrationError::BehindCamera(*t))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Self::fit(&pixels, table, table_height_m)
    }
}

fn apply(h: &Matrix3<f64>, a: f64, b: f64) -> Option<[f64; 2]> {
    let p = h * Vector3::new(a, b, 1.0);
    if p.z.abs() < 1e-12 || !p.z.is_finite() {
        return None;
    }
    Some([p.x / p.z, p.y / p.z])
}

/// Centres the points on their mean and scales them to a mean distance of sqrt(2).
/// None when all points coincide.
fn normalise(points: &[[f64; 2]]) -> Option<(Matrix3<f64>, Vec<[f64; 2]>)> {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(sx, sy), p| (sx + p[0] / n, sy + p[1] / n));
    let mean_dist = points
        .iter()
        .map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if mean_dist < 1e-12 {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    let t = Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0);
    let out = points
        .iter()
        .map(|p| [s * (p[0] - mx), s * (p[1] - my)])
        .collect();
    Some((t, out))
}

/// The homography h with dst ~ h * src, from the null vector of the 2N x 9 DLT system.
/// The system must have rank 8: a second (near-)zero eigenvalue means the points leave the
/// homography undetermined (collinear points, repeated points).
fn dlt(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Matrix3<f64>, CalibrationError> {
    let mut a = DMatrix::<f64>::zeros(2 * src.len(), 9);
    for (i, (s, d)) in src.iter().zip(dst).enumerate() {
        let (x, y, u, v) = (s[0], s[1], d[0], d[1]);
        let r = 2 * i;
        a.row_mut(r)
            .copy_from_slice(&[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
    }
    let ata = a.transpose() * &a;
    let eig = SymmetricEigen::new(ata);
    let mut order: Vec<usize> = (0..9).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let largest = eig.eigenvalues[order[8]].max(f64::MIN_POSITIVE);
    if eig.eigenvalues[order[1]] / largest < 1e-10 {
        return Err(CalibrationError::Degenerate);
    }
    let h = eig.eigenvectors.column(order[0]);
    let m = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    if m.determinant().abs() < 1e-12 {
        return Err(CalibrationError::Degenerate);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    /// The simulated camera's default pose (0.6 m over the table centre, looking down, image u
    /// along +x, v along -y) gives the default calibration's map; the camera moved 1 cm along
    /// x moves every table point's pixel by 1 cm's worth.
    #[test]
    fn a_registered_pinhole_maps_the_table_as_its_camera_sees_it() {
        let table = [
            [-0.1, 0.08],
            [0.1, 0.08],
            [0.1, -0.08],
            [-0.1, -0.08],
            [0.0, 0.0],
        ];
        let down = Pinhole {
            focal_px: 1600.0,
            principal: [320.0, 240.0],
            centre: [0.0, 0.0, 0.6],
            rotation: [std::f64::consts::PI, 0.0, 0.0],
        };
        let map = Calibration::from_pinhole(&down, &table, 0.0).unwrap();
        assert!(map.rms_error_px < 1e-6);
        let p = map.pixel_to_table(0.0, 0.0).unwrap();
        assert!(
            (p.x + 0.12).abs() < 1e-9 && (p.y - 0.09).abs() < 1e-9,
            "{p:?}"
        );
        let moved = Pinhole {
            centre: [0.01, 0.0, 0.6],
            ..down
        };
        let map = Calibration::from_pinhole(&moved, &table, 0.0).unwrap();
        let p = map.pixel_to_table(320.0, 240.0).unwrap();
        assert!((p.x - 0.01).abs() < 1e-9 && p.y.abs() < 1e-9, "{p:?}");
        let up = Pinhole {
            rotation: [0.0; 3],
            ..down
        };
        assert_eq!(
            Calibration::from_pinhole(&up, &table, 0.0),
            Err(CalibrationError::BehindCamera(table[0]))
        );
    }

    use super::*;

    /// A camera looking down with a slight tilt: a true perspective homography.
    fn truth() -> Matrix3<f64> {
        Matrix3::new(
            3.75e-4, 1.0e-5, -0.12, -2.0e-6, -3.70e-4, 0.089, 1.0e-6, 2.0e-6, 1.0,
        )
    }

    fn project(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
        apply(h, p[0], p[1]).unwrap()
    }

    fn grid() -> Vec<[f64; 2]> {
        let mut pts = vec![];
        for i in 0..5 {
            for j in 0..4 {
                pts.push([40.0 + 140.0 * i as f64, 40.0 + 130.0 * j as f64]);
            }
        }
        pts
    }

    /// Deterministic standard normal samples (xorshift + Box-Muller), no extra dependency.
    struct Gauss(u64);
    impl Gauss {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn next(&mut self) -> f64 {
            let (a, b) = (self.uniform().max(1e-300), self.uniform());
            (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        }
    }

    #[test]
    fn exact_points_round_trip() {
        let h = truth();
        let pixels = grid();
        let table: Vec<_> = pixels.iter().map(|p| project(&h, *p)).collect();
        let cal = Calibration::fit(&pixels, &table, 0.012).unwrap();
        assert!(cal.rms_error_px < 1e-6, "rms {}", cal.rms_error_px);
        for u in [0.0, 123.4, 320.0, 639.0] {
            for v in [0.0, 240.0, 479.0] {
                let t = cal.pixel_to_table(u, v).unwrap();
                assert_eq!(t.z, 0.012);
                let back = cal.table_to_pixel(t.x, t.y).unwrap();
                assert!((back[0] - u).abs() < 1e-6 && (back[1] - v).abs() < 1e-6);
                let expect = project(&h, [u, v]);
                assert!((t.x - expect[0]).abs() < 1e-9 && (t.y - expect[1]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn noisy_fit_stays_close_to_the_truth() {
        let h = truth();
        let mut noise = Gauss(0x9e3779b97f4a7c15);
        let clean = grid();
        let table: Vec<_> = clean.iter().map(|p| project(&h, *p)).collect();
        // 0.5 px of detection noise on each pixel coordinate.
        let noisy: Vec<_> = clean
            .iter()
            .map(|p| [p[0] + 0.5 * noise.next(), p[1] + 0.5 * noise.next()])
            .collect();
        let cal = Calibration::fit(&noisy, &table, 0.0).unwrap();
        assert!(
            cal.rms_error_px > 0.1 && cal.rms_error_px < 1.0,
            "rms {}",
            cal.rms_error_px
        );
        let mut worst: f64 = 0.0;
        for p in &clean {
            let t = cal.pixel_to_table(p[0], p[1]).unwrap();
            let e = project(&h, *p);
            worst = worst.max(((t.x - e[0]).powi(2) + (t.y - e[1]).powi(2)).sqrt());
        }
        // 0.5 px is about 0.19 mm on this table; a good fit stays well within 0.5 mm.
        assert!(worst < 5e-4, "worst table error {worst} m");
    }

    #[test]
    fn degenerate_point_sets_are_refused() {
        let line: Vec<[f64; 2]> = (0..6).map(|i| [10.0 * i as f64, 5.0 * i as f64]).collect();
        let table: Vec<[f64; 2]> = (0..6)
            .map(|i| [0.01 * i as f64, 0.02 * (i % 3) as f64])
            .collect();
        assert_eq!(
            Calibration::fit(&line, &table, 0.0),
            Err(CalibrationError::Degenerate)
        );
        let same = vec![[5.0, 5.0]; 4];
        assert_eq!(
            Calibration::fit(&same, &table[..4], 0.0),
            Err(CalibrationError::Degenerate)
        );
        assert_eq!(
            Calibration::fit(&line[..3], &table[..3], 0.0),
            Err(CalibrationError::TooFewPoints(3))
        );
        assert!(matches!(
            Calibration::fit(&line, &table[..5], 0.0),
            Err(CalibrationError::CountMismatch { .. })
        ));
        let mut bad = grid();
        bad[2][1] = f64::NAN;
        let t: Vec<_> = grid().iter().map(|p| project(&truth(), *p)).collect();
        assert_eq!(
            Calibration::fit(&bad, &t, 0.0),
            Err(CalibrationError::NotFinite(2))
        );
    }
}
