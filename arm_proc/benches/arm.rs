//! Costs of the arm's building blocks (criterion): forward and inverse kinematics per call,
//! planning a primitive, one loop tick on the in-process backend, and encoding a `servo_jp` datagram.
//! Run: `cargo bench -p arm_proc --bench arm`.

#![allow(clippy::needless_range_loop)]

use std::hint::black_box;

use arm_proc::backend::sim::SimBackend;
use arm_proc::controller::Controller;
use arm_proc::primitives::PrimitivePlanner;
use arm_proc::rt::{LoopCore, LoopShared};
use bus::messages::{ArmAction, ArmCommand, PrimitiveKind};
use criterion::{Criterion, criterion_group, criterion_main};
use dvrk::kinematics::{forward, inverse};
use dvrk::protocol::{self, Datagram};
use stack_config::StackConfig;

fn kinematics(c: &mut Criterion) {
    let q = [0.3, -0.2, 0.15, 1.0, 0.4, -0.3];
    let pose = forward(&q);
    c.bench_function("psm_forward_kinematics", |b| {
        b.iter(|| forward(black_box(&q)))
    });
    c.bench_function("psm_inverse_kinematics", |b| {
        b.iter(|| inverse(black_box(&pose), black_box(&q)).unwrap())
    });
}

fn planning_and_tick(c: &mut Criterion) {
    let config = StackConfig::defaults().unwrap();
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
    let pull = ArmAction {
        active: 1,
        x_m: 0.0,
        y_m: 0.01,
        theta_rad: 0.4,
        dx_m: -0.03,
        dy_m: 0.0,
        dtheta_rad: 0.0,
        grasp: 1,
        z_m: 0.0,
    };
    let command = ArmCommand {
        command_id: 1,
        primitive: PrimitiveKind::NodeDeletion.code(),
        actions: [
            pull,
            ArmAction {
                x_m: 0.02,
                dx_m: 0.0,
                ..pull
            },
        ],
        ..Default::default()
    };
    let home = planner.home();
    c.bench_function("plan_node_deletion_both_arms", |b| {
        b.iter(|| planner.plan(black_box(&command), &home).unwrap())
    });
    let mut core = LoopCore {
        controller: Controller::new(1e-3, 0.03),
        backend: SimBackend::new(&home, 0.005),
        lateness: Default::default(),
    };
    let shared = LoopShared::new(*core.controller.report());
    let mut now = 1_000_000_000u64;
    c.bench_function("loop_tick_sim_backend", |b| {
        b.iter(|| {
            now += 1_000_000;
            core.tick(&shared, now);
        })
    });
}

/// The `servo_jp` datagram the socket thread writes every stream period (2 ms).
fn servo_jp_encoding(c: &mut Criterion) {
    let goal = [0.1, -0.2, 0.123456789012345, 3.0, -1.0, 1e-17];
    let mut out = Datagram::new();
    c.bench_function("servo_jp_encode", |b| {
        b.iter(|| protocol::encode_servo_jp(black_box(&goal), &mut out).unwrap())
    });
}

criterion_group!(benches, kinematics, planning_and_tick, servo_jp_encoding);
criterion_main!(benches);
