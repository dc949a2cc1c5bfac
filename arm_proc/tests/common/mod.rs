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
        z_m: 0.0,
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

/// One side's action of a command, angles in degrees (`grasp` 1: the jaw closes on the cable).
#[allow(clippy::too_many_arguments)]
pub fn action(
    x: f64,
    y: f64,
    theta_deg: f64,
    dx: f64,
    dy: f64,
    dtheta_deg: f64,
    grasp: u32,
) -> ArmAction {
    ArmAction {
        active: 1,
        x_m: x,
        y_m: y,
        theta_rad: theta_deg.to_radians(),
        dx_m: dx,
        dy_m: dy,
        dtheta_rad: dtheta_deg.to_radians(),
        grasp,
        z_m: 0.0,
    }
}

/// arm_proc on `config`, its log to `stderr`, stopped when the test ends however it ends (a
/// panicking test must not leave a process streaming to the robot): SIGTERM first, so it
/// removes its iceoryx2 files as a service stop would, SIGKILL after 3 s.
fn spawn_arm(config: &Path, stderr: Stdio) -> ChildGuard {
    ChildGuard::terminated(
        Command::new(env!("CARGO_BIN_EXE_arm_proc"))
            .arg("--config")
            .arg(config)
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .expect("start arm_proc"),
        Duration::from_secs(3),
    )
}

/// arm_proc on `config`, its log discarded.
pub fn start_arm(config: &Path) -> ChildGuard {
    spawn_arm(config, Stdio::null())
}

/// arm_proc on `config`, and its log's lines as they come.
pub fn start_arm_reading_its_log(config: &Path) -> (ChildGuard, std::sync::mpsc::Receiver<String>) {
    let mut arm_proc = spawn_arm(config, Stdio::piped());
    let stderr = arm_proc.child().stderr.take().unwrap();
    let (tx, lines) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufRead::lines(std::io::BufReader::new(stderr)).map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (arm_proc, lines)
}

/// The first line that contains `text`, within `timeout`; panics with what was said instead.
pub fn first_line_with(
    lines: &std::sync::mpsc::Receiver<String>,
    text: &str,
    timeout: Duration,
) -> String {
    let end = std::time::Instant::now() + timeout;
    let mut seen = vec![];
    loop {
        let left = end.saturating_duration_since(std::time::Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) if line.contains(text) => return line,
            Ok(line) => seen.push(line),
            Err(_) => panic!("no line with {text:?}; arm_proc said:\n{}", seen.join("\n")),
        }
    }
}

/// The next ArmState arm_proc publishes (within 2 s).
pub fn next_state(arm: &planner_proc::ArmLink) -> bus::messages::ArmState {
    let end = std::time::Instant::now() + Duration::from_secs(2);
    loop {
        if let Some(s) = arm.latest_state().unwrap() {
            return s;
        }
        assert!(std::time::Instant::now() < end, "no ArmState for 2 s");
        std::thread::sleep(Duration::from_millis(5));
    }
}
