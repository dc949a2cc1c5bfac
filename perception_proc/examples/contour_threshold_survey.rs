//! How well does a fixed grey threshold separate the rendered sim cable from the table? For each
//! seed: the settled knot (tier 1 + seed % 5, or the tier given), rendered as the live sim
//! camera renders it (the stack's calibration, the seed's appearance, no tools in view), then
//! the contour analysis at each threshold compared with the same analysis of the exact cable
//! mask (`sim::render_labels`). Per frame: grey-level percentiles of cable and table, the share
//! of cable pixels at or below 100, Otsu's threshold, and per threshold the distance of p_c and
//! of the worse far point from the mask's. Loose fibres are drawn but not in the mask, so a few
//! pixels of far-point error are expected even for a perfect threshold.
//!
//! Run: `cargo run -p perception_proc --example contour_threshold_survey -- [seeds] [t1,t2,..] [tier]`

use bus::messages::{FRAME_BYTES, FRAME_HEIGHT, FRAME_WIDTH, PixelPoint};
use clap::Parser;
use opencv::core::{Mat, Vec3b};
use opencv::imgproc;
use opencv::prelude::*;
use perception_proc::contour::{ContourAnalyzer, ContourParams};
use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use sim::{Appearance, Scene, render, render_labels};
use stack_config::StackConfig;

const W: u32 = FRAME_WIDTH;
const H: u32 = FRAME_HEIGHT;
const AWAY: PixelPoint = PixelPoint::new(-1000.0, -1000.0);

fn grey(rgb: &[u8]) -> opencv::Result<Vec<u8>> {
    let m = Mat::new_rows_cols_with_bytes::<Vec3b>(H as i32, W as i32, rgb)?;
    let mut g = Mat::default();
    imgproc::cvt_color_def(&m, &mut g, imgproc::COLOR_RGB2GRAY)?;
    Ok(g.data_bytes()?.to_vec())
}

fn otsu(grey: &[u8]) -> opencv::Result<u8> {
    let m = Mat::new_rows_cols_with_bytes::<u8>(H as i32, W as i32, grey)?;
    let mut out = Mat::default();
    let t = imgproc::threshold(
        &m,
        &mut out,
        0.0,
        255.0,
        imgproc::THRESH_BINARY | imgproc::THRESH_OTSU,
    )?;
    Ok(t as u8)
}

/// The nearest-rank quantile `q` of sorted `v`, for printing ("-" when there are none).
fn quantile(v: &[u8], q: f64) -> String {
    stats::nearest_rank(v, q).map_or("-".into(), |x| x.to_string())
}

/// The contour analysis at fixed grey thresholds against the exact cable mask.
#[derive(Parser)]
struct Args {
    /// Seeds 0 to N-1
    #[arg(default_value_t = 20)]
    seeds: u64,
    /// The thresholds to compare, comma separated
    #[arg(
        num_args = 1,
        value_delimiter = ',',
        default_value = "40,50,60,70,80,90,100,120"
    )]
    thresholds: Vec<u8>,
    /// Every seed's knot of this tier [default: tier 1 + seed % 5]
    #[arg(value_parser = clap::value_parser!(u32).range(1..=5))]
    tier: Option<u32>,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let (seeds, thresholds) = (args.seeds, args.thresholds);
    let fixed_tier = args.tier.and_then(Tier::from_number);
    let config = StackConfig::defaults()?;
    let camera = calibration::sim_camera::camera_from_calibration(&config.calibration)?;
    let params = CableParams::default();
    let base = ContourParams::from_config(&config);
    // Per threshold (Otsu's last): (p_c error, worse far-point error) per frame.
    let mut errors: Vec<Vec<(f32, f32)>> = vec![vec![]; thresholds.len() + 1];
    let mut rgb = vec![0u8; FRAME_BYTES];
    let mut mask = vec![0u8; (W * H) as usize];
    let mut segment = vec![0u16; (W * H) as usize];
    for seed in 0..seeds {
        let tier = fixed_tier.unwrap_or(Tier::ALL[(seed % 5) as usize]);
        let knot = match generate(tier, seed, &params) {
            Ok(k) => k,
            Err(e) => {
                println!("seed {seed:3} t{}: no knot ({e})", tier.number());
                continue;
            }
        };
        let scene = Scene {
            nodes: knot.cable.positions(),
            radius: params.radius,
            grippers: [None, None],
        };
        render(&scene, &Appearance::from_seed(seed), &camera, 0, &mut rgb)?;
        render_labels(&scene, &camera, &mut mask, &mut segment)?;
        let g = grey(&rgb)?;
        let mask_rgb: Vec<u8> = mask.iter().flat_map(|&m| [m, m, m]).collect();
        let ideal = ContourAnalyzer::new(base).analyse(&mask_rgb, W, H, AWAY, AWAY)?;

        let (mut cable, mut table): (Vec<u8>, Vec<u8>) = (vec![], vec![]);
        for (&v, &m) in g.iter().zip(&mask) {
            if m != 0 { cable.push(v) } else { table.push(v) }
        }
        cable.sort_unstable();
        table.sort_unstable();
        let dark = cable.iter().filter(|&&v| v <= 100).count();
        let otsu = otsu(&g)?;
        print!(
            "seed {seed:3} t{} cable p5 {:>3} p50 {:>3} | table p50 {:>3} p99.9 {:>3} | cable <= 100: {:4.1}% | otsu {otsu:3} | p_c/far error:",
            tier.number(),
            quantile(&cable, 0.05),
            quantile(&cable, 0.5),
            quantile(&table, 0.5),
            quantile(&table, 0.999),
            100.0 * dark as f64 / cable.len() as f64,
        );
        for (k, &t) in thresholds.iter().chain([&otsu]).enumerate() {
            let p = ContourParams {
                threshold: t,
                ..base
            };
            let a = ContourAnalyzer::new(p).analyse(&rgb, W, H, AWAY, AWAY)?;
            let e = if a.found == 1 {
                let far = a.far_left.distance(&ideal.far_left);
                (
                    a.centre.distance(&ideal.centre),
                    far.max(a.far_right.distance(&ideal.far_right)),
                )
            } else {
                (f32::INFINITY, f32::INFINITY)
            };
            errors[k].push(e);
            print!(" {:3.0}/{:3.0}", e.0.min(999.0), e.1.min(999.0));
        }
        println!();
    }
    println!(
        "threshold: frames (of {}) with p_c within 5 / 10 px of the mask's, far points within 5 / 10 px",
        errors[0].len()
    );
    for (k, e) in errors.iter().enumerate() {
        let name = thresholds.get(k).map_or("otsu".into(), |t| t.to_string());
        let centre = |d: f32| e.iter().filter(|x| x.0 <= d).count();
        let far = |d: f32| e.iter().filter(|x| x.1 <= d).count();
        println!(
            "{name:>9}: p_c {:3} / {:3}   far {:3} / {:3}",
            centre(5.0),
            centre(10.0),
            far(5.0),
            far(10.0)
        );
    }
    Ok(())
}
