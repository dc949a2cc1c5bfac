//! Developer probe: how far a freshly generated knot moves while it lies free for 4 s.
use sim::cable::CableParams;
use sim::knots::{Tier, generate};

fn main() {
    for tier in Tier::ALL {
        let mut k = generate(tier, 1, &CableParams::default()).unwrap();
        let start = k.cable.positions().to_vec();
        for _ in 0..240 {
            k.cable.step_frame(&[]);
        }
        let moved = start
            .iter()
            .zip(k.cable.positions())
            .map(|(a, b)| sim::v3::dist(*a, *b))
            .fold(0.0, f64::max);
        println!(
            "T{}: {} moved at most {:.2} mm in 4 s",
            tier.number(),
            k.layout.name(),
            moved * 1e3
        );
    }
}
