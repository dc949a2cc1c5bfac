//! Developer probe: how far a freshly generated knot moves while it lies free for 4 s, and the
//! largest segment tension and kinetic energy as it goes.
//! cargo run --release -p sim --example drift_probe -- [seed]
use sim::cable::CableParams;
use sim::knots::{Tier, generate};

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    for tier in Tier::ALL {
        let mut k = generate(tier, seed, &CableParams::default()).unwrap();
        let start = k.cable.positions().to_vec();
        let n = start.len();
        let mut trace = Vec::new();
        for f in 0..240 {
            k.cable.step_frame(&[]);
            if f % 30 == 0 {
                let t = (0..n - 1)
                    .map(|j| k.cable.tension(j).abs())
                    .fold(0.0, f64::max);
                trace.push(format!("{:.2}N/{:.1e}J", t, k.cable.kinetic_energy()));
            }
        }
        let moved = start
            .iter()
            .zip(k.cable.positions())
            .map(|(a, b)| sim::v3::dist(*a, *b))
            .fold(0.0, f64::max);
        println!(
            "T{}: {} moved at most {:.2} mm in 4 s; {}",
            tier.number(),
            k.layout.name(),
            moved * 1000.0,
            trace.join(" ")
        );
    }
}
