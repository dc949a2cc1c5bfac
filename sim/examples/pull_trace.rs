//! Developer probe: pulls one tier's seeded knot apart as the persistence test does and prints
//! the worst segment, penetration, end tension and knot determinant as it goes.
//! cargo run --release -p sim --example pull_trace -- TIER SEED
use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use sim::pull::EndPull;
use sim::topology::knot_determinant;

fn main() {
    let mut args = std::env::args()
        .skip(1)
        .map(|s| s.parse::<u64>().unwrap_or(1));
    let tier = Tier::from_number(args.next().unwrap_or(1) as u32).unwrap_or(Tier::T1);
    let seed = args.next().unwrap_or(1);
    let mut knot = generate(tier, seed, &CableParams::default()).expect("generated");
    if let Some(it) = std::env::var("ITER").ok().and_then(|v| v.parse().ok()) {
        let mut p = knot.cable.params().clone();
        p.iterations = it;
        if let Some(ss) = std::env::var("SUB").ok().and_then(|v| v.parse().ok()) {
            p.substeps = ss;
        }
        knot.cable = sim::cable::Cable::new(p, knot.cable.positions()).unwrap();
    }
    let cable = &mut knot.cable;
    let n = cable.len();
    let seg = |c: &sim::cable::Cable| {
        let x = c.positions();
        (0..n - 1)
            .map(|j| sim::v3::dist(x[j], x[j + 1]))
            .fold(0.0, f64::max)
            / c.params().radius
    };
    println!(
        "start: max segment {:.2} r det {}",
        seg(cable),
        knot_determinant(cable.positions())
    );
    let mut pull = EndPull::new(cable, 0.02, 2.0);
    for f in 0..180 {
        cable.reset_stats();
        pull.step(cable);
        let s = cable.stats();
        let x = cable.positions();
        let (jmax, lmax) = (0..n - 1)
            .map(|j| (j, sim::v3::dist(x[j], x[j + 1])))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        if lmax / cable.params().radius > 1.3 {
            println!(
                "frame {f}: segment {jmax} of {} at {:.2} r",
                n - 1,
                lmax / cable.params().radius
            );
        }
        if f % 10 == 0 || s.max_penetration_radii > 0.3 {
            println!(
                "frame {f}: seg {:.2} r pen {:.2} r tension {:.2} {:.2} N travel {:.3?} det {}",
                s.max_segment_radii,
                s.max_penetration_radii,
                cable.tension(2),
                cable.tension(n - 4),
                pull.travel(),
                knot_determinant(cable.positions())
            );
        }
    }
}
