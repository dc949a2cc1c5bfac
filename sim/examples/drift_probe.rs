//! Developer probe: how far a freshly generated knot moves while it lies free for 4 s, and the
//! largest segment tension and kinetic energy as it goes.
//! cargo run --release -p sim --example drift_probe -- [seed]
use sim::cable::CableParams;
use sim::knots::{Tier, generate};

/// Cable parameters a run may override through the environment, to see which one moves a knot
/// (e.g. `GRAV=0 TF=0` leaves only the cable's internal forces).
type Override = (&'static str, fn(&mut CableParams, f64));
const OVERRIDES: [Override; 10] = [
    ("TF", |p, v| p.table_friction = v),
    ("SFR", |p, v| p.self_friction = v),
    ("EI", |p, v| p.bending_ei = v),
    ("DAMP", |p, v| p.damping = v),
    ("ITS", |p, v| p.iterations = v as usize),
    ("STI", |p, v| p.stiction_speed = v),
    ("GRAV", |p, v| p.gravity = v),
    ("MAXV", |p, v| p.max_speed = v),
    ("MAXS", |p, v| p.max_step_radii = v),
    ("SUBS", |p, v| p.substeps = v as usize),
];

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    for tier in Tier::ALL {
        let Ok(mut k) = generate(tier, seed, &CableParams::default()) else {
            println!("T{} no knot", tier.number());
            continue;
        };
        let mut p = k.cable.params().clone();
        let env = |n: &str| std::env::var(n).ok().and_then(|v| v.parse::<f64>().ok());
        for (name, set) in OVERRIDES {
            if let Some(v) = env(name) {
                set(&mut p, v);
            }
        }
        k.cable = sim::cable::Cable::new(p, k.cable.positions()).unwrap();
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
        if std::env::var("PROFILE").is_ok() {
            let prof: Vec<String> = start
                .iter()
                .zip(k.cable.positions())
                .map(|(a, b)| format!("{:.0}", sim::v3::dist(*a, *b) * 1000.0))
                .collect();
            println!("{}", prof.join(" "));
            let c0 = start.iter().fold([0.0; 3], |a, p| sim::v3::add(a, *p));
            let c1 = k
                .cable
                .positions()
                .iter()
                .fold([0.0; 3], |a, p| sim::v3::add(a, *p));
            println!(
                "centroid moved {:.1} mm; in the table plane {:.1} mm",
                sim::v3::dist(c0, c1) / n as f64 * 1000.0,
                ((c1[0] - c0[0]).hypot(c1[1] - c0[1])) / n as f64 * 1000.0
            );
        }
        println!(
            "T{}: {} moved at most {:.2} mm in 4 s; {}",
            tier.number(),
            k.layout.name(),
            moved * 1000.0,
            trace.join(" ")
        );
    }
}
