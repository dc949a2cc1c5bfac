//! The command-stream watchdog: when the planner process dies (SIGKILL) while its primitive
//! runs, arm_proc faults and holds instead of finishing a motion nobody is watching.
//! The planner here is this test binary run again as a child (the ignored helper test below).

use crate::common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{ArmStatus, FaultKind, PrimitiveKind};
use common::start_arm;
use planner_proc::ArmLink;
use stack_config::StackConfig;
use test_support::config::TestConfig;

const HELPER_ENV: &str = "UNTANGLE_TEST_PLANNER_HELPER";

/// Runs only as the child: sends a long Node Deletion, then waits to be killed.
#[test]
#[ignore = "helper process of arm_holds_when_the_planner_dies_mid_primitive"]
fn helper_planner_process() {
    if std::env::var(HELPER_ENV).is_err() {
        return;
    }
    let config = StackConfig::for_process(&[]).unwrap();
    let node = IpcNode::new("planner_proc", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut arm = ArmLink::open(&node, 99).unwrap();
    assert!(arm.wait_for_arm(Duration::from_secs(10)).unwrap());
    arm.send(
        PrimitiveKind::NodeDeletion,
        common::node_deletion_actions(0.01, 0.3, -0.04),
        0,
    )
    .unwrap();
    std::thread::sleep(Duration::from_secs(60));
}

#[test]
fn arm_holds_when_the_planner_dies_mid_primitive() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_planner_death".into());
    let path = TestConfig::new("t_arm_planner_death")
        .set("arm.backend", "sim")
        .written();
    let config = StackConfig::load(&path).unwrap();
    let _arm_proc = start_arm(&path);
    let node = IpcNode::new(
        "planner_death_probe",
        StreamSettings::from_config(&config.ipc),
    )
    .unwrap();
    let observer = ArmLink::open(&node, 0).unwrap();
    assert!(observer.wait_for_arm(Duration::from_secs(10)).unwrap());

    // The helper's name as libtest knows it: its module path without the crate's name, so the
    // file runs alone or as a module of the crate's integration tests.
    let helper = concat!(module_path!(), "::helper_planner_process");
    let helper = helper.split_once("::").map_or(helper, |(_, name)| name);
    let mut planner = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", helper, "--ignored"])
        .env(HELPER_ENV, "1")
        .env("UNTANGLE_CONFIG", &path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let wait_for = |want: &dyn Fn(&bus::messages::ArmState) -> bool| {
        let end = Instant::now() + Duration::from_secs(10);
        while Instant::now() < end {
            if let Some(s) = observer.latest_state().unwrap()
                && want(&s)
            {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    };
    let busy = wait_for(&|s| s.status == ArmStatus::Busy.code());
    let killed_at = Instant::now();
    planner.kill().unwrap();
    planner.wait().unwrap();
    assert!(
        busy.is_some(),
        "the helper planner never started its primitive"
    );
    let fault = wait_for(&|s| s.status == ArmStatus::Fault.code()).expect("the arm did not fault");
    assert!(
        fault.fault_reason.as_str().contains("planner died"),
        "{:?}",
        fault.fault_reason
    );
    assert_eq!(fault.fault_kind, FaultKind::External.code());
    // Noticed at the next reaping, within a few of the 100 ms command deadlines.
    assert!(
        killed_at.elapsed() < Duration::from_secs(2),
        "{:?}",
        killed_at.elapsed()
    );
    // Holding: the setpoint no longer changes.
    std::thread::sleep(Duration::from_millis(100));
    let a = wait_for(&|_| true).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let b = wait_for(&|_| true).unwrap();
    assert_eq!(a.arms[0].setpoint, b.arms[0].setpoint);
    assert_eq!(b.status, ArmStatus::Fault.code());
    let _ = std::fs::remove_file(&path);
}
