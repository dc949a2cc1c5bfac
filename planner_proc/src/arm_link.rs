//! The planner's side of the arm: numbered commands out, their outcome read from `ArmState`.

use std::time::{Duration, Instant};

use bus::ipc::{IpcError, IpcNode, Publisher, Subscriber};
use bus::messages::{ArmAction, ArmCommand, ArmState, ArmStatus, FaultKind, PrimitiveKind};
use bus::services;
use platform::clock::monotonic_ns;

#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Done,
    /// The arm faulted (and holds): which rule latched it (None: the state did not say, in a
    /// code this planner does not know) and the reason it gave.
    Fault {
        kind: Option<FaultKind>,
        reason: String,
    },
    /// The arm refused the command without moving; the reason it gave.
    Rejected(String),
    /// No outcome within the timeout: no arm, or it is stuck.
    Timeout,
}

pub struct ArmLink {
    commands: Publisher<ArmCommand>,
    states: Subscriber<ArmState>,
    /// The newest state `await_outcome` read.
    last_state: Option<ArmState>,
    episode_id: u64,
    next_id: u64,
}

impl ArmLink {
    pub fn open(node: &IpcNode, episode_id: u64) -> Result<Self, IpcError> {
        Ok(Self {
            commands: node.publisher(services::ARM_COMMANDS)?,
            states: node.subscriber(services::ARM_STATE)?,
            last_state: None,
            episode_id,
            next_id: 1,
        })
    }

    /// Sends a primitive; returns its command id.
    pub fn send(
        &mut self,
        primitive: PrimitiveKind,
        actions: [ArmAction; 2],
        based_on_frame_seq: u64,
    ) -> Result<u64, IpcError> {
        let id = self.next_id;
        self.next_id += 1;
        self.commands.publish_copy(ArmCommand {
            command_id: id,
            episode_id: self.episode_id,
            issued_ns: monotonic_ns(),
            primitive: primitive.code(),
            based_on_frame_seq,
            actions,
        })?;
        Ok(id)
    }

    /// Command ids from here on start at `id` or above (a resumed episode continues its ids).
    pub fn set_next_id(&mut self, id: u64) {
        self.next_id = self.next_id.max(id);
    }

    /// Sends a raw command as given (ids and all): for checks of the arm's refusals.
    pub fn send_raw(&mut self, command: ArmCommand) -> Result<(), IpcError> {
        self.next_id = self.next_id.max(command.command_id + 1);
        self.commands.publish_copy(command)
    }

    /// Waits until arm_proc reports both arms measured and commanded (ready for primitives):
    /// false after `timeout`.
    pub fn wait_for_arm(&self, timeout: Duration) -> Result<bool, IpcError> {
        let end = Instant::now() + timeout;
        loop {
            while let Some(s) = self.states.receive()? {
                if s.arms.iter().all(|a| a.valid == 1) {
                    return Ok(true);
                }
            }
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(false);
            }
            self.states
                .wait_events(left.min(Duration::from_millis(50)))?;
        }
    }

    /// The arm state that settled the last `await_outcome`.
    pub fn last_state(&self) -> Option<&ArmState> {
        self.last_state.as_ref()
    }

    /// The newest arm state received since the last call, if any.
    pub fn latest_state(&self) -> Result<Option<ArmState>, IpcError> {
        Ok(self.states.receive_latest()?.map(|s| *s))
    }

    pub fn episode_id(&self) -> u64 {
        self.episode_id
    }

    /// Reads arm states until one settles command `id`, or `timeout` passes.
    pub fn await_outcome(&mut self, id: u64, timeout: Duration) -> Result<Outcome, IpcError> {
        let end = Instant::now() + timeout;
        loop {
            while let Some(state) = self.states.receive()? {
                self.last_state = Some(*state);
                if let Some(outcome) = outcome_of(&state, id) {
                    return Ok(outcome);
                }
            }
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(Outcome::Timeout);
            }
            self.states
                .wait_events(left.min(Duration::from_millis(50)))?;
        }
    }
}

/// What one arm state says about command `id`, if anything.
pub fn outcome_of(state: &ArmState, id: u64) -> Option<Outcome> {
    if state.rejected_command_id == id {
        return Some(Outcome::Rejected(
            state.rejection_reason.as_str().to_string(),
        ));
    }
    if state.command_id != id {
        return None;
    }
    match ArmStatus::try_from(state.status) {
        Ok(ArmStatus::Done) => Some(Outcome::Done),
        Ok(ArmStatus::Fault) => Some(Outcome::Fault {
            kind: FaultKind::try_from(state.fault_kind).ok(),
            reason: state.fault_reason.as_str().to_string(),
        }),
        Ok(ArmStatus::Idle | ArmStatus::Busy) => None,
        Err(e) => Some(Outcome::Fault {
            kind: None,
            reason: format!("arm state unreadable: {e}"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::fixed::FixedStr;

    #[test]
    fn outcomes_are_read_for_the_right_command_only() {
        let mut s = ArmState {
            command_id: 3,
            status: ArmStatus::Busy.code(),
            ..Default::default()
        };
        assert_eq!(outcome_of(&s, 3), None);
        s.status = ArmStatus::Done.code();
        assert_eq!(outcome_of(&s, 3), Some(Outcome::Done));
        assert_eq!(outcome_of(&s, 4), None);
        s.rejected_command_id = 4;
        s.rejection_reason = FixedStr::truncated("NaN");
        assert_eq!(outcome_of(&s, 4), Some(Outcome::Rejected("NaN".into())));
        s.status = ArmStatus::Fault.code();
        s.fault_kind = FaultKind::MeasurementGap.code();
        s.fault_reason = FixedStr::truncated("no measurement for 30 ms");
        assert_eq!(
            outcome_of(&s, 3),
            Some(Outcome::Fault {
                kind: Some(FaultKind::MeasurementGap),
                reason: "no measurement for 30 ms".into()
            })
        );
        s.fault_kind = 99;
        assert!(matches!(
            outcome_of(&s, 3),
            Some(Outcome::Fault { kind: None, .. })
        ));
        s.status = 99;
        assert!(matches!(
            outcome_of(&s, 3),
            Some(Outcome::Fault { kind: None, .. })
        ));
    }
}
