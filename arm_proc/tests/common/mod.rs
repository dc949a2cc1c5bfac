//! Helpers shared by arm_proc's integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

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

/// The arm_proc child, stopped when the test ends however it ends (a panicking test must not
/// leave a process streaming to the robot).
pub struct ArmProc(pub Child);

impl Drop for ArmProc {
    /// SIGTERM first, so arm_proc removes its iceoryx2 files as a service stop would; SIGKILL
    /// only if it has not exited within 3 s (or was killed already by the test).
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // SAFETY: a plain syscall on our own child's pid.
            unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
            let end = std::time::Instant::now() + std::time::Duration::from_secs(3);
            while std::time::Instant::now() < end {
                if let Ok(Some(_)) = self.0.try_wait() {
                    return;
                }
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn start_arm(config: &Path) -> ArmProc {
    ArmProc(
        Command::new(env!("CARGO_BIN_EXE_arm_proc"))
            .arg("--config")
            .arg(config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start arm_proc"),
    )
}

/// The default configuration with `edits` (from, to) applied, written to a temporary file.
pub fn write_config(name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = stack_config::DEFAULT_TOML.to_string();
    for (from, to) in edits {
        assert!(
            text.contains(from),
            "the default configuration has no {from:?}"
        );
        text = text.replace(from, to);
    }
    let path = std::env::temp_dir().join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("write the test configuration");
    path
}
