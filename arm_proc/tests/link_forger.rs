//! The real arm_proc against the simulated dVRK, with a local process forging measured_js from a
//! port of its own: the forger receives no goal, the arm's measured pose stays the robot's, and
//! `ArmState.link.from_unknown` counts every forged datagram.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use bus::ipc::{IpcNode, StreamSettings};
use dvrk::protocol::{self, Datagram};
use planner_proc::ArmLink;
use stack_config::StackConfig;
use world::{RobotOptions, SimRobot};

use crate::common;
use common::start_arm;
use test_support::config::TestConfig;

/// The next ArmState published (at 100 Hz).
fn next_state(arm: &ArmLink) -> bus::messages::ArmState {
    let end = Instant::now() + Duration::from_secs(2);
    loop {
        if let Some(s) = arm.latest_state().unwrap() {
            return s;
        }
        assert!(Instant::now() < end, "no ArmState for 2 s");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_forger_on_the_robot_pc_gets_no_goal_and_is_counted() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_forger".into());
    let path = TestConfig::new("t_arm_forger")
        .ports([48191, 48192])
        .written();
    let config = StackConfig::load(&path).unwrap();
    let cell =
        dvrk::kinematics::Workcell::new(&arm_proc::primitives::workcell_geometry(&config.arm))
            .unwrap();
    let listen = [config.arm.left_listen, config.arm.right_listen];
    let robot = SimRobot::start(
        config.arm.streamers.map(|s| s.bind_address()),
        listen,
        (cell.home_joints, [config.arm.jaw_open_deg.to_radians(); 2]),
        RobotOptions {
            period: Duration::from_secs_f64(config.sim_robot.period_ms / 1e3),
            lag: Duration::from_millis(5),
            record_goals: false,
            monitor_file: None,
        },
    )
    .unwrap();
    let node = IpcNode::new("arm_forger_probe", StreamSettings::from_config(&config.ipc)).unwrap();
    let arm = ArmLink::open(&node, 0).unwrap();
    let _arm_proc = start_arm(&path);
    assert!(arm.wait_for_arm(Duration::from_secs(10)).unwrap());
    let before = next_state(&arm).link;

    // 100 Hz for 3 s, as the attacker did, claiming all joints at zero.
    let forger = UdpSocket::bind("127.0.0.1:0").unwrap();
    forger.set_nonblocking(true).unwrap();
    let (mut out, mut buf) = (Datagram::new(), [0u8; 4096]);
    let (mut forged, mut goals) = (0u64, 0u64);
    let end = Instant::now() + Duration::from_secs(3);
    while Instant::now() < end {
        for to in listen {
            protocol::encode_measured_js(&[0.0; 6], &[0.0; 6], 0.0, &mut out).unwrap();
            forger.send_to(out.as_bytes(), to).unwrap();
            forged += 1;
        }
        while forger.recv_from(&mut buf).is_ok() {
            goals += 1;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
    while forger.recv_from(&mut buf).is_ok() {
        goals += 1;
    }
    assert_eq!(goals, 0, "goal datagrams delivered to the forger");
    // The state is published at 100 Hz: wait for one that has counted them all.
    let deadline = Instant::now() + Duration::from_secs(2);
    let state = loop {
        let s = next_state(&arm);
        if s.link.from_unknown - before.from_unknown >= forged || Instant::now() > deadline {
            break s;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(state.link.from_unknown - before.from_unknown, forged);
    assert!(
        state.link.commands_sent > before.commands_sent,
        "the robot kept its goals"
    );
    for side in 0..2 {
        for j in 0..6 {
            assert!(
                (state.arms[side].joints[j] - cell.home_joints[side][j]).abs() < 1e-3,
                "PSM{} joint {}: {} measured, the robot is at {}",
                side + 1,
                j + 1,
                state.arms[side].joints[j],
                cell.home_joints[side][j]
            );
        }
    }
    let monitor = robot.snapshot().monitor;
    assert!(monitor.goals > 0);
    assert_eq!(monitor.total_violations(), 0, "{}", monitor.summary_line());
    let _ = std::fs::remove_file(&path);
}
