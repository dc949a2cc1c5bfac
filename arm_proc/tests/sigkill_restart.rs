//! Fault test: SIGKILL the real arm_proc while it streams a primitive to the simulated robot over
//! UDP. The robot holds its last setpoint; the restarted arm_proc reads the measured state, holds
//! there, sends no setpoint that jumps, and does not resume the interrupted primitive.

#![allow(clippy::needless_range_loop)]

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{ArmAction, ArmStatus, PrimitiveKind};
use dvrk::kinematics::VELOCITY_LIMITS;
use planner_proc::ArmLink;
use stack_config::StackConfig;
use world::{RobotOptions, SimRobot};

use crate::common;
use common::start_arm;
use test_support::config::TestConfig;

fn resident_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn killed_arm_leaves_the_robot_holding_and_restarts_from_the_measured_pose() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_kill".into());
    let path = TestConfig::new("t_arm_kill")
        .ports([48171, 48172])
        .set("arm.node_deletion_s", 6.0)
        .written();
    let config = StackConfig::load(&path).unwrap();
    let cell =
        dvrk::kinematics::Workcell::new(&arm_proc::primitives::workcell_geometry(&config.arm))
            .unwrap();
    let clients: [SocketAddr; 2] = [config.arm.left_listen, config.arm.right_listen];
    let jaw_open = config.arm.jaw_open_deg.to_radians();
    let period = Duration::from_secs_f64(config.sim_robot.period_ms / 1e3);
    let robot = SimRobot::start(
        config.arm.streamers.map(|s| s.bind_address()),
        clients,
        (cell.home_joints, [jaw_open; 2]),
        RobotOptions {
            period,
            lag: Duration::from_millis(5),
            record_goals: true,
            monitor_file: None,
        },
    )
    .unwrap();

    let node = IpcNode::new("arm_kill_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    let mut arm = ArmLink::open(&node, 7).unwrap();
    let mut arm_proc = start_arm(&path);
    assert!(arm.wait_for_arm(Duration::from_secs(10)).unwrap());
    let wait_state = |arm: &ArmLink, want: &dyn Fn(&bus::messages::ArmState) -> bool| {
        let end = Instant::now() + Duration::from_secs(10);
        let mut last = None;
        while Instant::now() < end {
            if let Some(s) = arm.latest_state().unwrap() {
                if want(&s) {
                    return s;
                }
                last = Some(s);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let last = last.map(|s| {
            format!(
                "status {} command {} phase {} fault {:?} rejected {} {:?}",
                s.status,
                s.command_id,
                s.phase,
                s.fault_reason,
                s.rejected_command_id,
                s.rejection_reason
            )
        });
        panic!("arm state never matched; last seen: {last:?}");
    };
    wait_state(&arm, &|s| s.arms[0].valid == 1);

    let actions = common::node_deletion_actions(0.01, 0.3, -0.04);
    // Start the primitive. This VM sometimes stops the test process (which hosts the simulated
    // robot) for over 30 ms while arm_proc runs on: arm_proc then rightly faults on the silent
    // robot. Like a planner, reset and send again (at most three attempts).
    let mut started = false;
    for attempt in 1..=3 {
        let id = arm.send(PrimitiveKind::NodeDeletion, actions, 0).unwrap();
        let s = wait_state(&arm, &|s| {
            (s.command_id == id && s.status == ArmStatus::Busy.code() && s.phase >= 1)
                || s.status == ArmStatus::Fault.code()
        });
        if s.status != ArmStatus::Fault.code() {
            started = true;
            break;
        }
        let reason = s.fault_reason.as_str().to_string();
        assert!(
            reason.starts_with("no measurement"),
            "unexpected fault: {reason}"
        );
        eprintln!("attempt {attempt}: the robot's process was stalled ({reason}); resetting");
        let reset = arm
            .send(PrimitiveKind::ResetFault, [ArmAction::default(); 2], 0)
            .unwrap();
        assert_eq!(
            arm.await_outcome(reset, Duration::from_secs(5)).unwrap(),
            planner_proc::Outcome::Done
        );
    }
    assert!(started, "the primitive never ran three times in a row");
    std::thread::sleep(Duration::from_millis(300));
    let rss_kib = resident_kib(arm_proc.id());

    // SIGKILL mid-primitive.
    arm_proc.child().kill().unwrap();
    arm_proc.child().wait().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let _ = robot.take_goals();
    let at_kill = robot.snapshot();
    std::thread::sleep(Duration::from_millis(400));
    let later = robot.snapshot();
    assert!(
        robot.take_goals().is_empty(),
        "nobody streams after the kill"
    );
    assert_eq!(
        at_kill.setpoint, later.setpoint,
        "the robot holds its last setpoint"
    );
    for side in 0..2 {
        for j in 0..6 {
            assert!(
                (later.position[side][j] - later.setpoint[side][j]).abs() < 1e-4,
                "the robot settles on its last setpoint"
            );
        }
    }
    assert_eq!(later.faulted, [false, false]);

    // Restart: it must begin exactly where the robot is. (States still buffered from the killed
    // process are dropped first; the new process numbers its states from 1 again.)
    let _ = arm.latest_state().unwrap();
    let _arm_proc = start_arm(&path);
    let restarted = wait_state(&arm, &|s| {
        s.seq < 100 && s.arms[0].valid == 1 && s.arms[1].valid == 1
    });
    std::thread::sleep(Duration::from_millis(500));
    let goals = robot.take_goals();
    let held = robot.snapshot();
    assert!(
        goals.len() >= 40,
        "the restarted arm streams: {} goals",
        goals.len()
    );
    for side in 0..2 {
        let mine: Vec<_> = goals
            .iter()
            .filter(|(_, s, _)| *s == side)
            .map(|(_, _, g)| *g)
            .collect();
        for j in 0..6 {
            assert!(
                (mine[0][j] - later.position[side][j]).abs() < 1e-6,
                "arm {side} joint {j}: the first goal jumps"
            );
        }
        // Holding: no motion at all, so certainly no step beyond the velocity limits.
        for w in mine.windows(2) {
            for j in 0..6 {
                assert!((w[1][j] - w[0][j]).abs() <= VELOCITY_LIMITS[j] * 0.010);
                assert!(
                    (w[1][j] - w[0][j]).abs() < 1e-9,
                    "the restarted arm moved on its own"
                );
            }
        }
    }
    for side in 0..2 {
        for j in 0..6 {
            assert!(
                (held.setpoint[side][j] - later.setpoint[side][j]).abs() < 1e-6,
                "the robot was moved"
            );
        }
    }
    // It does not resume the interrupted primitive: idle, no command of its own.
    assert_eq!(restarted.status, ArmStatus::Idle.code());
    assert_eq!(restarted.command_id, 0);
    // The robot's safety monitor judged every goal, the kill and the restart included.
    let monitor = robot.snapshot().monitor;
    assert!(monitor.goals > 100, "{monitor:?}");
    assert_eq!(monitor.total_violations(), 0, "{}", monitor.summary_line());

    let _ = std::fs::remove_file(&path);
    let rss = rss_kib.expect("arm_proc's resident size");
    println!(
        "arm_proc resident size while streaming: {:.1} MiB",
        rss as f64 / 1024.0
    );
    // 24.7 MiB in the test build at 071d368, which links the DDS library of the crtk backend
    // (arm_proc locks its memory: the whole mapped binary is resident); under 20 MiB before.
    assert!(rss < 32 * 1024, "arm_proc resident size {rss} KiB");
}
