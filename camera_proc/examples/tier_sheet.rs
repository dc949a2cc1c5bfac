//! Writes docs/knot_tiers.png: one seeded initial configuration of each tier as the simulated
//! camera sees it, with its graph (Sec. III) drawn on it: crossing nodes with the Eq. 1
//! annotation of each strand (top first), the endpoints v_l and v_r, and the BRUCE oracle's
//! pull (red) and hold (blue) points.
//!
//! cargo run --release -p camera_proc --example tier_sheet [-- <seed> <output.png>]

use clap::Parser;
use opencv::core::{Mat, Point, Scalar, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use sim::oracle::bruce;
use sim::topology::{CableGraph, knot_determinant};
use sim::{Appearance, CameraModel, Scene, render};

/// One seeded initial configuration of each tier, with its graph, on one sheet.
#[derive(Parser)]
struct Args {
    /// The seed of every tier's knot
    #[arg(default_value_t = 1)]
    seed: u64,
    /// The PNG to write
    #[arg(default_value = "docs/knot_tiers.png")]
    out: String,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let Args { seed, out } = Args::parse();
    let params = CableParams::default();
    let camera = CameraModel::top_down(2666.7, [320.0, 240.0], 0.6);
    let mut tiles = Vec::new();
    for tier in Tier::ALL {
        let knot = generate(tier, seed, &params)?;
        let x = knot.cable.positions();
        let scene = Scene {
            nodes: x,
            radius: params.radius,
            grippers: [None, None],
        };
        let mut rgb = vec![0u8; 640 * 480 * 3];
        render(
            &scene,
            &Appearance::from_seed(seed + tier.number() as u64),
            &camera,
            0,
            &mut rgb,
        )?;
        let rgb_mat = Mat::new_rows_cols_with_data(480, 640 * 3, &rgb)?
            .reshape(3, 480)?
            .try_clone()?;
        let mut img = Mat::default();
        imgproc::cvt_color_def(&rgb_mat, &mut img, imgproc::COLOR_RGB2BGR)?;
        let px = |p: [f64; 3]| {
            let [u, v] = camera.project(p);
            Point::new(u.round() as i32, v.round() as i32)
        };
        let graph = CableGraph::from_cable(x, params.radius);
        for node in graph.nodes() {
            let c = px([node.xy[0], node.xy[1], 0.0]);
            imgproc::circle(
                &mut img,
                c,
                9,
                Scalar::new(0.0, 255.0, 255.0, 0.0),
                2,
                imgproc::LINE_AA,
                0,
            )?;
            let label: Vec<String> = node.strands.iter().map(|s| format!("{:+}", s.x)).collect();
            put(
                &mut img,
                &label.join(" "),
                Point::new(c.x + 10, c.y - 6),
                0.4,
            )?;
        }
        put(&mut img, "v_l", px(x[0]), 0.5)?;
        put(&mut img, "v_r", px(x[x.len() - 1]), 0.5)?;
        if let Ok(b) = bruce(x, params.radius)
            && let Some(nd) = b.node_deletion
        {
            imgproc::circle(
                &mut img,
                px(nd.pull),
                6,
                Scalar::new(0.0, 0.0, 255.0, 0.0),
                -1,
                imgproc::LINE_AA,
                0,
            )?;
            imgproc::circle(
                &mut img,
                px(nd.hold),
                6,
                Scalar::new(255.0, 0.0, 0.0, 0.0),
                -1,
                imgproc::LINE_AA,
                0,
            )?;
        }
        let title = format!(
            "T{} {}: det {}, {} crossing nodes",
            tier.number(),
            knot.layout.name(),
            knot_determinant(x),
            graph.crossing_count(),
        );
        put(&mut img, &title, Point::new(8, 20), 0.55)?;
        let figures = format!(
            "cable {:.1} cm (target <= {:.1} cm), crossing hull {:.2} cm2",
            knot.length_m() * 100.0,
            knot.target_length_m() * 100.0,
            graph.crossing_hull_area() * 1e4,
        );
        put(&mut img, &figures, Point::new(8, 44), 0.55)?;
        tiles.push(img);
    }
    // 3 x 2 grid; the sixth tile is the legend.
    let mut legend =
        Mat::new_rows_cols_with_default(480, 640, opencv::core::CV_8UC3, Scalar::all(30.0))?;
    let lines = [
        "yellow ring: crossing node, labels X(v,e) of Eq. 1, top strand first".to_string(),
        "red dot: BRUCE pull point (first under-crossing from v_r)".to_string(),
        "blue dot: BRUCE hold point (over strand at that node)".to_string(),
        format!("seed {seed}; camera 640x480 sees 0.24 x 0.18 m"),
    ];
    for (k, line) in lines.iter().enumerate() {
        put(&mut legend, line, Point::new(12, 40 + 30 * k as i32), 0.5)?;
    }
    tiles.push(legend);
    let mut rows = Vector::<Mat>::new();
    for r in 0..2 {
        let mut row = Mat::default();
        let v: Vector<Mat> = tiles[3 * r..3 * r + 3].iter().cloned().collect();
        opencv::core::hconcat(&v, &mut row)?;
        rows.push(row);
    }
    let mut sheet = Mat::default();
    opencv::core::vconcat(&rows, &mut sheet)?;
    let mut small = Mat::default();
    imgproc::resize(
        &sheet,
        &mut small,
        opencv::core::Size::new(1440, 720),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )?;
    imgcodecs::imwrite(&out, &small, &Vector::new())?;
    println!("wrote {out}");
    Ok(())
}

fn put(img: &mut Mat, text: &str, at: Point, scale: f64) -> opencv::Result<()> {
    imgproc::put_text(
        img,
        text,
        at,
        imgproc::FONT_HERSHEY_SIMPLEX,
        scale,
        Scalar::new(0.0, 0.0, 0.0, 0.0),
        3,
        imgproc::LINE_AA,
        false,
    )?;
    imgproc::put_text(
        img,
        text,
        at,
        imgproc::FONT_HERSHEY_SIMPLEX,
        scale,
        Scalar::new(255.0, 255.0, 255.0, 0.0),
        1,
        imgproc::LINE_AA,
        false,
    )
}
