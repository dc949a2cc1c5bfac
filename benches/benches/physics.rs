//! Cable physics cost: one 60 Hz frame (200 substeps) of a tier-4 knot while both ends are
//! pulled apart, as a primitive pulls it. Real time needs under 16.7 ms per frame; the ratio
//! printed at the end is simulated time over wall time.
//!
//! cargo bench -p benches --bench physics

use criterion::{Criterion, criterion_group, criterion_main};
use sim::cable::CableParams;
use sim::knots::Tier;
use sim::pull::EndPull;

fn physics(c: &mut Criterion) {
    let params = CableParams::default();
    let mut cable = test_support::knots::knot(Tier::T4, 1).cable;
    let n = cable.len();
    // Both end clamps drawn 2 cm/s away from the knot, each stopping above 2 N.
    let mut pull = EndPull::new(&cable, 0.02, 2.0);
    let mut group = c.benchmark_group("physics");
    group.bench_function(format!("tier4_{n}_nodes_frame_pulling"), |b| {
        b.iter(|| pull.step(&mut cable))
    });
    group.finish();
    // A plain timing over 3 simulated seconds for the real-time ratio.
    let mut cable = test_support::knots::knot(Tier::T4, 1).cable;
    let mut pull = EndPull::new(&cable, 0.02, 2.0);
    let frames = 180;
    let t0 = std::time::Instant::now();
    for _ in 0..frames {
        pull.step(&mut cable);
    }
    let wall = t0.elapsed().as_secs_f64();
    let simulated = frames as f64 / params.frame_rate_hz;
    println!(
        "physics: tier-4 knot, {n} spheres, {} substeps/frame, pulled: {:.2} ms per frame, {:.1}x real time",
        params.substeps,
        wall / frames as f64 * 1e3,
        simulated / wall
    );
}

criterion_group!(benches, physics);
criterion_main!(benches);
