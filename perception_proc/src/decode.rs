//! Model outputs to answers, line by line as `training/untangle_train/common.py` decodes them:
//! heatmap argmax with parabolic sub-pixel refinement and a confidence, LOKI's angle, and the
//! density probability of the siamese SPiDERMan scores.

/// Sub-pixel step of HULK's heatmaps: its logits are upsampled x4 from 160 x 120.
pub const HULK_DECODE_STEP: usize = 4;
pub const LOKI_DECODE_STEP: usize = 1;

/// A decoded heatmap peak, pixel-centre convention (pixel i covers [i, i + 1)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    pub x: f64,
    pub y: f64,
    /// Softmax probability mass within `step` pixels of the peak.
    pub confidence: f64,
}

/// A model gave NaN or infinity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotFinite;

/// Spatial-softmax logits of one `height` x `width` map -> its peak:
/// 1. the first maximum in row-major order (numpy's argmax);
/// 2. per axis, a parabola through the logits `step` pixels either side,
///    d = step (a - c) / (2 (a - 2b + c)) when a - 2b + c < 0 and both neighbours exist, clamped
///    to +-step;
/// 3. point = (i + 0.5 + dx, j + 0.5 + dy);
/// 4. confidence = softmax mass in rows j-step..=j+step and columns i-step..=i+step.
pub fn decode_heatmap(
    map: &[f32],
    height: usize,
    width: usize,
    step: usize,
) -> Result<Peak, NotFinite> {
    debug_assert_eq!(map.len(), height * width);
    let mut best = 0usize;
    let mut top = f64::NEG_INFINITY;
    for (k, &v) in map.iter().enumerate() {
        if !v.is_finite() {
            return Err(NotFinite);
        }
        if (v as f64) > top {
            top = v as f64;
            best = k;
        }
    }
    let (j, i) = (best / width, best % width);
    let at = |jj: usize, ii: usize| map[jj * width + ii] as f64;
    let shift = |a: f64, b: f64, c: f64| {
        let den = a - 2.0 * b + c;
        if den >= 0.0 {
            0.0
        } else {
            (step as f64 * (a - c) / (2.0 * den)).clamp(-(step as f64), step as f64)
        }
    };
    let dx = if i >= step && i + step < width {
        shift(at(j, i - step), top, at(j, i + step))
    } else {
        0.0
    };
    let dy = if j >= step && j + step < height {
        shift(at(j - step, i), top, at(j + step, i))
    } else {
        0.0
    };
    let (j0, j1) = (j.saturating_sub(step), (j + step + 1).min(height));
    let (i0, i1) = (i.saturating_sub(step), (i + step + 1).min(width));
    let mut total = 0.0f64;
    let mut window = 0.0f64;
    for jj in 0..height {
        let row = &map[jj * width..(jj + 1) * width];
        let inside_rows = (j0..j1).contains(&jj);
        for (ii, &v) in row.iter().enumerate() {
            let e = (v as f64 - top).exp();
            total += e;
            if inside_rows && (i0..i1).contains(&ii) {
                window += e;
            }
        }
    }
    Ok(Peak {
        x: i as f64 + 0.5 + dx,
        y: j as f64 + 0.5 + dy,
        confidence: window / total,
    })
}

/// LOKI's (cos 2θ, sin 2θ), unnormalised -> θ in degrees in [0, 180).
pub fn decode_angle(cos2: f32, sin2: f32) -> Result<f64, NotFinite> {
    if !(cos2.is_finite() && sin2.is_finite()) {
        return Err(NotFinite);
    }
    let deg = (sin2 as f64).atan2(cos2 as f64).to_degrees() / 2.0;
    // numpy's mod: the result takes the divisor's sign; 180 itself can come out of -tiny + 180.
    let wrapped = deg.rem_euclid(180.0);
    Ok(if wrapped >= 180.0 { 0.0 } else { wrapped })
}

/// d(I1, I2) of the siamese density model: the probability that I1 is denser.
pub fn density_probability(score_first: f32, score_second: f32) -> f64 {
    1.0 / (1.0 + (-(score_first as f64 - score_second as f64)).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Logits of a Gaussian of `sigma` at (cx, cy): log of the density, a parabola.
    fn gaussian_logits(h: usize, w: usize, cx: f64, cy: f64, sigma: f64) -> Vec<f32> {
        let mut m = vec![0.0f32; h * w];
        for j in 0..h {
            for i in 0..w {
                let (x, y) = (i as f64 + 0.5 - cx, j as f64 + 0.5 - cy);
                m[j * w + i] = (-(x * x + y * y) / (2.0 * sigma * sigma)) as f32;
            }
        }
        m
    }

    #[test]
    fn sub_pixel_peak_of_a_gaussian_is_exact() {
        let m = gaussian_logits(60, 60, 31.3, 27.8, 1.5);
        let p = decode_heatmap(&m, 60, 60, 1).unwrap();
        assert!(
            (p.x - 31.3).abs() < 1e-3 && (p.y - 27.8).abs() < 1e-3,
            "{p:?}"
        );
        assert!(p.confidence > 0.3 && p.confidence <= 1.0);
        // HULK's step of 4 on a wide peak.
        let m = gaussian_logits(120, 160, 100.7, 40.2, 8.0);
        let p = decode_heatmap(&m, 120, 160, 4).unwrap();
        assert!(
            (p.x - 100.7).abs() < 1e-3 && (p.y - 40.2).abs() < 1e-3,
            "{p:?}"
        );
    }

    #[test]
    fn first_maximum_wins_and_borders_skip_refinement() {
        let mut m = vec![0.0f32; 12];
        m[5] = 3.0;
        m[7] = 3.0;
        let p = decode_heatmap(&m, 3, 4, 1).unwrap();
        // Index 5 = row 1, column 1; the left neighbour 0, right 0: den < 0 and symmetric.
        assert_eq!((p.x, p.y), (1.5, 1.5));
        let mut m = vec![0.0f32; 12];
        m[3] = 5.0; // row 0, last column: no neighbours on either axis's far side
        let p = decode_heatmap(&m, 3, 4, 1).unwrap();
        assert_eq!((p.x, p.y), (3.5, 0.5));
    }

    #[test]
    fn nan_is_refused() {
        let mut m = vec![0.0f32; 16];
        m[3] = f32::NAN;
        assert_eq!(decode_heatmap(&m, 4, 4, 1), Err(NotFinite));
        assert_eq!(decode_angle(f32::INFINITY, 0.0), Err(NotFinite));
    }

    #[test]
    fn angles_wrap_into_0_180() {
        let at = |deg: f64| {
            let r = (2.0 * deg).to_radians();
            decode_angle(r.cos() as f32, r.sin() as f32).unwrap()
        };
        assert!((at(30.0) - 30.0).abs() < 1e-4);
        assert!((at(170.0) - 170.0).abs() < 1e-4);
        assert!((at(-10.0) - 170.0).abs() < 1e-4);
        assert!((at(190.0) - 10.0).abs() < 1e-4);
        assert_eq!(decode_angle(1.0, 0.0).unwrap(), 0.0);
        let a = decode_angle(-1.0, -1e-9).unwrap();
        assert!((0.0..180.0).contains(&a));
    }

    #[test]
    fn density_probability_is_the_sigmoid_of_the_score_gap() {
        assert_eq!(density_probability(1.0, 1.0), 0.5);
        assert!(density_probability(3.0, 1.0) > 0.88);
        assert!(density_probability(1.0, 3.0) < 0.12);
    }
}
