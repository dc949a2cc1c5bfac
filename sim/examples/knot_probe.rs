//! Developer probe: generates each tier's knot for seeds 1..=n and prints what it got.
use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use sim::topology::{CableGraph, knot_determinant};

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    let params = CableParams::default();
    for tier in Tier::ALL {
        for seed in 1..=n {
            let t0 = std::time::Instant::now();
            match generate(tier, seed, &params) {
                Ok(k) => {
                    let x = k.cable.positions();
                    let g = CableGraph::from_cable(x, params.radius);
                    println!(
                        "T{} seed {seed}: {:<28} det {:>3}/{:<3} nodes {:>3} ({:.1} cm) crossings {:>2} attempts {} in {:?}",
                        tier.number(),
                        k.layout.name(),
                        knot_determinant(x),
                        k.layout.determinant(),
                        x.len(),
                        k.cable.params().length() * 100.0,
                        g.crossing_count(),
                        k.attempts,
                        t0.elapsed()
                    );
                }
                Err(e) => println!("T{} seed {seed}: {e}", tier.number()),
            }
        }
    }
}
