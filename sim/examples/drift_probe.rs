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
        let Ok(mut k) = generate(tier, seed, &CableParams::default()) else {
            println!("T{} no knot", tier.number());
            continue;
        };
        let mut p = k.cable.params().clone();
        let env = |n: &str| std::env::var(n).ok().and_then(|v| v.parse::<f64>().ok());
        if let Some(v) = env("TF") {
            p.table_friction = v;
        }
        if let Some(v) = env("SFR") {
            p.self_friction = v;
        }
        if let Some(v) = env("EI") {
            p.bending_ei = v;
        }
        if let Some(v) = env("DAMP") {
            p.damping = v;
        }
        if let Some(v) = env("ITS") {
            p.iterations = v as usize;
        }
        if let Some(v) = env("STI") {
            p.stiction_speed = v;
        }
        if let Some(v) = env("GRAV") {
            p.gravity = v;
        }
        if let Some(v) = env("MAXV") {
            p.max_speed = v;
        }
        if let Some(v) = env("MAXS") {
            p.max_step_radii = v;
        }
        if let Some(v) = env("SUBS") {
            p.substeps = v as usize;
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
