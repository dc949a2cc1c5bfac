//! The planner's side of the arm: numbered commands out, their outcome read from `ArmState`.

use std::time::{Duration, Instant};

use bus::ipc::{IpcError, IpcNode, Publisher, Subscriber};
use bus::messages::{
    ArmAction, ArmCommand, ArmState, ArmStatus, FaultKind, PrimitiveKind, RejectionKind,
};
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
    /// The arm refused the command without moving: of which kind (None: a code this planner
    /// does not know) and the reason it gave.
    Rejected {
        kind: Option<RejectionKind>,
        reason: String,
    },
    /// No outcome within the timeout: no arm, or it is stuck.
    Timeout,
    /// A new arm_proc (started `after_ms` after the command was issued) answers, and it never
    /// heard of the command: what the old one did of it is unknown, and the arm holds wherever
    /// that one left it.
    ArmRestarted {
        after_ms: f64,
    },
}

/// Where arm_proc stands as the planner starts (`ArmLink::wait_for_arm_ready`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmWait {
    /// Both arms measured and commanded: primitives may go. `dry_run`: arm_proc answers
    /// each without motion (`ArmState::dry_run`).
    Ready { dry_run: bool },
    /// arm_proc is up and hears both PSMs, but holds a latched fault that keeps it from
    /// commanding (`kind`: a `FaultKind` code): measurements it refused, or a gap in them.
    /// Waiting would never end; the episode goes on, and the arm refuses its first command as
    /// faulted, which the planner recovers from (ResetFault, Home) as from any fault.
    Faulted { dry_run: bool, kind: u32 },
    /// arm_proc is up (its state arrives) but commands nothing yet; `silent[i]`: it has heard
    /// nothing from PSM i+1 since it started (the robot is not streaming to it).
    Up { silent: [bool; 2] },
    /// No state from arm_proc at all.
    Unheard,
}

impl ArmWait {
    /// What one published state says.
    pub fn of(state: &ArmState) -> Self {
        let dry_run = state.dry_run == 1;
        if state.arms.iter().all(|a| a.valid == 1) {
            ArmWait::Ready { dry_run }
        } else if state.status == ArmStatus::Fault.code()
            && state.arms.iter().all(|a| a.measured_ns != 0)
        {
            ArmWait::Faulted {
                dry_run,
                kind: state.fault_kind,
            }
        } else {
            ArmWait::Up {
                silent: state.arms.map(|a| a.measured_ns == 0),
            }
        }
    }

    /// One line for the planner's log; None when ready.
    pub fn describe(&self) -> Option<String> {
        match self {
            ArmWait::Ready { .. } => None,
            ArmWait::Faulted { kind, .. } => Some(format!(
                "arm_proc hears both PSMs and holds a fault ({}): the episode goes on, its \
                 recovery (ResetFault, Home) first",
                FaultKind::try_from(*kind).map_or_else(|_| format!("code {kind}"), |k| format!("{k:?}"))
            )),
            ArmWait::Unheard => Some("no arm_proc heard from (is it running on this namespace?)".into()),
            ArmWait::Up { silent } if silent.contains(&true) => {
                let names: Vec<&str> = ["PSM1", "PSM2"]
                    .into_iter()
                    .zip(silent)
                    .filter_map(|(n, s)| s.then_some(n))
                    .collect();
                Some(format!(
                    "arm_proc is up and hears nothing from {} (its log names the address it listens on): waiting for the robot",
                    names.join(" or ")
                ))
            }
            ArmWait::Up { .. } => Some(
                "arm_proc is up and hears both PSMs but commands nothing yet (a fault, or measurements it refuses): waiting".into(),
            ),
        }
    }
}

pub struct ArmLink {
    commands: Publisher<ArmCommand>,
    states: Subscriber<ArmState>,
    /// The newest state `await_outcome` read.
    last_state: Option<ArmState>,
    episode_id: u64,
    next_id: u64,
    /// The last command sent: (id, issued_ns), what tells a restarted arm_proc.
    last_sent: Option<(u64, u64)>,
}

impl ArmLink {
    pub fn open(node: &IpcNode, episode_id: u64) -> Result<Self, IpcError> {
        Ok(Self {
            commands: node.publisher(services::ARM_COMMANDS)?,
            states: node.subscriber(services::ARM_STATE)?,
            last_state: None,
            episode_id,
            next_id: 1,
            last_sent: None,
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
        self.send_raw(ArmCommand {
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
        self.last_sent = Some((command.command_id, command.issued_ns));
        self.commands.publish_copy(command)
    }

    /// Waits until arm_proc reports both arms measured and commanded (ready for primitives):
    /// false after `timeout`.
    pub fn wait_for_arm(&self, timeout: Duration) -> Result<bool, IpcError> {
        Ok(matches!(
            self.wait_for_arm_ready(timeout)?,
            ArmWait::Ready { .. }
        ))
    }

    /// Waits until arm_proc reports both arms measured and commanded; after `timeout`, says
    /// whether arm_proc was heard at all, and if so which PSMs it hears nothing from.
    pub fn wait_for_arm_ready(&self, timeout: Duration) -> Result<ArmWait, IpcError> {
        let end = Instant::now() + timeout;
        let mut verdict = ArmWait::Unheard;
        loop {
            while let Some(s) = self.states.receive()? {
                verdict = ArmWait::of(&s);
                if matches!(verdict, ArmWait::Ready { .. } | ArmWait::Faulted { .. }) {
                    return Ok(verdict);
                }
            }
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(verdict);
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

    /// Reads arm states until one settles command `id`, sent through this link, or an
    /// arm_proc started after it answers without knowing it, or `timeout` passes.
    pub fn await_outcome(&mut self, id: u64, timeout: Duration) -> Result<Outcome, IpcError> {
        // A command this link did not send: no restart can be told from its issue time.
        let issued_ns = match self.last_sent {
            Some((sent, issued_ns)) if sent == id => issued_ns,
            _ => u64::MAX,
        };
        self.await_issued(id, issued_ns, timeout)
    }

    /// Reads arm states until one settles command `id` (issued at `issued_ns`, by this planner
    /// or the one before it), or an arm_proc started after it answers without knowing it, or
    /// `timeout` passes. A silent arm is said once, after [`SILENT_ARM`].
    pub fn await_issued(
        &mut self,
        id: u64,
        issued_ns: u64,
        timeout: Duration,
    ) -> Result<Outcome, IpcError> {
        let start = Instant::now();
        let end = start + timeout;
        let (mut last_heard, mut said_silent) = (start, false);
        loop {
            while let Some(state) = self.states.receive()? {
                self.last_state = Some(*state);
                last_heard = Instant::now();
                if let Some(outcome) = outcome_of(&state, id) {
                    return Ok(outcome);
                }
                if let Some(restarted) = restarted_since(&state, id, issued_ns) {
                    tracing::warn!(
                        "arm_proc restarted {:.1} s after command {id} was issued; it never heard of it",
                        restarted / 1e3
                    );
                    return Ok(Outcome::ArmRestarted {
                        after_ms: restarted,
                    });
                }
            }
            let now = Instant::now();
            if !said_silent && now.duration_since(last_heard) >= SILENT_ARM {
                said_silent = true;
                tracing::warn!(
                    "no arm state for {:.1} s while command {id} runs: is arm_proc running?",
                    now.duration_since(last_heard).as_secs_f64()
                );
            }
            let left = end.saturating_duration_since(now);
            if left.is_zero() {
                return Ok(Outcome::Timeout);
            }
            self.states
                .wait_events(left.min(Duration::from_millis(50)))?;
        }
    }
}

/// How long the arm may be silent during a command before the planner says so.
pub const SILENT_ARM: Duration = Duration::from_secs(1);

/// Whether `state` comes from an arm_proc started after command `id` was issued (at
/// `issued_ns`) that is not working on it: how long after, ms.
pub fn restarted_since(state: &ArmState, id: u64, issued_ns: u64) -> Option<f64> {
    (state.boot_ns > issued_ns && state.command_id != id)
        .then(|| (state.boot_ns - issued_ns) as f64 / 1e6)
}

/// What one arm state says about command `id`, if anything.
pub fn outcome_of(state: &ArmState, id: u64) -> Option<Outcome> {
    if state.rejected_command_id == id {
        return Some(Outcome::Rejected {
            kind: RejectionKind::try_from(state.rejection_kind).ok(),
            reason: state.rejection_reason.as_str().to_string(),
        });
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
    fn an_arm_proc_that_hears_no_robot_is_told_apart_from_none() {
        let mut state = ArmState::default();
        state.arms[1].measured_ns = 7;
        let deaf = ArmWait::of(&state);
        assert_eq!(
            deaf,
            ArmWait::Up {
                silent: [true, false]
            }
        );
        let line = deaf.describe().unwrap();
        assert!(
            line.starts_with("arm_proc is up and hears nothing from PSM1 ("),
            "{line}"
        );
        assert!(!line.contains("PSM2"), "{line}");
        state.arms[0].measured_ns = 9;
        let refusing = ArmWait::of(&state).describe().unwrap();
        assert!(
            refusing.contains("hears both PSMs but commands nothing"),
            "{refusing}"
        );
        // Refusals that latched a fault: no waiting them out, a reset clears them.
        state.status = ArmStatus::Fault.code();
        state.fault_kind = FaultKind::ImplausibleMeasurement.code();
        let faulted = ArmWait::of(&state);
        assert_eq!(
            faulted,
            ArmWait::Faulted {
                dry_run: false,
                kind: FaultKind::ImplausibleMeasurement.code()
            }
        );
        let line = faulted.describe().unwrap();
        assert!(line.contains("ImplausibleMeasurement"), "{line}");
        state.status = ArmStatus::Idle.code();
        for a in &mut state.arms {
            a.valid = 1;
        }
        assert_eq!(ArmWait::of(&state), ArmWait::Ready { dry_run: false });
        state.dry_run = 1;
        assert_eq!(ArmWait::of(&state), ArmWait::Ready { dry_run: true });
        assert_eq!(ArmWait::Ready { dry_run: true }.describe(), None);
        assert!(
            ArmWait::Unheard
                .describe()
                .unwrap()
                .starts_with("no arm_proc heard from")
        );
    }

    #[test]
    fn an_arm_proc_started_after_the_command_that_never_heard_of_it_is_a_restart() {
        let state = ArmState {
            boot_ns: 5_000_000_000,
            command_id: 0,
            status: ArmStatus::Idle.code(),
            ..Default::default()
        };
        assert_eq!(restarted_since(&state, 3, 4_500_000_000), Some(500.0));
        // The arm_proc that took the command, or a new one working on it: no restart.
        assert_eq!(restarted_since(&state, 3, 6_000_000_000), None);
        let busy = ArmState {
            command_id: 3,
            status: ArmStatus::Busy.code(),
            ..state
        };
        assert_eq!(restarted_since(&busy, 3, 4_500_000_000), None);
    }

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
        s.rejection_kind = RejectionKind::Invalid.code();
        assert_eq!(
            outcome_of(&s, 4),
            Some(Outcome::Rejected {
                kind: Some(RejectionKind::Invalid),
                reason: "NaN".into()
            })
        );
        s.rejection_kind = 99;
        assert!(matches!(
            outcome_of(&s, 4),
            Some(Outcome::Rejected { kind: None, .. })
        ));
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
