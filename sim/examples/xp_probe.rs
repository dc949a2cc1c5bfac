use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use sim::pull::EndPull;
use sim::topology::{CableGraph, knot_determinant};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let tier = match a[1].as_str() {
        "1" => Tier::T1,
        "2" => Tier::T2,
        "3" => Tier::T3,
        "4" => Tier::T4,
        _ => Tier::T5,
    };
    let seed: u64 = a[2].parse().unwrap();
    let cap: f64 = a[3].parse().unwrap();
    let params = CableParams::default();
    let t0 = std::time::Instant::now();
    let mut k = generate(tier, seed, &params).unwrap();
    let r = params.radius;
    let c = &mut k.cable;
    c.allow_sleep(false);
    let det0 = knot_determinant(c.positions());
    let cr0 = CableGraph::from_cable(c.positions(), r).crossing_count();
    let g = CableGraph::from_cable(c.positions(), r);
    println!("hull {:.1} cm2", g.crossing_hull_area() * 1e4);
    println!(
        "{} gen {:.1}s det {} crossings {} len {:.3}",
        k.layout.name(),
        t0.elapsed().as_secs_f64(),
        det0,
        cr0,
        params.length()
    );
    let mut pull = EndPull::new(c, 0.03, cap);
    let mut worst = f64::MAX;
    for f in 0..240 {
        c.reset_stats();
        pull.step(c);
        let s = c.stats();
        worst = worst.min(2.0 - s.max_segment_radii - s.max_penetration_radii);
        if f % 40 == 39 {
            let x = c.positions();
            let span = ((x[0][0] - x[x.len() - 1][0]).powi(2)
                + (x[0][1] - x[x.len() - 1][1]).powi(2))
            .sqrt();
            let tmax = (0..x.len() - 1)
                .map(|j| c.tension(j))
                .fold(0.0f64, f64::max);
            println!(
                " margin {:.3} f{} span {:.3} tmax {:.2} det {} cr {}",
                worst,
                f + 1,
                span,
                tmax,
                knot_determinant(x),
                CableGraph::from_cable(x, r).crossing_count()
            );
        }
    }
    for _ in 0..120 {
        c.step_frame(&[]);
    }
    let x = c.positions();
    println!(
        " released: det {} cr {}",
        knot_determinant(x),
        CableGraph::from_cable(x, r).crossing_count()
    );
}
