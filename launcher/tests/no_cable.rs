//! Acceptance (step 3): with the camera's test pattern in place of a cable, the whole stack
//! commands no motion. Perception answers "no cable in view" and says why, the planner waits
//! for a usable frame, then ends the episode with that reason, and nothing reaches the arm.

mod common;

use std::time::Duration;

use common::built_binaries;
use common::launcher::Launcher;
use journal::{Record, read};
use test_support::config::TestConfig;

const NAMESPACE: &str = "t_no_cable";

#[test]
fn the_test_pattern_moves_nothing_and_the_episode_ends_saying_why() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup(NAMESPACE.into());
    let bin_dir = built_binaries(&[
        "world",
        "arm_proc",
        "camera_proc",
        "perception_proc",
        "planner_proc",
    ]);
    let config = TestConfig::new(NAMESPACE)
        .ports([48271, 48272])
        .shipped_models()
        // The camera: the test pattern.
        .set("camera.backend", "pattern")
        // No simulated world without its camera: the arm simulates its PSMs in-process.
        .set("arm.backend", "sim")
        .set("planner.no_cable_frames", 8)
        .written();
    let run = test_support::temp_dir(NAMESPACE);
    let run_dir = run.path().join("run");
    let run_arg = run_dir.to_string_lossy();
    let mut launcher = Launcher::start(&bin_dir, &config, &["--", "--run-dir", &run_arg]);
    let status = launcher.wait_exit(Duration::from_secs(240));
    let output = launcher.output();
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
    let records = read(&run_dir.join("journal.jsonl")).unwrap();
    assert!(
        !records.iter().any(|r| matches!(r, Record::Sent { .. })),
        "a command was sent: {records:?}"
    );
    match records.last() {
        Some(Record::End {
            reason, actions, ..
        }) => {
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
    let _ = std::fs::remove_dir_all(&run_dir);
}
