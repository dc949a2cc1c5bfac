//! The real arm_proc binary, driven through the planner's arm link: a Hold is done, every unsafe
//! command is refused with its reason, and (without a motion backend in this build) a valid
//! motion primitive is answered with a fault instead of being reported done.

use std::process::{Command, Stdio};
use std::time::Duration;

use planner_proc::{ArmLink, Outcome};
use shared::config::{DEFAULT_TOML, StackConfig};
use shared::ipc::{IpcNode, StreamSettings};
use shared::messages::{ArmAction, ArmCommand, PrimitiveKind};

#[test]
fn arm_proc_refuses_unsafe_commands_and_never_claims_a_move() {
    let namespace = "t_arm_refusal";
    let text = DEFAULT_TOML.replace(
        "namespace = \"untangle\"",
        &format!("namespace = \"{namespace}\""),
    );
    let path = std::env::temp_dir().join(format!("{namespace}.toml"));
    std::fs::write(&path, &text).unwrap();
    let config = StackConfig::load(&path).unwrap();
    let mut arm_proc = Command::new(env!("CARGO_BIN_EXE_arm_proc"))
        .arg("--config")
        .arg(&path)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();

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
    };
    let cases: [(&str, [ArmAction; 2], u32); 4] = [
        (
            "NaN",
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
            [grasp, ArmAction { dx_m: 0.5, ..grasp }],
            PrimitiveKind::NodeDeletion.code(),
        ),
        ("unknown primitive", [grasp, grasp], 99),
        (
            "flag",
            [ArmAction { grasp: 7, ..grasp }, grasp],
            PrimitiveKind::Reidemeister.code(),
        ),
    ];
    for (i, (expect, actions, primitive)) in cases.into_iter().enumerate() {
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
            Outcome::Rejected(reason) => assert!(reason.contains(expect), "{reason}"),
            other => panic!("command {id} ({expect}): {other:?}"),
        }
    }

    let valid = arm
        .send(PrimitiveKind::NodeDeletion, [grasp, grasp], 0)
        .unwrap();
    match arm.await_outcome(valid, wait).unwrap() {
        Outcome::Fault(reason) => assert!(reason.contains("no motion backend"), "{reason}"),
        other => panic!("a move without a backend must not be reported as {other:?}"),
    }

    let _ = arm_proc.kill();
    let _ = arm_proc.wait();
    let _ = std::fs::remove_file(&path);
}
