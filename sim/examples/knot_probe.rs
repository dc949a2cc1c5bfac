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
                    println!(
                        "T{} seed {seed}: {:<28} det {:>3}/{:<3} nodes {:>3} ({:.1} cm, target {:.1}) crossings {:>2} hull {:.2} cm2 slack {:.2} attempts {} in {:?}",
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
                        t0.elapsed()
                    );
                }
                Err(e) => println!("T{} seed {seed}: {e}", tier.number()),
            }
        }
    }
}
