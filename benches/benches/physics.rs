//! Cable physics cost: one 60 Hz frame (200 substeps) of a tier-4 knot while both ends are
//! pulled apart, as a primitive pulls it. Real time needs under 16.7 ms per frame; the ratio
//! printed at the end is simulated time over wall time.
//!
//! cargo bench -p benches --bench physics

use criterion::{Criterion, criterion_group, criterion_main};
use sim::cable::{Cable, CableParams, Pin};
use sim::knots::{Tier, generate};
use sim::v3::{add, normalize_or, scale, sub};
use std::hint::black_box;

const CLAMP: usize = 3;

/// Pins for one frame: both end clamps move 2 cm/s away from the knot, each stopping while the
/// cable pulls on it harder than 2 N.
fn pull_pins(
    cable: &Cable,
    offsets: &mut [[f64; 3]; 2],
    base: &[[f64; 3]],
    dirs: &[[f64; 3]; 2],
    pins: &mut Vec<Pin>,
) {
    let n = cable.len();
    let step = 0.02 / cable.params().frame_rate_hz;
    pins.clear();
    for (side, range, boundary) in [(0, 0..CLAMP, CLAMP - 1), (1, n - CLAMP..n, n - 1 - CLAMP)] {
        let from = offsets[side];
        if cable.tension(boundary) < 2.0 {
            offsets[side] = add(offsets[side], scale(dirs[side], step));
        }
        for i in range {
            pins.push(Pin {
                index: i,
                from: add(base[i], from),
                to: add(base[i], offsets[side]),
            });
        }
    }
}

fn physics(c: &mut Criterion) {
    let params = CableParams::default();
    let knot = generate(Tier::T4, 1, &params).expect("tier-4 knot");
    let mut cable = knot.cable;
    let base = cable.positions().to_vec();
    let n = base.len();
    let centre = scale(
        base.iter().fold([0.0; 3], |a, p| add(a, *p)),
        1.0 / n as f64,
    );
    let flat = |d: [f64; 3]| normalize_or([d[0], d[1], 0.0], [1.0, 0.0, 0.0]);
    let dirs = [flat(sub(base[0], centre)), flat(sub(base[n - 1], centre))];
    let mut offsets = [[0.0; 3]; 2];
    let mut pins = Vec::new();
    let mut group = c.benchmark_group("physics");
    group.bench_function(format!("tier4_{}_nodes_frame_pulling", n), |b| {
        b.iter(|| {
            pull_pins(&cable, &mut offsets, &base, &dirs, &mut pins);
            cable.step_frame(black_box(&pins));
        })
    });
    group.finish();
    // A plain timing over 3 simulated seconds for the real-time ratio.
    let mut cable = generate(Tier::T4, 1, &params).expect("tier-4 knot").cable;
    let mut offsets = [[0.0; 3]; 2];
    let frames = 180;
    let t0 = std::time::Instant::now();
    for _ in 0..frames {
        pull_pins(&cable, &mut offsets, &base, &dirs, &mut pins);
        cable.step_frame(&pins);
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
