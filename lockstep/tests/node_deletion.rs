//! Executing the BRUCE oracle's Node Deletions with the simulated grippers on the kept tier-1
//! and tier-4 knots. Everything real but the clock: arm_proc's primitive planner and
//! trajectories, the PSM joint model, the grasp model and the cable physics, in lock-step.
//!
//! On the paper's robot a Node Deletion often leaves its crossing in place, loosened (the
//! paper's knots need 4-9 of them): the elastic cable springs back, the pulled strand is held in
//! the knot by friction and creeps out of the pulling jaw, a jaw catches two strands. Here too.

use lockstep::LockStep;
use lockstep::oracle_moves::node_deletion_command;
use sim::grasp::JawParams;
use sim::knots::Tier;
use sim::topology::{CableGraph, is_untangled};
use sim::world::World;
use stack_config::StackConfig;

/// The crossing counts of the kept knot of `tier` and `seed`, before and after each of up to
/// `max` oracle Node Deletions, executed until the cable is untangled.
fn deletions(tier: Tier, seed: u64, max: usize) -> Vec<usize> {
    let config = StackConfig::defaults().expect("default config");
    let knot = test_support::knots::knot(tier, seed);
    let world = World::new(knot.cable, JawParams::default(), seed);
    let mut sim = LockStep::new(&config, world).expect("workcell");
    let r = sim.world.cable().params().radius;
    let count = |s: &LockStep| CableGraph::from_cable(s.world.positions(), r).crossing_count();
    let mut counts = vec![count(&sim)];
    for k in 0..max {
        if is_untangled(sim.world.positions(), r) {
            break;
        }
        let Some(command) = node_deletion_command(sim.world.positions(), r, k as u64 + 1) else {
            break;
        };
        // A pull whose release point falls outside the box is refused, as the planner would
        // see it: the sequence ends there.
        let Ok(outcome) = sim.execute(&command, 1.0) else {
            break;
        };
        assert!(!outcome.faulted, "{tier:?} seed {seed}: the arms tracked");
        counts.push(count(&sim));
    }
    counts
}

/// Measured with generator 4 (friction kept within 0.02 r, the tools withdrawn before they
/// swing), over six Node Deletions (the test runs four): T1 seed 2 [3, 3, 3, 2, 2, 0], T4 seed 2
/// [5, 5, 4, 3, 3, 3, 3]. Generator 3 (at b80e43c): T1 seed 2
/// [3, 3, 3, 3, 0], T4 seed 2 [5, 5, 3]. On the stiff cable on a rigid table before (EA 200 N),
/// the first Node Deletion of T1 seed 1 and of T4 seed 2 lowered the count each time (this
/// file asserted it).
#[test]
fn a_node_deletion_loosens_a_crossing_without_always_removing_it() {
    let (mut kept, mut lowered, mut kept_then_lowered) = (0, 0, false);
    for (tier, seed) in [(Tier::T1, 2), (Tier::T4, 2)] {
        let counts = deletions(tier, seed, 4);
        eprintln!("{tier:?} seed {seed}: crossings {counts:?}");
        for (k, w) in counts.windows(2).enumerate() {
            if w[1] >= w[0] {
                kept += 1;
            } else {
                lowered += 1;
                // The crossing this deletion removed had stood through the one before: that
                // one loosened it.
                kept_then_lowered |= k > 0 && counts[k - 1] <= counts[k];
            }
        }
    }
    assert!(kept > 0, "some Node Deletion left its crossing in place");
    assert!(lowered > 0, "some Node Deletion removed a crossing");
    assert!(
        kept_then_lowered,
        "a crossing that outlasted one Node Deletion went with the next: it was loosened"
    );
}
