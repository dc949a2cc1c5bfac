//! The contour analysis of Sec. V-B (`perception_proc::contour`) on simulator-rendered 640x480
//! frames of settled knots, as the live sim camera renders them (the stack's calibration, the
//! episode seed's appearance, the tools at home out of view): the default world (tier 1, seed 1)
//! and a denser tier-4 knot. Budget: `perception.budget_contour_ms` = 1 ms.
//!
//! Run: `cargo bench -p benches --bench contour`.

use std::hint::black_box;
use std::time::Duration;

use bus::messages::{FRAME_BYTES, FRAME_HEIGHT, FRAME_WIDTH, PixelPoint};
use criterion::{Criterion, criterion_group, criterion_main};
use perception_proc::contour::{ContourAnalyzer, ContourParams};
use sim::cable::CableParams;
use sim::knots::Tier;
use sim::{Appearance, Scene, render};
use stack_config::StackConfig;

fn knot_frame(config: &StackConfig, tier: Tier, seed: u64) -> Vec<u8> {
    let params = CableParams::default();
    let knot = test_support::knots::knot(tier, seed);
    let camera =
        calibration::sim_camera::camera_from_calibration(&config.calibration).expect("camera");
    let scene = Scene {
        nodes: knot.cable.positions(),
        radius: params.radius,
        grippers: [None, None],
    };
    let mut rgb = vec![0u8; FRAME_BYTES];
    render(&scene, &Appearance::from_seed(seed), &camera, 0, &mut rgb).expect("render");
    rgb
}

fn bench(c: &mut Criterion) {
    let config = StackConfig::defaults().expect("config");
    let tier = Tier::from_number(config.world.tier).expect("tier");
    let frames = [
        (
            "default_world",
            knot_frame(&config, tier, config.world.seed),
        ),
        ("tier4_seed3", knot_frame(&config, Tier::T4, 3)),
    ];
    // Jaw pixels at the home poses (their table points through the calibration): outside
    // the image, as between actions.
    let home_px = |side: usize| {
        let [x, y, _] = config.arm.home_m[side];
        let [u, v] = config.calibration.table_to_pixel(x, y).expect("home pixel");
        PixelPoint::new(u as f32, v as f32)
    };
    let (g_l, g_r) = (home_px(0), home_px(1));
    let mut analyzer = ContourAnalyzer::new(ContourParams::from_config(&config));
    let mut group = c.benchmark_group("contour");
    group.measurement_time(Duration::from_secs(3));
    for (name, rgb) in &frames {
        let found = analyzer
            .analyse(rgb, FRAME_WIDTH, FRAME_HEIGHT, g_l, g_r)
            .expect("analyse");
        assert_eq!(found.found, 1, "{name}: no cable contour");
        group.bench_function(format!("analyse_640x480_{name}"), |b| {
            b.iter(|| {
                analyzer
                    .analyse(black_box(rgb), FRAME_WIDTH, FRAME_HEIGHT, g_l, g_r)
                    .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
