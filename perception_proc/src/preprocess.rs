//! Network inputs from frame pixels, exactly as training made them
//! (`training/untangle_train/common.py: preprocess`): value = (pixel / 255 - 0.5) / 0.25 in
//! float32, RGB channel order, NCHW. The same float32 operations in the same order give the same
//! bits, so a 256-entry table computed once is exact.

use bus::messages::PixelPoint;

use crate::models::CROP_PX;

/// The normalised value of every byte, computed with training's float32 operations.
pub struct Normaliser {
    table: [f32; 256],
}

impl Default for Normaliser {
    fn default() -> Self {
        Self::new()
    }
}

impl Normaliser {
    pub fn new() -> Self {
        let mut table = [0.0f32; 256];
        for (v, t) in table.iter_mut().enumerate() {
            *t = (v as f32 / 255.0f32 - 0.5f32) / 0.25f32;
        }
        Self { table }
    }

    pub fn value(&self, byte: u8) -> f32 {
        self.table[byte as usize]
    }

    /// Interleaved RGB8 `width` x `height` -> planar [3, height, width] into `out`.
    pub fn frame(&self, rgb: &[u8], width: usize, height: usize, out: &mut [f32]) {
        let plane = width * height;
        assert!(
            rgb.len() >= plane * 3 && out.len() >= plane * 3,
            "caller sizes the buffers"
        );
        let (r, rest) = out.split_at_mut(plane);
        let (g, b) = rest.split_at_mut(plane);
        for (i, px) in rgb[..plane * 3].chunks_exact(3).enumerate() {
            r[i] = self.table[px[0] as usize];
            g[i] = self.table[px[1] as usize];
            b[i] = self.table[px[2] as usize];
        }
    }

    /// The CROP_PX x CROP_PX crop with top-left `origin` of an RGB8 frame -> planar [3, 60, 60].
    pub fn crop(&self, rgb: &[u8], width: usize, origin: [usize; 2], out: &mut [f32]) {
        let plane = CROP_PX * CROP_PX;
        let (r, rest) = out[..plane * 3].split_at_mut(plane);
        let (g, b) = rest.split_at_mut(plane);
        for y in 0..CROP_PX {
            let row = ((origin[1] + y) * width + origin[0]) * 3;
            for (x, px) in rgb[row..row + CROP_PX * 3].chunks_exact(3).enumerate() {
                let i = y * CROP_PX + x;
                r[i] = self.table[px[0] as usize];
                g[i] = self.table[px[1] as usize];
                b[i] = self.table[px[2] as usize];
            }
        }
    }
}

/// Top-left pixel of the CROP_PX crop centred nearest `centre`, clamped inside a `width` x
/// `height` frame (the rule datagen cut LOKI's training crops by). `centre` must be finite.
pub fn crop_origin(centre: PixelPoint, width: usize, height: usize) -> [usize; 2] {
    let half = CROP_PX as f64 / 2.0;
    let clamp =
        |v: f64, size: usize| (v - half).round().clamp(0.0, (size - CROP_PX) as f64) as usize;
    [
        clamp(centre.x as f64, width),
        clamp(centre.y as f64, height),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_training_normalisation() {
        let n = Normaliser::new();
        assert_eq!(n.value(0), -2.0);
        assert_eq!(n.value(255), 2.0);
        assert!((n.value(128) - ((128.0 / 255.0 - 0.5) / 0.25) as f32).abs() < 1e-6);
    }

    #[test]
    fn frame_is_planar_rgb() {
        let n = Normaliser::new();
        // 2 x 1 image: red then blue.
        let rgb = [255, 0, 0, 0, 0, 255];
        let mut out = [0.0f32; 6];
        n.frame(&rgb, 2, 1, &mut out);
        assert_eq!(out, [2.0, -2.0, -2.0, -2.0, -2.0, 2.0]);
    }

    #[test]
    fn crops_are_clamped_at_the_border() {
        assert_eq!(
            crop_origin(PixelPoint::new(320.4, 240.6), 640, 480),
            [290, 211]
        );
        assert_eq!(crop_origin(PixelPoint::new(2.0, 470.0), 640, 480), [0, 420]);
        assert_eq!(crop_origin(PixelPoint::new(-50.0, 1e6), 640, 480), [0, 420]);
        assert_eq!(crop_origin(PixelPoint::new(639.9, 0.0), 640, 480), [580, 0]);
    }

    #[test]
    fn crop_reads_the_right_pixels() {
        let (w, h) = (100usize, 80usize);
        // Red channel = x, green = y.
        let mut rgb = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                rgb[(y * w + x) * 3] = x as u8;
                rgb[(y * w + x) * 3 + 1] = y as u8;
            }
        }
        let n = Normaliser::new();
        let mut out = vec![0.0f32; 3 * CROP_PX * CROP_PX];
        n.crop(&rgb, w, [7, 11], &mut out);
        let plane = CROP_PX * CROP_PX;
        assert_eq!(out[0], n.value(7));
        assert_eq!(out[plane], n.value(11));
        let last = plane - 1;
        assert_eq!(out[last], n.value(7 + 59));
        assert_eq!(out[plane + last], n.value(11 + 59));
    }
}
