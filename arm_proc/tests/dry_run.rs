//! A dry run through the real arm_proc and the simulated dVRK over UDP: a Node Deletion and a
//! Home are reviewed, planned and answered done, and the robot hears not one goal; an unsafe
//! command is still refused with its reason.

use std::time::Duration;

use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{ArmAction, PrimitiveKind};
use planner_proc::arm_link::ArmWait;
use planner_proc::{ArmLink, Outcome};
use stack_config::StackConfig;
use world::{RobotOptions, SimRobot};

use crate::common;
use common::{node_deletion_actions, start_arm};
use test_support::config::TestConfig;

#[test]
fn a_dry_run_answers_each_command_and_the_robot_hears_no_goal() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_dry".into());
    let path = TestConfig::new("t_arm_dry")
        .ports([48401, 48402])
        .set("planner.dry_run", true)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let cell =
        dvrk::kinematics::Workcell::new(&arm_proc::primitives::workcell_geometry(&config.arm))
            .unwrap();
    let robot = SimRobot::start(
        config.arm.streamers.map(|s| s.bind_address()),
        [config.arm.left_listen, config.arm.right_listen],
        (cell.home_joints, [config.arm.jaw_open_deg.to_radians(); 2]),
        RobotOptions {
            period: Duration::from_secs_f64(config.sim_robot.period_ms / 1e3),
            lag: Duration::from_millis(5),
            record_goals: false,
            monitor_file: None,
        },
    )
    .unwrap();
    let node = IpcNode::new("arm_dry_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut arm = ArmLink::open(&node, 7).unwrap();
    let _arm_proc = start_arm(&path);
    assert_eq!(
        arm.wait_for_arm_ready(Duration::from_secs(10)).unwrap(),
        ArmWait::Ready { dry_run: true }
    );

    let wait = Duration::from_secs(3);
    let pull = arm
        .send(
            PrimitiveKind::NodeDeletion,
            node_deletion_actions(0.0, 0.3, -0.02),
            0,
        )
        .unwrap();
    assert_eq!(arm.await_outcome(pull, wait).unwrap(), Outcome::Done);
    let home = arm
        .send(PrimitiveKind::Home, [ArmAction::default(); 2], 0)
        .unwrap();
    assert_eq!(arm.await_outcome(home, wait).unwrap(), Outcome::Done);
    // Still reviewed: a grasp off the table is refused as in a run.
    let mut off_table = node_deletion_actions(0.0, 0.3, -0.02);
    off_table[0].y_m = 5.0;
    let refused = arm.send(PrimitiveKind::NodeDeletion, off_table, 0).unwrap();
    assert!(
        matches!(
            arm.await_outcome(refused, wait).unwrap(),
            Outcome::Rejected { .. }
        ),
        "a dry run reviews commands as a run does"
    );

    // A second of streaming time more: nothing goes out, from the robot's side or arm_proc's.
    std::thread::sleep(Duration::from_secs(1));
    let state = arm
        .latest_state()
        .unwrap()
        .expect("arm_proc publishes at 100 Hz");
    assert_eq!(state.dry_run, 1);
    assert_eq!(state.link.commands_sent, 0, "arm_proc sent goals");
    assert!(
        state.link.datagrams_received > 0,
        "the robot's measurements were heard"
    );
    let snapshot = robot.snapshot();
    assert_eq!(snapshot.monitor.goals, 0, "the robot heard goals");
    assert_eq!(snapshot.commands, 0);
    for side in 0..2 {
        assert_eq!(
            snapshot.position[side],
            cell.home_joints[side],
            "PSM{} moved",
            side + 1
        );
    }
    let _ = std::fs::remove_file(&path);
}
