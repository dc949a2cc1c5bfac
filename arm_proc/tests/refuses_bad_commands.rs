//! The real arm_proc binary (in-process `sim` backend), driven through the planner's arm link: a
//! Hold is done, every unsafe command is refused with its reason and moves nothing, a command
//! sent while another runs is refused, and a valid primitive is executed and reported done.

#![allow(clippy::needless_range_loop)]

use std::time::Duration;

use crate::common;
use bus::ipc::{IpcNode, StreamSettings};
use bus::messages::{ArmAction, ArmCommand, PrimitiveKind, RejectionKind};
use common::start_arm;
use planner_proc::{ArmLink, Outcome};
use stack_config::StackConfig;
use test_support::config::TestConfig;

#[test]
fn arm_proc_refuses_unsafe_commands_and_never_claims_a_move() {
    // Dropped last: removes the namespace's iceoryx2 files once its processes are gone.
    let _cleanup = bus::ipc::NamespaceCleanup("t_arm_refusal".into());
    let path = TestConfig::new("t_arm_refusal")
        .set("arm.backend", "sim")
        .written();
    let config = StackConfig::load(&path).unwrap();
    let _arm_proc = start_arm(&path);

    let node = IpcNode::new(
        "arm_refusal_probe",
        StreamSettings::from_config(&config.ipc),
    )
    .unwrap();
    let mut arm = ArmLink::open(&node, 42).unwrap();
    assert!(arm.wait_for_arm(Duration::from_secs(10)).unwrap());
    let wait = Duration::from_secs(3);

    let hold = arm
        .send(PrimitiveKind::Hold, [ArmAction::default(); 2], 0)
        .unwrap();
    assert_eq!(arm.await_outcome(hold, wait).unwrap(), Outcome::Done);

    let grasp = ArmAction {
        active: 1,
        x_m: 0.01,
        y_m: 0.0,
        theta_rad: 0.5,
        dx_m: -0.02,
        dy_m: 0.0,
        dtheta_rad: 0.0,
        grasp: 1,
        z_m: 0.0,
    };
    let cases: [(&str, RejectionKind, [ArmAction; 2], u32); 4] = [
        (
            "NaN",
            RejectionKind::Invalid,
            [
                ArmAction {
                    y_m: f64::NAN,
                    ..grasp
                },
                grasp,
            ],
            PrimitiveKind::NodeDeletion.code(),
        ),
        (
            "outside the table workspace",
            RejectionKind::OutsideWorkspace,
            [grasp, ArmAction { dx_m: 0.5, ..grasp }],
            PrimitiveKind::NodeDeletion.code(),
        ),
        (
            "unknown primitive",
            RejectionKind::Invalid,
            [grasp, grasp],
            99,
        ),
        (
            "flag",
            RejectionKind::Invalid,
            [ArmAction { grasp: 7, ..grasp }, grasp],
            PrimitiveKind::Reidemeister.code(),
        ),
    ];
    for (i, (expect, want, actions, primitive)) in cases.into_iter().enumerate() {
        let id = 100 + i as u64;
        arm.send_raw(ArmCommand {
            command_id: id,
            episode_id: arm.episode_id(),
            primitive,
            actions,
            ..Default::default()
        })
        .unwrap();
        match arm.await_outcome(id, wait).unwrap() {
            Outcome::Rejected { kind, reason } => {
                assert!(reason.contains(expect), "{reason}");
                assert_eq!(kind, Some(want), "{reason}");
            }
            other => panic!("command {id} ({expect}): {other:?}"),
        }
    }

    let valid = arm
        .send(PrimitiveKind::NodeDeletion, [grasp, grasp], 0)
        .unwrap();
    // While it runs, another motion is refused.
    let second = arm
        .send(PrimitiveKind::Reidemeister, [grasp, grasp], 0)
        .unwrap();
    match arm.await_outcome(second, wait).unwrap() {
        Outcome::Rejected { kind, reason } => {
            assert_eq!(kind, Some(RejectionKind::Busy), "{reason}");
        }
        other => panic!("a second motion while busy: {other:?}"),
    }
    assert_eq!(
        arm.await_outcome(valid, Duration::from_secs(30)).unwrap(),
        Outcome::Done
    );
    let _ = std::fs::remove_file(&path);
}
