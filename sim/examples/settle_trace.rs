//! Developer probe: settles one tier's knot, then lets it lie free, printing the crossing count
//! and determinant as it goes; writes frames to /tmp/trace_<frame>.txt.
use sim::cable::CableParams;
use sim::knots::{KnotLayout, SettleSchedule, Tier, build_observed};
use sim::topology::{find_crossings, knot_determinant};

fn report(tag: &str, f: usize, cable: &sim::cable::Cable) {
    let s = cable.stats();
    let x = cable.positions();
    println!(
        "{tag} {f}: crossings {} det {} pen {:.2} r seg {:.2} r KE {:.1e} T0 {:.2} Tn {:.2}",
        find_crossings(x).len(),
        knot_determinant(x),
        s.max_penetration_radii,
        s.max_segment_radii,
        cable.kinetic_energy(),
        cable.tension(0),
        cable.tension(cable.len() - 2)
    );
    let text: String = x.iter().map(|p| format!("{} {} {}\n", p[0], p[1], p[2])).collect();
    std::fs::write(format!("/tmp/trace_{tag}{f}.txt"), text).unwrap();
}

fn main() {
    let tier = Tier::from_number(std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1)).unwrap();
    let seed: u64 = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let free: usize = std::env::args().nth(3).and_then(|s| s.parse().ok()).unwrap_or(60);
    let params = CableParams::default();
    let layout = KnotLayout::for_tier(tier, seed);
    println!("{} expected det {}", layout.name(), layout.determinant());
    let mut obs = |f: usize, cable: &sim::cable::Cable| {
        if f % 10 == 9 {
            report("s", f, cable);
        }
    };
    let mut cable = build_observed(&layout, &params, &SettleSchedule::default(), &mut obs).unwrap();
    for f in 0..free {
        cable.step_frame(&[]);
        if f % 10 == 9 {
            report("f", f, &cable);
        }
    }
}
