//! arm_proc's `crtk` backend against an independent simulated dVRK: scripts/crtk_peer.py, on
//! Eclipse Cyclone DDS (PyPI), shares none of our code. arm_proc brings both arms up (enable,
//! home), then a Reidemeister move and a Node Deletion run through it over DDS; the peer judges
//! every goal against the PSM's joint and velocity limits and counts any sent before the arm was
//! enabled and homed.

use std::process::{Command, Stdio};
use std::time::Duration;

use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{ArmAction, PrimitiveKind};
use planner_proc::arm_link::ArmWait;
use planner_proc::{ArmLink, Outcome};
use stack_config::StackConfig;
use test_support::config::{TestConfig, repo_root};
use test_support::process::ChildGuard;

use crate::common::{node_deletion_actions, start_arm};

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
    let mut peer = ChildGuard::terminated(
        Command::new(venv_python())
            .arg(repo_root().join("scripts/crtk_peer.py"))
            .args(["--domain", &domain.to_string(), "--report"])
            .arg(&report)
            .stdout(Stdio::null())
            .spawn()
            .expect("start the CRTK peer"),
        Duration::from_secs(5),
    );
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
