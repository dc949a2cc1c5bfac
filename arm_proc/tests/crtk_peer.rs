//! arm_proc's `crtk` backend against an independent simulated dVRK: scripts/crtk_peer.py, on
//! Eclipse Cyclone DDS (PyPI), shares none of our code. arm_proc brings both arms up (enable,
//! home), then a Reidemeister move and a Node Deletion run through it over DDS; the peer judges
//! every goal against the PSM's joint and velocity limits and counts any sent before the arm was
//! enabled and homed.

use std::process::{Command, Stdio};
use std::time::Duration;

use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{ArmAction, ArmStatus, FaultKind, PrimitiveKind};
use planner_proc::arm_link::ArmWait;
use planner_proc::{ArmLink, Outcome};
use stack_config::StackConfig;
use test_support::config::{TestConfig, repo_root};
use test_support::process::ChildGuard;

use crate::common::{first_line_with, node_deletion_actions, start_arm, start_arm_reading_its_log};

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
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_crtk".into());
    // A DDS domain of its own: no other test's participants are discovered.
    let domain = 87;
    let dir = test_support::temp_dir("arm_crtk_peer");
    let report = dir.path().join("peer.json");
    let mut peer = start_peer(domain, &report, &[]);
    let path = TestConfig::new("t_arm_crtk")
        .set("arm.backend", "crtk")
        .set("crtk.domain", domain)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let node = IpcNode::new("arm_crtk_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut arm = ArmLink::open(&node, 11).unwrap();
    let mut arm_proc = start_arm(&path);
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(60)).unwrap(),
        ArmWait::Ready { dry_run: false },
        "both arms matched, enabled, homed and heard"
    );

    let grasp = |x: f64, y: f64, theta_deg: f64, dx: f64, dy: f64| ArmAction {
        active: 1,
        x_m: x,
        y_m: y,
        theta_rad: theta_deg.to_radians(),
        dx_m: dx,
        dy_m: dy,
        dtheta_rad: 0.0,
        grasp: 1,
    };
    let wait = Duration::from_secs(60);
    let reidemeister = arm
        .send(
            PrimitiveKind::Reidemeister,
            [
                grasp(-0.02, 0.01, 80.0, -0.05, 0.0),
                grasp(0.03, -0.01, 100.0, 0.045, 0.005),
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
    let end = std::time::Instant::now() + Duration::from_secs(2);
    let state = loop {
        if let Some(s) = arm.latest_state().unwrap() {
            break s;
        }
        assert!(std::time::Instant::now() < end, "no ArmState for 2 s");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(state.link.commands_sent > 0);
    assert_eq!(
        state.link.malformed + state.link.implausible,
        0,
        "{:?}",
        state.link
    );

    arm_proc.stop();
    peer.signal(libc::SIGTERM);
    let status = peer.stop();
    assert!(status.is_some_and(|s| s.success()), "the peer: {status:?}");
    let text = std::fs::read_to_string(&report).expect("the peer's report");
    let counts: serde_json::Value = serde_json::from_str(&text).unwrap();
    for psm in ["PSM1", "PSM2"] {
        let c = &counts["arms"][psm];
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
    let _ = std::fs::remove_file(&path);
}

/// Starts scripts/crtk_peer.py on `domain`, writing its counts to `report` at SIGTERM, with
/// `options` of its own.
fn start_peer(domain: i64, report: &std::path::Path, options: &[&str]) -> ChildGuard {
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
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_crtk_kill".into());
    let domain = 88;
    let dir = test_support::temp_dir("arm_crtk_kill");
    let mut first = start_peer(domain, &dir.path().join("first.json"), &[]);
    let path = TestConfig::new("t_arm_crtk_kill")
        .set("arm.backend", "crtk")
        .set("crtk.domain", domain)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let timeout_ms = config.arm.measurement_timeout_ms;
    let node = IpcNode::new("arm_crtk_kill", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut arm = ArmLink::open(&node, 12).unwrap();
    let mut arm_proc = start_arm(&path);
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

    let report = dir.path().join("second.json");
    let mut second = start_peer(domain, &report, &[]);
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
    second.signal(libc::SIGTERM);
    assert!(second.stop().is_some_and(|s| s.success()));
    let counts: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for psm in ["PSM1", "PSM2"] {
        let c = &counts["arms"][psm];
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
    let _ = std::fs::remove_file(&path);
}

/// A dVRK whose console will not enable the arm: arm_proc asks again and says why in one line,
/// and no goal ever leaves it.
#[test]
fn an_arm_that_refuses_enable_gets_no_goal_and_arm_proc_says_why() {
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_crtk_refused".into());
    let domain = 85;
    let dir = test_support::temp_dir("arm_crtk_refused");
    let report = dir.path().join("peer.json");
    let mut peer = start_peer(domain, &report, &["--refuse", "enable"]);
    let path = TestConfig::new("t_arm_crtk_refused")
        .set("arm.backend", "crtk")
        .set("crtk.domain", domain)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let (mut arm_proc, lines) = start_arm_reading_its_log(path.path());
    let line = first_line_with(
        &lines,
        "not enabled 5 s after enable",
        Duration::from_secs(30),
    );
    eprintln!("{line}");
    assert!(line.contains("operating_state DISABLED"), "{line}");
    let node = IpcNode::new("arm_crtk_refused", StreamSettings::from_config(&config.ipc)).unwrap();
    let arm = ArmLink::open(&node, 13).unwrap();
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(1)).unwrap(),
        ArmWait::Up {
            silent: [true, true]
        },
        "not ready: nothing is commanded"
    );
    let state = crate::common::next_state(&arm);
    assert_eq!(state.link.commands_sent, 0, "{:?}", state.link);
    arm_proc.stop();
    peer.signal(libc::SIGTERM);
    assert!(peer.stop().is_some_and(|s| s.success()));
    let counts: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for psm in ["PSM1", "PSM2"] {
        let c = &counts["arms"][psm];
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
    let _ = std::fs::remove_file(&path);
}

/// A dry run over CRTK: arm_proc hears the disabled arm as it is and plans and answers a Node
/// Deletion, and the peer gets nothing at all: no goal, and no state command (`enable` would
/// power the arm, `home` move it).
#[test]
fn a_dry_run_sends_the_peer_no_goal_and_no_state_command() {
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_crtk_dry".into());
    let domain = 84;
    let dir = test_support::temp_dir("arm_crtk_dry");
    let report = dir.path().join("peer.json");
    let mut peer = start_peer(domain, &report, &[]);
    let path = TestConfig::new("t_arm_crtk_dry")
        .set("arm.backend", "crtk")
        .set("crtk.domain", domain)
        .set("planner.dry_run", true)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let node = IpcNode::new("arm_crtk_dry", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut arm = ArmLink::open(&node, 14).unwrap();
    let mut arm_proc = start_arm(&path);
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
    peer.signal(libc::SIGTERM);
    assert!(peer.stop().is_some_and(|s| s.success()));
    let counts: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for psm in ["PSM1", "PSM2"] {
        let c = &counts["arms"][psm];
        eprintln!("{psm} in the dry run: {c}");
        assert_eq!(
            (c["goals"].as_u64(), c["jaw_goals"].as_u64()),
            (Some(0), Some(0)),
            "{c}"
        );
        assert_eq!(c["state_commands"], serde_json::json!([]), "{c}");
        assert_eq!(c["state"], "DISABLED", "{c}");
    }
    let _ = std::fs::remove_file(&path);
}
