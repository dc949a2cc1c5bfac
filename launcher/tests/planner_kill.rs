//! Acceptance (step 6): SIGKILL planner_proc in the middle of an episode, with a primitive
//! running. The launcher restarts it; the new planner resumes from the journal without sending
//! the interrupted primitive again (arm_proc held meanwhile and reports the command as faulted),
//! recovers, and the episode finishes. The whole stack is the real binaries in simulation.

use crate::common;

use std::time::Duration;

use common::launcher::{pid_in, signal, start_episode};
use journal::{Record, read};
use test_support::config::TestConfig;

const NAMESPACE: &str = "t_planner_kill";

#[test]
fn planner_resumes_from_its_journal_after_sigkill() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup(NAMESPACE.into());
    let mut episode = start_episode(
        TestConfig::new(NAMESPACE)
            .ports([48261, 48262])
            .shipped_models()
            .set("planner.max_actions", 3),
    );
    let launcher = &mut episode.launcher;

    // The first decision is printed just before its command goes out; the Reidemeister move
    // takes 2 s, so 300 ms later it is under way.
    launcher.expect_anywhere("the first decision", Duration::from_secs(120), |l| {
        l.starts_with("planner: step 0: Reidemeister |")
    });
    let started = launcher.expect_anywhere("the planner's pid", Duration::from_secs(1), |l| {
        l.starts_with("launcher: started planner_proc (pid ")
    });
    let first_pid = pid_in(&started);
    std::thread::sleep(Duration::from_millis(300));
    signal(first_pid, libc::SIGKILL);

    let restarted =
        launcher.expect_anywhere("the planner's restart", Duration::from_secs(30), |l| {
            l.starts_with("launcher: restarted planner_proc (pid ")
        });
    assert_ne!(pid_in(&restarted), first_pid);
    let resumed = launcher.expect_anywhere("the resume", Duration::from_secs(60), |l| {
        l.starts_with("planner: resumed; step 0")
    });
    let status = launcher.wait_exit(Duration::from_secs(240));
    let output = launcher.output();
    assert!(
        status.success(),
        "launcher exit {status:?}; output:\n{output}"
    );
    assert!(output.contains("shared memory clean"), "{output}");
    // Bug 4 of step 4: the planner's death (it has a port on the frame stream too) is not taken
    // by perception for the camera's.
    assert!(
        !output.contains("the camera process died"),
        "perception said the camera died, but only the planner was killed:\n{output}"
    );

    let records = read(&episode.run_dir.join("journal.jsonl")).unwrap();
    let starts = records
        .iter()
        .filter(|r| matches!(r, Record::Start { .. }))
        .count();
    assert_eq!(starts, 1, "one episode, resumed, not a new one");
    // Never sent twice: every command id once, increasing; step 0 has one Sent.
    let sent: Vec<(u32, u64, String)> = records
        .iter()
        .filter_map(|r| match r {
            Record::Sent { step, command, .. } => {
                Some((*step, command.command_id, command.primitive.clone()))
            }
            _ => None,
        })
        .collect();
    assert!(sent.windows(2).all(|w| w[0].1 < w[1].1), "{sent:?}");
    assert_eq!(sent.iter().filter(|s| s.0 == 0).count(), 1, "{sent:?}");
    assert_eq!(sent[0].2, "Reidemeister");
    // The interrupted primitive: the arm held (faulted on the planner's death) and the new
    // planner recorded that, without sending it again.
    let outcome0 = records
        .iter()
        .find_map(|r| match r {
            Record::Outcome {
                step: 0, outcome, ..
            } => Some(outcome.clone()),
            _ => None,
        })
        .expect("step 0's outcome, written by the restarted planner");
    // Killed 300 ms into a 2 s move, the arm faults on the planner's death and holds; should the
    // move have ended first (a stalled machine), the restarted planner reads "done" instead:
    // either way it reports the arm's answer and sends nothing again.
    assert!(
        outcome0.contains("planner died") || outcome0 == "done",
        "{outcome0}; {resumed}"
    );
    assert!(resumed.contains(&outcome0), "{resumed} vs {outcome0}");
    eprintln!("{resumed}");
    assert!(
        records.iter().any(|r| matches!(r, Record::End { .. })),
        "the episode finished"
    );
}
