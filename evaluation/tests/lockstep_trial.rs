//! One lock-step trial end to end: the seeded tier-1 knot of the main job, H+L+S, with its run
//! folder (journal, frames) and the report written from it.

use evaluation::{FailureMode, KnotCache, TrialPolicy, TrialSpec, run_trial};
use journal::{Record, read};
use perception_proc::Perception;
use sim::knots::Tier;
use stack_config::{Policy, StackConfig};

#[test]
fn tier_1_seed_1_is_untangled_and_journaled() {
    let mut config = StackConfig::defaults().unwrap();
    config.perception.models_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../models").into();
    let mut perception = Perception::start(&config).expect("models");
    let scratch = test_support::temp_dir("lockstep_trial");
    let run_dir = scratch.path().join("run");
    let spec = TrialSpec {
        tier: Tier::T1,
        seed: 1,
        policy: TrialPolicy::Learned(Policy::HLS),
    };
    let r = run_trial(
        &config,
        Some(&mut perception),
        &KnotCache::default(),
        spec,
        Some(run_dir.clone()),
        false,
    )
    .unwrap();
    assert!(r.success, "{r:?}");
    assert_eq!(r.failure, None);
    assert!(r.actions >= 1 && r.actions <= config.planner.max_actions);

    let records = read(&run_dir.join("journal.jsonl")).unwrap();
    assert!(matches!(records.first(), Some(Record::Start { .. })));
    assert!(
        matches!(records.last(), Some(Record::End { .. })),
        "{:?}",
        records.last()
    );
    let sent = records
        .iter()
        .filter(|r| matches!(r, Record::Sent { .. }))
        .count();
    let outcomes = records
        .iter()
        .filter(|r| matches!(r, Record::Outcome { .. }))
        .count();
    assert_eq!(sent, outcomes);
    assert_eq!(sent as u32, r.actions);
    match &records[1] {
        Record::Sent {
            command, frame_png, ..
        } => {
            assert_eq!(command.primitive, "Reidemeister");
            assert_eq!(command.arms.len(), 2);
            assert!(
                run_dir
                    .join(frame_png.as_ref().expect("frame saved"))
                    .is_file()
            );
        }
        other => panic!("{other:?}"),
    }
    let report = report::write_report(&run_dir).unwrap();
    assert_eq!(report.steps, sent);
    assert!(run_dir.join("figures/episode.png").is_file());
    // The failure letters match the paper's.
    let letters: String = FailureMode::PAPER.iter().map(|m| m.letter()).collect();
    assert_eq!(letters, "ABCDE");
}
