//! Policy O end to end: the real planner, commander, primitives and simulated world, with the
//! simulator's ground truth answering every perception query. Tier 1 seed 2 (a training-range
//! seed, not one of the held-out 2001-2012) is one where O ends the episode itself by its
//! ground-truth "untangled" check after the Reidemeister move and one Node Deletion, on the
//! dense knots (seeds 1, 5 and 7 are untangled by the Reidemeister move alone).

use evaluation::{Ending, KnotCache, TrialPolicy, TrialSpec, run_trial};
use journal::{Record, read};
use sim::knots::Tier;
use stack_config::StackConfig;

#[test]
fn oracle_tier_1_seed_2_ends_untangled_and_the_simulator_agrees() {
    let config = StackConfig::defaults().unwrap();
    let scratch = test_support::temp_dir("oracle_trial");
    let run_dir = scratch.path().join("run");
    let spec = TrialSpec {
        tier: Tier::T1,
        seed: 2,
        policy: TrialPolicy::Oracle,
    };
    // No perception models: O must not need them.
    let r = run_trial(
        &config,
        None,
        &KnotCache::default(),
        spec,
        Some(run_dir.clone()),
        false,
    )
    .unwrap();
    assert_eq!(r.ending, Ending::Untangled, "{r:?}");
    assert!(r.success, "the simulator disagrees: {r:?}");
    assert!(r.clean_success, "{r:?}");
    assert_eq!(r.failure, None);
    assert!(r.node_deletions >= 1, "{r:?}");

    // The planner journaled it as it journals a learned policy's episode: the Reidemeister move
    // first, planned from the oracle's endpoints, and the end.
    let records = read(&run_dir.join("journal.jsonl")).unwrap();
    match &records[1] {
        Record::Sent { command, .. } => assert_eq!(command.primitive, "Reidemeister"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(records.last(), Some(Record::End { .. })));
}

#[test]
fn a_learned_policy_without_models_is_refused() {
    let config = StackConfig::defaults().unwrap();
    let spec = TrialSpec {
        tier: Tier::T1,
        seed: 2,
        policy: TrialPolicy::Learned(stack_config::Policy::H),
    };
    assert!(run_trial(&config, None, &KnotCache::default(), spec, None, false).is_err());
}
