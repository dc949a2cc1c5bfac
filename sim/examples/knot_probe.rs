//! Developer probe: generates each tier's knot for seeds first..first+n and prints what it got.
//! cargo run --release -p sim --example knot_probe -- [n] [tiers, e.g. 2,3] [first]
use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use sim::topology::{CableGraph, knot_determinant};

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    let params = CableParams::default();
    let tiers: Vec<Tier> = match std::env::args().nth(2) {
        Some(list) => list
            .split(',')
            .filter_map(|t| t.parse().ok())
            .filter_map(Tier::from_number)
            .collect(),
        None => Tier::ALL.to_vec(),
    };
    let first: u64 = std::env::args()
        .nth(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    for tier in tiers {
        for seed in first..first + n {
            let t0 = std::time::Instant::now();
            match generate(tier, seed, &params) {
                Ok(k) => {
                    let x = k.cable.positions();
                    let g = CableGraph::from_cable(x, params.radius);
                    let (lo, hi) = x
                        .iter()
                        .fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), p| {
                            (
                                [lo[0].min(p[0]), lo[1].min(p[1])],
                                [hi[0].max(p[0]), hi[1].max(p[1])],
                            )
                        });
                    println!(
                        "T{} seed {seed}: {:<28} det {:>3}/{:<3} nodes {:>3} ({:.1} cm, target {:.1}) crossings {:>2} hull {:.2} cm2 slack {:.2} attempts {} in {:?}; x {:.1}..{:.1} y {:.1}..{:.1} cm",
                        tier.number(),
                        k.layout.name(),
                        knot_determinant(x),
                        k.layout.determinant(),
                        x.len(),
                        k.length_m() * 100.0,
                        k.target_length_m() * 100.0,
                        g.crossing_count(),
                        g.crossing_hull_area() * 1e4,
                        k.layout.slack,
                        k.attempts,
                        t0.elapsed(),
                        lo[0] * 100.0,
                        hi[0] * 100.0,
                        lo[1] * 100.0,
                        hi[1] * 100.0
                    );
                }
                Err(e) => println!("T{} seed {seed}: {e}", tier.number()),
            }
        }
    }
}
