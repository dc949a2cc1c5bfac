//! planner_proc binary. In this build it runs the arm check: a Hold (must be done) and a
//! command holding NaN (must be refused without motion), through the real arm_proc.

use std::process::ExitCode;
use std::time::Duration;

use planner_proc::{ArmLink, Outcome};
use shared::clock::monotonic_ns;
use shared::config::StackConfig;
use shared::ipc::{IpcNode, StreamSettings};
use shared::messages::{ArmAction, ArmCommand, PrimitiveKind};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match shared::cli::config_or_exit("planner_proc", &args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match check_arm(&config) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("planner_proc: {e}");
            ExitCode::FAILURE
        }
    }
}

fn check_arm(config: &StackConfig) -> Result<bool, shared::ipc::IpcError> {
    let node = IpcNode::new("planner_proc", StreamSettings::from_config(&config.ipc))?;
    let mut arm = ArmLink::open(&node, monotonic_ns())?;
    if !arm.wait_for_arm(Duration::from_secs(5))? {
        println!("planner_proc: no arm_proc heard from in 5 s (is it running on this namespace?)");
        return Ok(false);
    }

    let hold = arm.send(PrimitiveKind::Hold, [ArmAction::default(); 2], 0)?;
    let hold_outcome = arm.await_outcome(hold, Duration::from_secs(2))?;
    println!("planner_proc: Hold -> {hold_outcome:?}");

    let bad_id = hold + 1;
    let mut bad = ArmCommand {
        command_id: bad_id,
        episode_id: arm.episode_id(),
        issued_ns: monotonic_ns(),
        primitive: PrimitiveKind::NodeDeletion.code(),
        ..Default::default()
    };
    bad.actions[0] = ArmAction {
        active: 1,
        x_m: f64::NAN,
        grasp: 1,
        ..Default::default()
    };
    arm.send_raw(bad)?;
    let bad_outcome = arm.await_outcome(bad_id, Duration::from_secs(2))?;
    println!("planner_proc: Node Deletion with NaN -> {bad_outcome:?}");

    let ok = hold_outcome == Outcome::Done && matches!(bad_outcome, Outcome::Rejected(_));
    println!(
        "planner_proc: arm check {}",
        if ok { "passed" } else { "FAILED" }
    );
    Ok(ok)
}
