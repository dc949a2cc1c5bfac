//! One simulated camera frame: `sim::render` of a 70-node cable that crosses itself, with a
//! gripper in view, into a 640x480 RGB8 buffer (single thread), and `sim::render_labels` of the
//! same view.
//!
//! Run: `cargo bench -p benches --bench render`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use sim::{Appearance, CameraModel, GripperView, Scene, render, render_labels};

const R: f64 = 0.0025;

/// A wave along x, then back across it higher up: about 110 nodes 2.25 mm apart.
fn cable() -> Vec<[f64; 3]> {
    let mut nodes = vec![];
    for i in 0..70 {
        let t = i as f64 / 69.0;
        nodes.push([-0.08 + 0.155 * t, 0.03 * (t * 9.0).sin(), R]);
    }
    for i in 1..40 {
        let t = i as f64 / 39.0;
        nodes.push([
            0.075 - 0.04 * t,
            0.03 - 0.07 * t,
            R + 2.0 * R * (t * std::f64::consts::PI).sin(),
        ]);
    }
    nodes
}

fn bench(c: &mut Criterion) {
    let nodes = cable();
    let scene = Scene {
        nodes: &nodes,
        radius: R,
        grippers: [
            Some(GripperView {
                tip: [0.02, -0.03, 0.004],
                approach: [0.0, 0.5, -0.866],
                closing: [1.0, 0.0, 0.0],
                jaw_angle_rad: 0.6,
            }),
            None,
        ],
    };
    let camera = CameraModel::top_down(2666.7, [320.0, 240.0], 0.6);
    let appearance = Appearance::from_seed(3);
    let mut rgb = vec![0u8; 640 * 480 * 3];
    let mut mask = vec![0u8; 640 * 480];
    let mut segment = vec![0u16; 640 * 480];
    let mut frame = 0u64;
    let mut group = c.benchmark_group("sim_render");
    group.measurement_time(Duration::from_secs(3));
    group.bench_function("render_640x480_rgb", |b| {
        b.iter(|| {
            frame += 1;
            render(&scene, &appearance, &camera, frame, black_box(&mut rgb)).unwrap();
        })
    });
    group.bench_function("render_labels_640x480", |b| {
        b.iter(|| {
            render_labels(&scene, &camera, black_box(&mut mask), &mut segment).unwrap();
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
