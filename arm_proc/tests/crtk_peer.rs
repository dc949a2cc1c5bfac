//! arm_proc's `crtk` backend against an independent simulated dVRK: scripts/crtk_peer.py, on
//! Eclipse Cyclone DDS (PyPI), shares none of our code. arm_proc brings both arms up (enable,
//! home), then a Reidemeister move and a Node Deletion run through it over DDS; the peer judges
//! every goal against the PSM's joint and velocity limits and counts any sent before the arm was
//! enabled and homed.

use std::process::{Command, Stdio};
use std::time::Duration;

use std::path::{Path, PathBuf};

use bus::ipc::{IpcNode, NamespaceCleanup, StreamSettings};
use bus::messages::{ArmAction, ArmStatus, FaultKind, PrimitiveKind};
use planner_proc::arm_link::ArmWait;
use planner_proc::{ArmLink, Outcome};
use stack_config::StackConfig;
use test_support::TempDir;
use test_support::config::{ConfigFile, TestConfig, repo_root};
use test_support::process::ChildGuard;

use crate::common::{
    action, first_line_with, next_state, node_deletion_actions, start_arm,
    start_arm_reading_its_log,
};

/// One test's CRTK setup: a configuration (`arm.backend = "crtk"`) on a DDS domain and an
/// iceoryx2 namespace of its own, the bus node its arm link opens on, a folder for the peer's
/// reports. Fields drop in order: the namespace's iceoryx2 files go last, once the test's
/// processes are stopped.
struct Rig {
    domain: i64,
    file: ConfigFile,
    config: StackConfig,
    node: IpcNode,
    dir: TempDir,
    _cleanup: NamespaceCleanup,
}

impl Rig {
    /// `name` names the namespace (`t_arm_crtk_<name>`); a domain no other test uses keeps other
    /// tests' participants undiscovered.
    fn new(name: &str, domain: i64, dry_run: bool) -> Self {
        let namespace = format!("t_arm_crtk_{name}");
        let cleanup = NamespaceCleanup(namespace.clone());
        let file = TestConfig::new(&namespace)
            .set("arm.backend", "crtk")
            .set("crtk.domain", domain)
            .set("planner.dry_run", dry_run)
            .written();
        let config = StackConfig::load(&file).unwrap();
        let node = IpcNode::new(
            &format!("arm_crtk_{name}_probe"),
            StreamSettings::from_config(&config.ipc),
        )
        .unwrap();
        Self {
            domain,
            file,
            config,
            node,
            dir: test_support::temp_dir(&format!("arm_crtk_{name}")),
            _cleanup: cleanup,
        }
    }

    fn arm_link(&self, episode_id: u64) -> ArmLink {
        ArmLink::open(&self.node, episode_id).unwrap()
    }

    /// scripts/crtk_peer.py on this rig's domain with `options`, and where its report goes.
    fn peer(&self, report: &str, options: &[&str]) -> (ChildGuard, PathBuf) {
        let report = self.dir.path().join(report);
        (start_peer(self.domain, &report, options), report)
    }
}

/// Stops `peer` (SIGTERM: it writes its report) and reads each arm's counts from `report`.
fn peer_counts(mut peer: ChildGuard, report: &Path) -> serde_json::Value {
    peer.signal(libc::SIGTERM);
    let status = peer.stop();
    assert!(status.is_some_and(|s| s.success()), "the peer: {status:?}");
    let text = std::fs::read_to_string(report).expect("the peer's report");
    let counts: serde_json::Value = serde_json::from_str(&text).unwrap();
    counts["arms"].clone()
}

/// The training venv's Python, where the README's setup puts cyclonedds.
fn venv_python() -> std::path::PathBuf {
    let python = repo_root().join(".deps/venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `bash scripts/setup.sh --training` (the README's test command does)",
        python.display()
    );
    python
}

#[test]
fn the_python_peer_takes_a_reidemeister_move_and_a_node_deletion_over_crtk() {
    let rig = Rig::new("moves", 87, false);
    let (peer, report) = rig.peer("peer.json", &[]);
    let mut arm = rig.arm_link(11);
    let mut arm_proc = start_arm(&rig.file);
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(60)).unwrap(),
        ArmWait::Ready { dry_run: false },
        "both arms matched, enabled, homed and heard"
    );

    let wait = Duration::from_secs(60);
    let reidemeister = arm
        .send(
            PrimitiveKind::Reidemeister,
            [
                action(-0.02, 0.01, 80.0, -0.05, 0.0, 0.0, 1),
                action(0.03, -0.01, 100.0, 0.045, 0.005, 0.0, 1),
            ],
            0,
        )
        .unwrap();
    assert_eq!(
        arm.await_outcome(reidemeister, wait).unwrap(),
        Outcome::Done
    );
    let pull = arm
        .send(
            PrimitiveKind::NodeDeletion,
            node_deletion_actions(0.0, 0.3, -0.02),
            0,
        )
        .unwrap();
    assert_eq!(arm.await_outcome(pull, wait).unwrap(), Outcome::Done);
    let state = next_state(&arm);
    assert!(state.link.commands_sent > 0);
    assert_eq!(
        state.link.malformed + state.link.implausible,
        0,
        "{:?}",
        state.link
    );

    arm_proc.stop();
    let arms = peer_counts(peer, &report);
    for psm in ["PSM1", "PSM2"] {
        let c = &arms[psm];
        eprintln!("{psm}: {c}");
        assert!(
            c["goals"].as_u64().unwrap() > 100,
            "{psm} got few goals: {c}"
        );
        assert!(c["jaw_goals"].as_u64().unwrap() > 100, "{c}");
        assert_eq!(c["violations"], 0, "{psm}: {c}");
        assert_eq!(
            c["before_ready"], 0,
            "{psm}: goals before it was enabled and homed: {c}"
        );
        assert_eq!(
            c["state_commands"],
            serde_json::json!(["enable", "home"]),
            "{c}"
        );
    }
}

/// Starts scripts/crtk_peer.py on `domain`, writing its counts to `report` at SIGTERM, with
/// `options` of its own.
fn start_peer(domain: i64, report: &Path, options: &[&str]) -> ChildGuard {
    ChildGuard::terminated(
        Command::new(venv_python())
            .arg(repo_root().join("scripts/crtk_peer.py"))
            .args(["--domain", &domain.to_string(), "--report"])
            .arg(report)
            .args(options)
            .stdout(Stdio::null())
            .spawn()
            .expect("start the CRTK peer"),
        Duration::from_secs(5),
    )
}

/// The newest ArmState that `want` accepts, within `timeout`.
fn wait_state(
    arm: &ArmLink,
    timeout: Duration,
    want: &dyn Fn(&bus::messages::ArmState) -> bool,
) -> bus::messages::ArmState {
    let end = std::time::Instant::now() + timeout;
    loop {
        if let Some(s) = arm.latest_state().unwrap()
            && want(&s)
        {
            return s;
        }
        assert!(
            std::time::Instant::now() < end,
            "no such ArmState within {timeout:?}: {:?}",
            arm.latest_state().unwrap().map(|s| (
                s.status,
                s.fault_reason.as_str().to_string(),
                s.link
            ))
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The robot's DDS peer dies mid-primitive: arm_proc faults on the silence and sends nothing
/// more. A new peer (disabled, at its home) comes up: a ResetFault brings it up again (enable,
/// home) and the next primitive starts from where the new arm is, with no jump.
#[test]
fn a_peer_killed_mid_primitive_faults_the_arm_and_a_new_one_is_brought_up_by_a_reset() {
    let rig = Rig::new("kill", 88, false);
    let (mut first, _) = rig.peer("first.json", &[]);
    let timeout_ms = rig.config.arm.measurement_timeout_ms;
    let mut arm = rig.arm_link(12);
    let mut arm_proc = start_arm(&rig.file);
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(60)).unwrap(),
        ArmWait::Ready { dry_run: false }
    );
    let pull = arm
        .send(
            PrimitiveKind::NodeDeletion,
            node_deletion_actions(0.0, 0.3, -0.02),
            0,
        )
        .unwrap();
    wait_state(&arm, Duration::from_secs(10), &|s| {
        s.command_id == pull && s.status == ArmStatus::Busy.code() && s.phase >= 2
    });

    first.child().kill().unwrap();
    let killed = std::time::Instant::now();
    let _ = first.child().wait();
    let faulted = wait_state(&arm, Duration::from_secs(5), &|s| {
        s.status == ArmStatus::Fault.code()
    });
    let after = killed.elapsed();
    eprintln!(
        "faulted {:.0} ms after the peer's SIGKILL (measurement timeout {timeout_ms} ms): {}",
        after.as_secs_f64() * 1e3,
        faulted.fault_reason.as_str()
    );
    assert_eq!(faulted.fault_kind, FaultKind::MeasurementGap.code());
    // Holding: nothing more goes out (there is no one to hear it, and the new arm must not get
    // the old setpoint).
    let sent = faulted.link.commands_sent;
    std::thread::sleep(Duration::from_millis(500));
    let held = arm.latest_state().unwrap().unwrap();
    assert_eq!(held.link.commands_sent, sent, "goals sent while faulted");
    assert_eq!(held.status, ArmStatus::Fault.code());

    let (second, report) = rig.peer("second.json", &[]);
    let reset = arm
        .send(PrimitiveKind::ResetFault, [ArmAction::default(); 2], 0)
        .unwrap();
    let outcome = arm.await_outcome(reset, Duration::from_secs(60)).unwrap();
    assert_eq!(
        outcome,
        Outcome::Done,
        "the reset brings the new arm up; the arm's state: {:?}",
        arm.latest_state().unwrap().map(|s| (
            s.status,
            s.fault_reason.as_str().to_string(),
            s.arms.map(|a| a.valid),
            s.link
        ))
    );
    let again = arm
        .send(
            PrimitiveKind::NodeDeletion,
            node_deletion_actions(0.01, 0.2, -0.02),
            0,
        )
        .unwrap();
    assert_eq!(
        arm.await_outcome(again, Duration::from_secs(60)).unwrap(),
        Outcome::Done
    );
    arm_proc.stop();
    let arms = peer_counts(second, &report);
    for psm in ["PSM1", "PSM2"] {
        let c = &arms[psm];
        eprintln!("the new peer's {psm}: {c}");
        assert!(c["goals"].as_u64().unwrap() > 100, "{c}");
        assert_eq!(c["first_goal_jump"], 0, "{psm} jumped: {c}");
        assert_eq!(c["violations"], 0, "{psm}: {c}");
        assert_eq!(c["before_ready"], 0, "{psm}: {c}");
        assert_eq!(
            c["state_commands"],
            serde_json::json!(["enable", "home"]),
            "{c}"
        );
    }
}

/// A dVRK whose console will not enable the arm: arm_proc asks again and says why in one line,
/// and no goal ever leaves it.
#[test]
fn an_arm_that_refuses_enable_gets_no_goal_and_arm_proc_says_why() {
    let rig = Rig::new("refused", 85, false);
    let (peer, report) = rig.peer("peer.json", &["--refuse", "enable"]);
    let (mut arm_proc, lines) = start_arm_reading_its_log(&rig.file);
    let line = first_line_with(
        &lines,
        "not enabled 5 s after enable",
        Duration::from_secs(30),
    );
    eprintln!("{line}");
    assert!(line.contains("operating_state DISABLED"), "{line}");
    let arm = rig.arm_link(13);
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(1)).unwrap(),
        ArmWait::Up {
            silent: [true, true]
        },
        "not ready: nothing is commanded"
    );
    let state = next_state(&arm);
    assert_eq!(state.link.commands_sent, 0, "{:?}", state.link);
    arm_proc.stop();
    let arms = peer_counts(peer, &report);
    for psm in ["PSM1", "PSM2"] {
        let c = &arms[psm];
        assert_eq!(
            (c["goals"].as_u64(), c["jaw_goals"].as_u64()),
            (Some(0), Some(0)),
            "{c}"
        );
        assert!(
            c["refused_state_commands"].as_u64().unwrap() >= 2,
            "asked again: {c}"
        );
        assert_eq!(c["state"], "DISABLED", "{c}");
    }
}

/// A dry run over CRTK: arm_proc hears the disabled arm as it is and plans and answers a Node
/// Deletion, and the peer gets nothing at all: no goal, and no state command (`enable` would
/// power the arm, `home` move it).
#[test]
fn a_dry_run_sends_the_peer_no_goal_and_no_state_command() {
    let rig = Rig::new("dry", 84, true);
    let (peer, report) = rig.peer("peer.json", &[]);
    let mut arm = rig.arm_link(14);
    let mut arm_proc = start_arm(&rig.file);
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(60)).unwrap(),
        ArmWait::Ready { dry_run: true },
        "the disabled arm is heard"
    );
    let pull = arm
        .send(
            PrimitiveKind::NodeDeletion,
            node_deletion_actions(0.0, 0.3, -0.02),
            0,
        )
        .unwrap();
    assert_eq!(
        arm.await_outcome(pull, Duration::from_secs(30)).unwrap(),
        Outcome::Done
    );
    std::thread::sleep(Duration::from_millis(300));
    arm_proc.stop();
    let arms = peer_counts(peer, &report);
    for psm in ["PSM1", "PSM2"] {
        let c = &arms[psm];
        eprintln!("{psm} in the dry run: {c}");
        assert_eq!(
            (c["goals"].as_u64(), c["jaw_goals"].as_u64()),
            (Some(0), Some(0)),
            "{c}"
        );
        assert_eq!(c["state_commands"], serde_json::json!([]), "{c}");
        assert_eq!(c["state"], "DISABLED", "{c}");
    }
}
