//! Knot-free cables with a chosen number of loops, each loop one crossing: the SPiDERMan
//! reference image I_ref (one crossing) and low-density examples for the density dataset. The
//! curve is a prolate cycloid (x = t - b sin t, y = -b cos t, b > 1 makes one loop per period),
//! bent and rotated at random; wherever a later part of the cable passes over an earlier one it
//! is lifted by a cable diameter, as a cable lying over another does.

use std::f64::consts::{PI, TAU};

use sim::Point;
use sim::rng::Rng;

/// A cable of `loops` loops, `length_m` long, of sphere radius `radius` and spacing
/// `spacing`, centred on the table origin.
pub fn looped_cable(
    loops: u32,
    length_m: f64,
    radius: f64,
    spacing: f64,
    rng: &mut Rng,
) -> Vec<Point> {
    let b = rng.uniform(1.5, 2.3);
    let bend = rng.uniform(-0.3, 0.3);
    // Loop k is centred on t = 2 pi k; half a period either side closes the first and last.
    let (t0, t1) = if loops == 0 {
        (-1.5, 1.5)
    } else {
        (-PI, PI + TAU * (loops - 1) as f64)
    };
    let amp = if loops == 0 { rng.uniform(0.2, 0.9) } else { b };
    let dense: Vec<[f64; 2]> = (0..=4000)
        .map(|i| {
            let t = t0 + (t1 - t0) * i as f64 / 4000.0;
            let (x, y) = (t - amp * t.sin(), -amp * t.cos());
            // A gentle parabolic bend of the whole cable.
            let u = x - 0.5 * (t0 + t1);
            [x, y + bend * u * u / (t1 - t0)]
        })
        .collect();
    let length: f64 = dense.windows(2).map(|w| dist(w[0], w[1])).sum();
    let scale = length_m / length;
    let angle = rng.uniform(0.0, TAU);
    let (s, c) = angle.sin_cos();
    let scaled: Vec<[f64; 2]> = dense
        .iter()
        .map(|p| {
            let (x, y) = (p[0] * scale, p[1] * scale);
            [c * x - s * y, s * x + c * y]
        })
        .collect();
    let mut points = resample(&scaled, spacing);
    let n = points.len() as f64;
    let centre = [
        points.iter().map(|p| p[0]).sum::<f64>() / n,
        points.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    for p in &mut points {
        p[0] -= centre[0];
        p[1] -= centre[1];
    }
    lift_over_earlier(&points, radius)
}

pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Points every `step` along a dense 2-D polyline.
pub(crate) fn resample(dense: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    let mut out = vec![dense[0]];
    let mut carried = 0.0;
    for w in dense.windows(2) {
        let len = dist(w[0], w[1]);
        let mut s = step - carried;
        while s <= len {
            let t = s / len;
            out.push([
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ]);
            s += step;
        }
        carried = (carried + len) % step;
    }
    out
}

/// Heights: z = r on the table, rising smoothly to 3 r where the cable passes within a
/// diameter (in xy) of an earlier part of itself, so later strands lie over earlier ones.
pub(crate) fn lift_over_earlier(points: &[[f64; 2]], radius: f64) -> Vec<Point> {
    // Neighbours along the cable are not crossings: skip the few spheres that touch anyway.
    let skip = (6.0 * radius / dist(points[0], points[1]).max(1e-9)).ceil() as usize;
    let reach = 3.0 * radius;
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let nearest = points[..i.saturating_sub(skip)]
                .iter()
                .map(|q| dist(*p, *q))
                .fold(f64::INFINITY, f64::min);
            let bump = if nearest < reach {
                0.5 * (1.0 + (PI * nearest / reach).cos())
            } else {
                0.0
            };
            [p[0], p[1], radius * (1.0 + 2.0 * bump)]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::topology::CableGraph;

    #[test]
    fn each_loop_is_one_crossing_and_the_cable_is_unknotted() {
        let (r, spacing) = (0.0025, 0.00225);
        for loops in 0..=3 {
            for seed in 0..4 {
                let mut rng = Rng::new(seed);
                let cable = looped_cable(loops, 0.17 + 0.04 * loops as f64, r, spacing, &mut rng);
                let graph = CableGraph::from_cable(&cable, r);
                assert_eq!(
                    graph.crossing_count(),
                    loops as usize,
                    "loops {loops} seed {seed}"
                );
                assert!(sim::topology::is_untangled(&cable, r) || loops > 0);
                assert_eq!(sim::topology::knot_determinant(&cable), 1, "no knot");
            }
        }
    }
}
