//! Developer probe: settles one tier's knot and writes every 6th frame to /tmp/trace_<k>.txt.
use sim::cable::CableParams;
use sim::knots::{KnotLayout, SettleSchedule, Tier, build_observed};

fn main() {
    let tier = Tier::from_number(std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1)).unwrap();
    let seed: u64 = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let params = CableParams::default();
    let layout = KnotLayout::for_tier(tier, seed);
    let mut obs = |f: usize, cable: &sim::cable::Cable| {
        if f % 6 == 5 {
            let s = cable.stats();
            println!("frame {f}: pen {:.2} r, seg {:.2} r, KE {:.2e} T0 {:.2} Tn {:.2}", s.max_penetration_radii, s.max_segment_radii, cable.kinetic_energy(), cable.tension(0), cable.tension(cable.len()-2));
            let text: String = cable.positions().iter().map(|p| format!("{} {} {}\n", p[0], p[1], p[2])).collect();
            std::fs::write(format!("/tmp/trace_{}.txt", f / 6), text).unwrap();
        }
    };
    build_observed(&layout, &params, &SettleSchedule::default(), &mut obs).unwrap();
}
