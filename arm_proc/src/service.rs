//! The arm process loop of this build: commands in, `ArmState` out at a steady rate.

use std::time::Duration;

use shared::clock::monotonic_ns;
use shared::config::StackConfig;
use shared::fixed::FixedStr;
use shared::ipc::{Exit, Flow, IpcError, IpcNode, StreamSettings, Wake};
use shared::messages::{ArmCommand, ArmState, ArmStatus, PrimitiveKind};
use shared::services;

use crate::intake::{CommandIntake, Decision};

/// Serves commands until SIGINT/SIGTERM, publishing `ArmState` every `state_period`.
pub fn run_arm(config: &StackConfig, state_period: Duration) -> Result<Exit, IpcError> {
    let node = IpcNode::new("arm_proc", StreamSettings::from_config(&config.ipc))?;
    let commands = node.subscriber::<ArmCommand>(services::ARM_COMMANDS)?;
    let mut states = node.publisher::<ArmState>(services::ARM_STATE)?;
    let mut intake = CommandIntake::new(config.workspace.table);
    let mut state = ArmState::default();
    let mut ipc_error = None;

    let watches = [commands.watch(None)];
    let exit = node.run_reactor(&watches, Some(state_period), |wake| {
        if let Wake::Ready { .. } = wake {
            loop {
                let command = match commands.receive() {
                    Ok(Some(sample)) => *sample,
                    Ok(None) => break,
                    Err(e) => {
                        ipc_error = Some(e);
                        return Flow::Stop;
                    }
                };
                apply(&mut state, &command, intake.review(&command));
            }
        }
        state.seq += 1;
        state.time_ns = monotonic_ns();
        if let Err(e) = states.publish_copy(state) {
            ipc_error = Some(e);
            return Flow::Stop;
        }
        Flow::Continue
    })?;
    match ipc_error {
        Some(e) => Err(e),
        None => Ok(exit),
    }
}

/// What the arm reports for one reviewed command. Without a motion backend only Hold can be
/// carried out; a motion primitive is a fault, so the planner never believes a move happened.
fn apply(state: &mut ArmState, command: &ArmCommand, decision: Decision) {
    match decision {
        Decision::Duplicate => {}
        Decision::Reject(reason) => {
            state.rejected_command_id = command.command_id;
            state.rejection_reason = FixedStr::truncated(&reason.to_string());
            eprintln!("arm_proc: refused: {reason}");
        }
        Decision::Accept(kind) => {
            state.command_id = command.command_id;
            state.primitive = kind.code();
            if kind == PrimitiveKind::Hold {
                state.status = ArmStatus::Done.code();
                state.fault_reason = FixedStr::default();
            } else {
                state.status = ArmStatus::Fault.code();
                state.fault_reason = FixedStr::truncated(&format!(
                    "{kind:?}: this arm_proc has no motion backend (step 2); holding"
                ));
            }
        }
    }
}
