//! LOKI's synthetic crops (Fig. 3): two or three warped cylinders crossing near the centre of a
//! 60 x 60 pixel view, the top one carrying the grasp point. The strands are one chain of
//! spheres rendered by the simulator's renderer through a 60 x 60 camera of the stack's scale;
//! the chain's links between strands run outside the view.

use std::f64::consts::{PI, TAU};

use sim::rng::Rng;
use sim::{CameraModel, Point};

use crate::loops::{dist, lift_over_earlier, resample};
use crate::views::{grasp_angle_deg, render_cable};

/// Side of a crop, pixels (the paper's 60 x 60).
pub const CROP_PX: usize = 60;
/// Half-length of a strand, pixels: its ends lie outside the view.
const STRAND_HALF_PX: f64 = 62.0;
/// Radius of the links between strands, pixels, outside the view.
const LINK_RADIUS_PX: f64 = 85.0;

/// One rendered crop and its label.
pub struct CylinderCrop {
    pub rgb: Vec<u8>,
    pub angle_deg: f64,
    /// True grasp point minus the crop centre, pixels.
    pub offset: [f64; 2],
}

/// The 60 x 60 camera, with the frame camera's scale and height, centred on the table origin.
pub fn crop_camera(frame: &CameraModel) -> CameraModel {
    CameraModel {
        width: CROP_PX as u32,
        height: CROP_PX as u32,
        focal_px: frame.focal_px,
        principal: [CROP_PX as f64 / 2.0; 2],
        camera_height_m: frame.camera_height_m,
        // Looking straight down: the crop is about the cable's local shape, not the camera.
        pose: sim::camera::CameraPose::default(),
    }
}

/// A crop whose centre lies within `jitter_px` of the true grasp point.
pub fn cylinder_crop(
    frame_camera: &CameraModel,
    radius: f64,
    spacing: f64,
    jitter_px: f64,
    rng: &mut Rng,
) -> Result<CylinderCrop, String> {
    let camera = crop_camera(frame_camera);
    let m_per_px = 1.0 / camera.pixels_per_metre_at_table();
    let strands = if rng.unit() < 0.3 { 3 } else { 2 };
    // Bottom first; the last strand is on top and carries the grasp point.
    let mut dirs = vec![rng.uniform(0.0, PI)];
    while dirs.len() < strands {
        let d = rng.uniform(0.0, PI);
        let apart = dirs.iter().all(|&e| {
            let diff = (d - e).rem_euclid(PI);
            diff.min(PI - diff) > 25f64.to_radians()
        });
        if apart {
            dirs.push(d);
        }
    }
    let mut chain: Vec<[f64; 2]> = Vec::new();
    let mut top_range = 0..0;
    for (k, &dir) in dirs.iter().enumerate() {
        let through = [
            rng.uniform(-6.0, 6.0) * m_per_px,
            rng.uniform(-6.0, 6.0) * m_per_px,
        ];
        let strand = warped_strand(through, dir, m_per_px, rng);
        if let Some(&last) = chain.last() {
            link(&mut chain, last, strand[0], LINK_RADIUS_PX * m_per_px);
        }
        let start = chain.len();
        chain.extend_from_slice(&strand);
        if k + 1 == strands {
            top_range = start..chain.len();
        }
    }
    let dense_top: Vec<[f64; 2]> = chain[top_range.clone()].to_vec();
    let mut points = lift_over_earlier(&resample(&chain, spacing), radius);
    // Where the view looks: on the top strand, 5 to 22 pixels along it from where it crosses
    // the strand below (pull and hold points lie about that far from their crossings).
    let below = &chain[..top_range.start];
    let top = resample(&dense_top, spacing);
    let cross = (0..top.len())
        .min_by(|&a, &b| {
            let da = below
                .iter()
                .map(|q| dist(top[a], *q))
                .fold(f64::INFINITY, f64::min);
            let db = below
                .iter()
                .map(|q| dist(top[b], *q))
                .fold(f64::INFINITY, f64::min);
            da.total_cmp(&db)
        })
        .ok_or("empty top strand")?;
    let along = rng.uniform(5.0, 22.0) * m_per_px / spacing;
    let step = if rng.unit() < 0.5 { -along } else { along };
    let grasp_on_top = (cross as f64 + step)
        .round()
        .clamp(2.0, (top.len() - 3) as f64) as usize;
    let grasp_xy = top[grasp_on_top];
    // Centre the view on that point plus jitter.
    let centre = [
        grasp_xy[0] + rng.uniform(-jitter_px, jitter_px) * m_per_px,
        grasp_xy[1] + rng.uniform(-jitter_px, jitter_px) * m_per_px,
    ];
    for p in &mut points {
        p[0] -= centre[0];
        p[1] -= centre[1];
    }
    // The true grasp point: the foot of the perpendicular from the crop centre onto the top
    // strand's axis. Where along the strand a grasp should go cannot be seen in a crop of two
    // crossing cylinders; how far the centre is off the strand can.
    let first_top = points.len().saturating_sub(top.len());
    let (_, grasp, segment) = (first_top..points.len() - 1)
        .map(|k| {
            let (a, b) = (points[k], points[k + 1]);
            let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let len2 = (d[0] * d[0] + d[1] * d[1]).max(1e-18);
            let t = (-(a[0] * d[0] + a[1] * d[1]) / len2).clamp(0.0, 1.0);
            let q: Point = [a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]];
            (q[0].hypot(q[1]), q, k)
        })
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .ok_or("empty top strand")?;
    let uv = camera.project(grasp);
    let angle_deg = grasp_angle_deg(&points, segment, &camera);
    let mut rgb = vec![0u8; CROP_PX * CROP_PX * 3];
    render_cable(&points, radius, &camera, rng.next_u64(), &mut rgb)?;
    Ok(CylinderCrop {
        rgb,
        angle_deg,
        offset: [uv[0] - CROP_PX as f64 / 2.0, uv[1] - CROP_PX as f64 / 2.0],
    })
}

/// A strand through `through` along `dir`, warped by a sine across it.
fn warped_strand(through: [f64; 2], dir: f64, m_per_px: f64, rng: &mut Rng) -> Vec<[f64; 2]> {
    let amp = rng.uniform(0.0, 5.0) * m_per_px;
    let wavelength = rng.uniform(60.0, 160.0) * m_per_px;
    let phase = rng.uniform(0.0, TAU);
    let half = STRAND_HALF_PX * m_per_px;
    let (s, c) = dir.sin_cos();
    (0..=400)
        .map(|i| {
            let t = -half + 2.0 * half * i as f64 / 400.0;
            let w = amp * (TAU * t / wavelength + phase).sin();
            [through[0] + c * t - s * w, through[1] + s * t + c * w]
        })
        .collect()
}

/// A link from `a` to `b` outside the view: out to the link circle, along it, back in.
fn link(chain: &mut Vec<[f64; 2]>, a: [f64; 2], b: [f64; 2], radius: f64) {
    let (a0, a1) = (a[1].atan2(a[0]), b[1].atan2(b[0]));
    let mut sweep = (a1 - a0).rem_euclid(TAU);
    if sweep > PI {
        sweep -= TAU;
    }
    let n = 200;
    for i in 0..=n {
        let t = a0 + sweep * i as f64 / n as f64;
        chain.push([radius * t.cos(), radius * t.sin()]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crops_are_labelled_near_their_centre_and_differ_by_seed() {
        let frame = CameraModel::top_down(2666.7, [320.0, 240.0], 0.6);
        let mut seen = Vec::new();
        for seed in 0..6 {
            let mut rng = Rng::new(seed);
            let crop = cylinder_crop(&frame, 0.0025, 0.00225, 10.0, &mut rng).unwrap();
            // Jitter plus up to half a sphere spacing (the label is the nearest sphere).
            assert!(
                crop.offset.iter().all(|o| o.abs() <= 13.5),
                "{:?}",
                crop.offset
            );
            assert!((0.0..180.0).contains(&crop.angle_deg));
            // The label is the foot of the perpendicular: the offset runs along the jaws'
            // closing direction, across the strand.
            let a = crop.angle_deg.to_radians();
            let along_strand = crop.offset[0] * a.sin() - crop.offset[1] * a.cos();
            assert!(
                along_strand.abs() < 1.0,
                "offset {:?} angle {}",
                crop.offset,
                crop.angle_deg
            );
            // The cable is in the crop: its colour differs from the table's somewhere.
            let first = &crop.rgb[..3];
            assert!(
                crop.rgb
                    .chunks(3)
                    .any(|p| p.iter().zip(first).any(|(a, b)| a.abs_diff(*b) > 40))
            );
            seen.push(crop.rgb);
        }
        assert_ne!(seen[0], seen[1]);
    }
}
