//! Developer probe: builds each tier's knot for a seed and prints its settling figures, writing
//! the sphere centres to /tmp/knot_<tier>_<seed>[_loose].txt (x y z per line, metres).
use sim::cable::CableParams;
use sim::knots::{KnotLayout, SettleSchedule, Tier, build, loose_configuration};

fn write(path: &str, pts: &[[f64; 3]]) {
    let text: String = pts.iter().map(|p| format!("{} {} {}\n", p[0], p[1], p[2])).collect();
    std::fs::write(path, text).unwrap();
}

fn main() {
    let seed: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let shrink: f64 = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let params = CableParams::default();
    for tier in Tier::ALL {
        let layout = KnotLayout::for_tier(tier, seed);
        match loose_configuration(&layout, &params) {
            Ok((pts, spacing)) => {
                write(&format!("/tmp/knot_{}_{}_loose.txt", tier.number(), seed), &pts);
                let t0 = std::time::Instant::now();
                let schedule = SettleSchedule { shrink_s: shrink, ..Default::default() };
                let cable = build(&layout, &params, &schedule).unwrap();
                write(&format!("/tmp/knot_{}_{}.txt", tier.number(), seed), cable.positions());
                println!("T{} {:<30} det {:>3} loose spacing {:.2} r, built in {:?}", tier.number(), layout.name(), layout.determinant(), spacing / params.radius, t0.elapsed());
            }
            Err(e) => println!("T{}: {e}", tier.number()),
        }
    }
}
