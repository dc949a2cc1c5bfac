//! Policy O end to end: the real planner, commander, primitives and simulated world, with the
//! simulator's ground truth answering every perception query. Tier 1 seed 103 (a development
//! seed, not one of the held-out 2001-2012) is one where O ends the episode itself by its
//! ground-truth "untangled" check after the Reidemeister move and two Node Deletions (on
//! generator 4 the Reidemeister move alone unties seed 2).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use std::path::Path;

use evaluation::{Ending, KnotCache, TrialPolicy, TrialResult, TrialSpec, run_trial};
use journal::{Record, read};
use sim::knots::Tier;
use stack_config::StackConfig;

/// O on tier 1 seed 103 (a development seed: two Node Deletions), its knot generated afresh, journaled into `run_dir`. No perception
/// models: O must not need them.
fn oracle_tier_1_seed_103(config: &StackConfig, run_dir: &Path) -> TrialResult {
    let spec = TrialSpec {
        tier: Tier::T1,
        seed: 103,
        policy: TrialPolicy::Oracle,
    };
    run_trial(
        config,
        None,
        &KnotCache::default(),
        spec,
        Some(run_dir.to_path_buf()),
        false,
    )
    .unwrap()
}

/// The trial and its journal.
type Journaled = (TrialResult, Vec<Record>);

/// The trial in a scratch run folder, and its journal read back.
fn journaled_trial(name: &str) -> Journaled {
    let config = StackConfig::defaults().unwrap();
    let scratch = test_support::temp_dir(name);
    let run_dir = scratch.path().join("run");
    let r = oracle_tier_1_seed_103(&config, &run_dir);
    (r, read(&run_dir.join("journal.jsonl")).unwrap())
}

/// The trial on an unloaded machine, run once for the two tests that look at it (21 s at
/// opt-level 0; the starved-machine test ran it a second time).
fn trial_alone() -> &'static Journaled {
    static ALONE: OnceLock<Journaled> = OnceLock::new();
    ALONE.get_or_init(|| journaled_trial("oracle_alone"))
}

/// What the trial sent, without the issue times (the machine's; what was sent is the trial's).
fn sent(records: &[Record]) -> Vec<String> {
    records
        .iter()
        .filter_map(|record| match record {
            Record::Sent { command, .. } => {
                let mut command = command.clone();
                command.issued_ns = 0;
                Some(format!("{command:?}"))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn oracle_tier_1_seed_103_ends_untangled_and_the_simulator_agrees() {
    let (r, records) = trial_alone();
    assert_eq!(r.ending, Ending::Untangled, "{r:?}");
    assert!(r.success, "the simulator disagrees: {r:?}");
    assert!(r.clean_success, "{r:?}");
    assert_eq!(r.failure, None);
    assert!(r.node_deletions >= 1, "{r:?}");

    // The planner journaled it as it journals a learned policy's episode: the Reidemeister move
    // first, planned from the oracle's endpoints, and the end.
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

/// A lock-step result depends on the seed alone: the same trial, its knot generated afresh,
/// while busy threads keep every core of the machine loaded, takes the same steps and ends the
/// same way (a wall-clock budget once ended such trials "no outcome from the arm in time").
#[test]
fn a_trial_on_a_starved_machine_takes_the_same_steps() {
    let (alone, alone_records) = trial_alone();
    let alone_sent = sent(alone_records);

    let stop = Arc::new(AtomicBool::new(false));
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let hogs: Vec<_> = (0..cores)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    let (starved, starved_records) = journaled_trial("oracle_starved");
    let starved_sent = sent(&starved_records);
    stop.store(true, Ordering::Relaxed);
    for h in hogs {
        h.join().unwrap();
    }

    assert_eq!(starved_sent, alone_sent);
    assert_eq!(
        (
            starved.ending,
            starved.success,
            starved.actions,
            starved.node_deletions
        ),
        (
            alone.ending,
            alone.success,
            alone.actions,
            alone.node_deletions
        ),
    );
    assert_eq!(starved.arm_s, alone.arm_s);
    assert!(!starved.cut_short && !alone.cut_short);
}
