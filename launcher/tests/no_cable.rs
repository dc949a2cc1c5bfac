//! Acceptance (step 3): with the camera's test pattern in place of a cable, the whole stack
//! commands no motion. Perception answers "no cable in view" and says why, the planner waits
//! for a usable frame, then ends the episode with that reason, and nothing reaches the arm.

mod common;

use std::path::PathBuf;
use std::time::Duration;

use common::stack::start;
use common::{built_binaries, repo_root};
use journal::{Record, read};
use stack_config::DEFAULT_TOML;

const NAMESPACE: &str = "t_no_cable";

fn write_config() -> PathBuf {
    let models = repo_root().join("models");
    let text = DEFAULT_TOML
        .replace(
            "namespace = \"untangle\"",
            &format!("namespace = \"{NAMESPACE}\""),
        )
        .replace("127.0.0.1:48051", "127.0.0.1:48271")
        .replace("127.0.0.1:48052", "127.0.0.1:48272")
        .replacen("backend = \"sim\"", "backend = \"pattern\"", 1)
        // No simulated world without its camera: the arm simulates its own PSMs in-process.
        .replace("backend = \"socket\"", "backend = \"sim\"")
        .replace("no_cable_frames = 40", "no_cable_frames = 8")
        .replace(
            "models_dir = \"models\"",
            &format!("models_dir = {:?}", models.to_string_lossy()),
        );
    assert!(
        text.contains("backend = \"pattern\"") && !text.contains("backend = \"socket\""),
        "the backend keys moved"
    );
    let path = std::env::temp_dir().join(format!("{NAMESPACE}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_test_pattern_moves_nothing_and_the_episode_ends_saying_why() {
    let bin_dir = built_binaries(&[
        "world",
        "arm_proc",
        "camera_proc",
        "perception_proc",
        "planner_proc",
    ]);
    let config = write_config();
    let run_dir = std::env::temp_dir().join(format!("{NAMESPACE}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run_dir);
    let mut stack = start(&bin_dir, &config, &run_dir);
    let status = stack.exit_status(Duration::from_secs(240));
    std::thread::sleep(Duration::from_millis(200));
    let output = stack.lines().join("\n");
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
