//! Executing the BRUCE oracle's Node Deletion with the simulated grippers lowers the crossing
//! count of tier-1 and tier-4 knots. Everything real but the clock: arm_proc's primitive
//! planner and trajectories, the PSM joint model, the grasp model and the cable physics, in
//! lock-step.

use lockstep::LockStep;
use lockstep::oracle_moves::node_deletion_command;
use sim::grasp::{JawEvent, JawParams};
use sim::knots::Tier;
use sim::topology::CableGraph;
use sim::world::World;
use stack_config::StackConfig;

fn check(tier: Tier, seed: u64) {
    let config = StackConfig::defaults().expect("default config");
    let knot = test_support::knots::knot(tier, seed);
    let layout = knot.layout;
    let world = World::new(knot.cable, JawParams::default(), seed);
    let mut sim = LockStep::new(&config, world).expect("workcell");
    let before = CableGraph::from_cable(sim.world.positions(), 0.0025).crossing_count();
    let command =
        node_deletion_command(sim.world.positions(), sim.world.cable().params().radius, 1)
            .expect("a knot has an under-crossing");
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
    check(Tier::T4, 2);
}

/// How often one oracle Node Deletion lowers the crossing count over seeds 1-6 (a survey, not
/// a check: dense grasps catching two strands, slips and wedges fail some, as on the robot).
/// On the dense knots, tools colliding, in the box: T1 3/6, T4 3/6 (on the loose knots before
/// them T1 2/6, T4 3/6):
/// `cargo test --release -p lockstep --test node_deletion survey -- --ignored --nocapture`.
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
