use sim::cable::CableParams;
use sim::knots::{Tier, generate};
use sim::pull::EndPull;
use sim::topology::CableGraph;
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
    let sleep = a.get(4).is_some_and(|s| s == "sleep");
    let mut params = CableParams::default();
    if let Ok(v) = std::env::var("XP_IT") {
        params.iterations = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("XP_MU") {
        params.self_friction = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("XP_SUB") {
        params.substeps = v.parse().unwrap();
    }
    let r = params.radius;
    let mut k = generate(tier, seed, &params).unwrap();
    let c = &mut k.cable;
    c.allow_sleep(sleep);
    let mut pull = EndPull::new(c, 0.03, cap);
    for _ in 0..120 {
        pull.step(c);
    }
    let ends = |c: &sim::cable::Cable| {
        let x = c.positions();
        sim::v3::dist(x[0], x[x.len() - 1]) * 100.0
    };
    for _ in 0..120 {
        c.step_frame(&[]);
    }
    if std::env::var("XP_FRESH").is_ok() {
        *c = sim::cable::Cable::new(params.clone(), c.positions()).unwrap();
        c.allow_sleep(sleep);
    }
    if std::env::var("XP_WALLS").is_ok() {
        c.set_walls(Some(sim::cable::BoxWalls {
            x_min: -0.085,
            x_max: 0.085,
            y_min: -0.075,
            y_max: 0.075,
            friction: 0.8,
        }))
        .unwrap();
    }
    let mut line = format!(
        "T{} s{} cap {cap}: pulled cr {} ends {:.1}",
        tier.number(),
        seed,
        CableGraph::from_cable(c.positions(), r).crossing_count(),
        ends(c)
    );
    for s in 0..15 {
        for _ in 0..60 {
            c.step_frame(&[]);
        }
        line += &format!(
            " | {}s cr {} e {:.1}{}",
            s + 1,
            CableGraph::from_cable(c.positions(), r).crossing_count(),
            ends(c),
            if c.is_asleep() { "z" } else { "" }
        );
    }
    println!("{line}");
}
