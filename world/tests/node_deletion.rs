//! Executing the BRUCE oracle's Node Deletion with the simulated grippers lowers the crossing
//! count of tier-1 and tier-4 knots. Everything real but the clock: arm_proc's primitive
//! planner and trajectories, the PSM joint model, the grasp model and the cable physics, in
//! lock-step.

use shared::config::StackConfig;
use shared::messages::{ArmAction, ArmCommand, PrimitiveKind};
use sim::cable::CableParams;
use sim::grasp::{JawEvent, JawParams};
use sim::knots::Tier;
use sim::oracle::bruce;
use sim::topology::CableGraph;
use sim::world::World;
use world::LockStep;

/// How far the pull arm draws the cable away from the hold point (the paper's fixed n), m.
const PULL_DISTANCE: f64 = 0.03;

/// Jaws closing across the cable at sphere `i`: the cable's direction there plus 90 degrees.
fn across(points: &[[f64; 3]], i: usize) -> f64 {
    let (a, b) = (
        points[i.saturating_sub(2)],
        points[(i + 2).min(points.len() - 1)],
    );
    (b[1] - a[1]).atan2(b[0] - a[0]) + std::f64::consts::FRAC_PI_2
}

fn oracle_node_deletion(world: &World, command_id: u64) -> ArmCommand {
    let x = world.positions();
    let b = bruce(x, world.cable().params().radius).expect("oracle");
    let nd = b.node_deletion.expect("a knot has an under-crossing");
    let (pull, hold) = (nd.pull, nd.hold);
    let away = [pull[0] - hold[0], pull[1] - hold[1]];
    let len = away[0].hypot(away[1]).max(1e-9);
    let action = |p: [f64; 3], theta: f64, d: [f64; 2]| ArmAction {
        active: 1,
        x_m: p[0],
        y_m: p[1],
        theta_rad: theta,
        dx_m: d[0],
        dy_m: d[1],
        dtheta_rad: 0.0,
        grasp: 1,
    };
    ArmCommand {
        command_id,
        primitive: PrimitiveKind::NodeDeletion.code(),
        // Sec. IV-B: the left arm pulls, the right arm holds.
        actions: [
            action(
                pull,
                across(x, nd.pull_index),
                [away[0] / len * PULL_DISTANCE, away[1] / len * PULL_DISTANCE],
            ),
            action(hold, across(x, nd.hold_index), [0.0, 0.0]),
        ],
        ..Default::default()
    }
}

fn check(tier: Tier, seed: u64) {
    let config = StackConfig::defaults().expect("default config");
    let (world, layout) =
        World::with_knot(tier, seed, &CableParams::default(), JawParams::default()).expect("knot");
    let mut sim = LockStep::new(&config, world).expect("workcell");
    let before = CableGraph::from_cable(sim.world.positions(), 0.0025).crossing_count();
    let command = oracle_node_deletion(&sim.world, 1);
    let outcome = sim
        .execute(&command, 1.0)
        .expect("the oracle's Node Deletion plans");
    assert!(
        !outcome.faulted,
        "{tier:?}: the arms tracked their trajectories"
    );
    for side in 0..2 {
        assert!(
            outcome
                .events
                .iter()
                .any(|e| e.1 == side && matches!(e.2, JawEvent::Grasped { .. })),
            "{tier:?} seed {seed} ({}): arm {side} grasped the cable; events {:?}",
            layout.name(),
            outcome.events
        );
    }
    let after = CableGraph::from_cable(sim.world.positions(), 0.0025).crossing_count();
    assert!(
        after < before,
        "{tier:?} seed {seed} ({}): crossings {before} -> {after}; events {:?}",
        layout.name(),
        outcome.events
    );
}

#[test]
fn node_deletion_lowers_the_crossing_count_of_a_tier_1_knot() {
    check(Tier::T1, 1);
}

#[test]
fn node_deletion_lowers_the_crossing_count_of_a_tier_4_knot() {
    check(Tier::T4, 5);
}

/// How often one oracle Node Deletion lowers the crossing count over seeds 1-6 (a survey, not
/// a check: dense grasps catching two strands, slips and wedges fail some, as on the robot):
/// `cargo test --release -p world --test node_deletion survey -- --ignored --nocapture`.
#[test]
#[ignore]
fn survey() {
    for tier in [Tier::T1, Tier::T4] {
        for seed in 1..=6 {
            let r = std::panic::catch_unwind(|| check(tier, seed));
            eprintln!(
                "SURVEY {tier:?} seed {seed}: {}",
                if r.is_ok() { "lowered" } else { "FAILED" }
            );
        }
    }
}
