//! Acceptance (step 3): with the camera's test pattern in place of a cable, the whole stack
//! commands no motion. Perception answers "no cable in view" and says why, the planner waits
//! for a usable frame, then ends the episode with that reason, and nothing reaches the arm.

use crate::common;

use std::time::Duration;

use common::launcher::start_episode;
use journal::{EndKind, Record, read};
use test_support::config::TestConfig;

const NAMESPACE: &str = "t_no_cable";

#[test]
fn the_test_pattern_moves_nothing_and_the_episode_ends_saying_why() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup(NAMESPACE.into());
    let mut episode = start_episode(
        TestConfig::new(NAMESPACE)
            .ports([48271, 48272])
            .shipped_models()
            // The camera: the test pattern.
            .set("camera.backend", "pattern")
            // No simulated world without its camera: the arm simulates its PSMs in-process.
            .set("arm.backend", "sim")
            .set("planner.no_cable_frames", 8),
    );
    let status = episode.launcher.wait_exit(Duration::from_secs(240));
    let output = episode.launcher.output();
    assert!(
        status.success(),
        "launcher exit {status:?}; output:\n{output}"
    );

    // The planner said why it waited, and why it ended.
    assert!(
        output.contains("not a cable on a dark table; commanding no motion"),
        "{output}"
    );
    assert!(
        !output.contains("planner: step "),
        "a decision was made on the pattern:\n{output}"
    );
    let records = read(&episode.run_dir.join("journal.jsonl")).unwrap();
    assert!(
        !records.iter().any(|r| matches!(r, Record::Sent { .. })),
        "a command was sent: {records:?}"
    );
    match records.last() {
        Some(Record::End {
            reason,
            actions,
            end_kind,
            ..
        }) => {
            assert_eq!(*end_kind, Some(EndKind::NoCableInView));
            assert!(
                reason.starts_with("nothing to act on: no cable in view")
                    && reason.ends_with("(8 frames in a row)"),
                "{reason}"
            );
            assert_eq!(*actions, 0);
        }
        other => panic!("the journal does not end the episode: {other:?}"),
    }
    assert!(output.contains("shared memory clean"), "{output}");
}
