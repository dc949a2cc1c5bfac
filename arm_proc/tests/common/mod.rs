//! Helpers shared by arm_proc's integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use test_support::process::ChildGuard;

use bus::messages::{ArmAction, ArmCommand, PrimitiveKind};

/// A Node Deletion's two actions, as HULK plans it: the left arm grasps at (0, y) with the jaw
/// closing at `theta` and pulls by `dx`; the right arm holds 2 cm to the right.
pub fn node_deletion_actions(y: f64, theta: f64, dx: f64) -> [ArmAction; 2] {
    let pull = ArmAction {
        active: 1,
        x_m: 0.0,
        y_m: y,
        theta_rad: theta,
        dx_m: dx,
        dy_m: 0.0,
        dtheta_rad: 0.0,
        grasp: 1,
    };
    let hold = ArmAction {
        x_m: 0.02,
        dx_m: 0.0,
        ..pull
    };
    [pull, hold]
}

pub fn node_deletion(command_id: u64, y: f64, theta: f64, dx: f64) -> ArmCommand {
    ArmCommand {
        command_id,
        primitive: PrimitiveKind::NodeDeletion.code(),
        actions: node_deletion_actions(y, theta, dx),
        ..Default::default()
    }
}

/// arm_proc on `config`, stopped when the test ends however it ends (a panicking test must not
/// leave a process streaming to the robot): SIGTERM first, so it removes its iceoryx2 files as
/// a service stop would, SIGKILL after 3 s.
pub fn start_arm(config: &Path) -> ChildGuard {
    ChildGuard::terminated(
        Command::new(env!("CARGO_BIN_EXE_arm_proc"))
            .arg("--config")
            .arg(config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start arm_proc"),
        Duration::from_secs(3),
    )
}
