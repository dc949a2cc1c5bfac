//! What a scene looks like, drawn from the episode's seed: the cable's colours and texture, its
//! frayed ends, the table, the light and the sensor noise. Varying these per episode keeps the
//! learned models from fitting one look; the draws are constrained so the cable always stands out
//! from the table (brighter in grey level too, which the contour analysis thresholds).

use crate::rng::Rng;

/// Pattern along the cable, in the cable's own coordinates (arc length, angle around the axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CableTexture {
    Plain,
    /// One helical stripe of the secondary colour (a twisted cable), `pitch_m` per turn.
    Helix {
        pitch_m: f64,
        duty: f64,
    },
    /// Two opposite helices (a braided sleeve).
    Braid {
        pitch_m: f64,
        duty: f64,
    },
    /// A stripe along the cable (a tracer stripe), `half_width` as a fraction of the radius.
    Tracer {
        half_width: f64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Appearance {
    pub seed: u64,
    /// Cable albedo, linear 0..1 per channel.
    pub cable_rgb: [f64; 3],
    /// Colour of the texture's marks.
    pub cable_secondary_rgb: [f64; 3],
    pub texture: CableTexture,
    /// Loose fibres drawn at each end (0: a clean cut).
    pub fray_fibres: u32,
    /// Longest fibre, metres.
    pub fray_length_m: f64,
    pub table_rgb: [f64; 3],
    /// Relative amplitude of the table's low-frequency pattern (stains, weave, uneven light).
    pub table_pattern_amplitude: f64,
    /// Wavelengths of the pattern in pixels, along u and v.
    pub table_pattern_wavelength_px: [f64; 2],
    /// Phases of the pattern, radians.
    pub table_pattern_phase: [f64; 2],
    /// Unit vector towards the light (z > 0).
    pub light_dir: [f64; 3],
    pub light_intensity: f64,
    pub ambient: f64,
    /// Strength of the cable's highlight, 0..1.
    pub specular: f64,
    /// Standard deviation of the sensor noise, grey levels.
    pub noise_sigma: f64,
    /// Darkness of the cable's shadow on the table, 0..1.
    pub shadow_strength: f64,
}

/// Rec. 601 luma of a linear 0..1 colour.
pub fn luma(c: [f64; 3]) -> f64 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

fn hsv(h: f64, s: f64, v: f64) -> [f64; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match h6 as u32 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl Appearance {
    pub fn from_seed(seed: u64) -> Self {
        let root = Rng::new(seed);
        let mut colours = root.fork(1);
        let (cable_rgb, table_rgb) = Self::draw_colours(&mut colours);
        let mut r = root.fork(2);
        // The marks stand out on the cable but never sink to the table's grey level.
        let floor = (luma(table_rgb) + 0.15) / luma(cable_rgb);
        let shade = r.uniform(0.55, 0.8).max(floor);
        let other = hsv(r.unit(), 0.8, 0.9);
        let secondary = if r.unit() < 0.5 && luma(other) - luma(table_rgb) >= 0.2 {
            other
        } else {
            cable_rgb.map(|c| c * shade)
        };
        let texture = match r.below(4) {
            0 => CableTexture::Plain,
            1 => CableTexture::Helix {
                pitch_m: r.uniform(0.004, 0.012),
                duty: r.uniform(0.15, 0.4),
            },
            2 => CableTexture::Braid {
                pitch_m: r.uniform(0.002, 0.005),
                duty: r.uniform(0.3, 0.5),
            },
            _ => CableTexture::Tracer {
                half_width: r.uniform(0.15, 0.35),
            },
        };
        let mut f = root.fork(3);
        let fray_fibres = if f.unit() < 0.3 {
            0
        } else {
            2 + f.below(7) as u32
        };
        let fray_length_m = f.uniform(0.0015, 0.005);
        let mut t = root.fork(4);
        let table_pattern_amplitude = t.uniform(0.02, 0.12);
        let table_pattern_wavelength_px = [t.uniform(150.0, 900.0), t.uniform(150.0, 900.0)];
        let table_pattern_phase = [
            t.uniform(0.0, std::f64::consts::TAU),
            t.uniform(0.0, std::f64::consts::TAU),
        ];
        let mut l = root.fork(5);
        let elevation = l.uniform(0.6, 1.4); // radians above the table
        let azimuth = l.uniform(0.0, std::f64::consts::TAU);
        let light_dir = [
            elevation.cos() * azimuth.cos(),
            elevation.cos() * azimuth.sin(),
            elevation.sin(),
        ];
        let mut n = root.fork(6);
        Self {
            seed,
            cable_rgb,
            cable_secondary_rgb: secondary,
            texture,
            fray_fibres,
            fray_length_m,
            table_rgb,
            table_pattern_amplitude,
            table_pattern_wavelength_px,
            table_pattern_phase,
            light_dir,
            light_intensity: l.uniform(0.75, 1.1),
            ambient: l.uniform(0.25, 0.45),
            specular: l.uniform(0.1, 0.45),
            noise_sigma: n.uniform(0.8, 5.0),
            shadow_strength: l.uniform(0.25, 0.55),
        }
    }

    /// A cable colour (bright saturated, or white / grey) and a darker table colour that it
    /// stands out from in hue and in grey level. Redrawn until both hold.
    fn draw_colours(r: &mut Rng) -> ([f64; 3], [f64; 3]) {
        for _ in 0..32 {
            let cable = if r.unit() < 0.3 {
                let v = r.uniform(0.62, 0.95);
                let tint = r.uniform(0.0, 0.06);
                hsv(r.unit(), tint, v)
            } else {
                hsv(r.unit(), r.uniform(0.65, 1.0), r.uniform(0.85, 1.0))
            };
            let table = match r.below(4) {
                0 => hsv(
                    r.uniform(0.28, 0.45),
                    r.uniform(0.3, 0.7),
                    r.uniform(0.2, 0.4),
                ), // green mat
                1 => hsv(
                    r.uniform(0.55, 0.66),
                    r.uniform(0.3, 0.7),
                    r.uniform(0.2, 0.4),
                ), // blue mat
                2 => hsv(
                    r.uniform(0.05, 0.1),
                    r.uniform(0.3, 0.6),
                    r.uniform(0.2, 0.35),
                ), // wood
                _ => hsv(0.0, 0.0, r.uniform(0.08, 0.3)), // grey / black
            };
            if luma(cable) >= 0.5
                && luma(cable) - luma(table) >= 0.25
                && distance(cable, table) >= 0.4
            {
                return (cable, table);
            }
        }
        ([0.9, 0.9, 0.88], [0.15, 0.16, 0.17])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn appearance_is_deterministic_and_varies() {
        assert_eq!(Appearance::from_seed(7), Appearance::from_seed(7));
        let a = Appearance::from_seed(1);
        let b = Appearance::from_seed(2);
        assert_ne!(a.cable_rgb, b.cable_rgb);
    }

    #[test]
    fn cable_always_stands_out_from_the_table() {
        for seed in 0..500 {
            let a = Appearance::from_seed(seed);
            assert!(
                luma(a.cable_rgb) - luma(a.table_rgb) >= 0.25,
                "seed {seed}: {a:?}"
            );
            assert!(a.light_dir[2] > 0.5, "seed {seed}");
            assert!(
                luma(a.cable_secondary_rgb) - luma(a.table_rgb) >= 0.1,
                "seed {seed}"
            );
            assert!(a.noise_sigma > 0.0 && a.noise_sigma < 6.0);
        }
    }
}
