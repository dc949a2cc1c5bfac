//! The episode as the report tells it, rebuilt from the journal's records: the start, each
//! step (its `Sent` record matched with its `Outcome`), the end, and notes on whatever is out of
//! place. Nothing here reads frames or draws; the figures fill in what became of each frame.

use journal::{ArmRecord, CommandRecord, OutcomeKind, PerceptionRecord, Record};

pub(crate) struct StartInfo {
    pub(crate) episode_id: u64,
    pub(crate) policy: String,
    pub(crate) scenario: String,
    pub(crate) started_unix_s: f64,
}

pub(crate) struct EndInfo {
    pub(crate) reason: String,
    pub(crate) actions: u32,
    pub(crate) node_deletions: u32,
    pub(crate) recoveries: u32,
    pub(crate) ground_truth: Option<String>,
    pub(crate) frame_png: Option<String>,
    pub(crate) frame: Frame,
}

pub(crate) struct Step {
    pub(crate) step: u32,
    pub(crate) reason: String,
    pub(crate) perception: PerceptionRecord,
    pub(crate) command: CommandRecord,
    pub(crate) frame_png: Option<String>,
    /// (outcome, its kind, arm seconds) once its `Outcome` record is read.
    pub(crate) outcome: Option<(String, Option<OutcomeKind>, f64)>,
    /// Frame capture to the command leaving the planner, ms, from its `Outcome` record.
    pub(crate) decision_ms: Option<f64>,
    pub(crate) frame: Frame,
    /// The figure's path relative to the run folder, once written.
    pub(crate) figure: Option<String>,
}

/// A recovery command after a fault (ResetFault, Home), from its `RecoverySent` record and,
/// once answered, its `RecoveryOutcome`.
pub(crate) struct RecoveryCommand {
    pub(crate) command_id: u64,
    pub(crate) primitive: String,
    pub(crate) attempt: u32,
    pub(crate) outcome: Option<String>,
}

/// What became of a frame the journal names.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Frame {
    Loaded,
    NotSaved,
    Missing(String),
    Unreadable(String),
}

impl Frame {
    pub(crate) fn note(&self) -> Option<String> {
        match self {
            Frame::Loaded => None,
            Frame::NotSaved => Some("no frame saved (frame_png absent from the journal)".into()),
            Frame::Missing(p) => Some(format!("frame {p} is missing (no such file)")),
            Frame::Unreadable(p) => Some(format!("frame {p} could not be decoded as an image")),
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
pub(crate) enum Status {
    Done,
    Failed,
    Pending,
    Final,
}

impl Step {
    pub(crate) fn outcome_text(&self) -> &str {
        match &self.outcome {
            Some((o, ..)) => o,
            None => "no outcome recorded",
        }
    }

    pub(crate) fn status(&self) -> Status {
        match &self.outcome {
            Some((_, Some(OutcomeKind::Done), _)) => Status::Done,
            Some(_) => Status::Failed,
            None => Status::Pending,
        }
    }

    pub(crate) fn caption(&self) -> String {
        format!(
            "step {}: {} - {} - {}",
            self.step,
            self.command.primitive,
            self.reason,
            self.outcome_text()
        )
    }

    pub(crate) fn uses_contour(&self) -> bool {
        let p = &self.command.primitive;
        self.perception.contour.found && journal::is_recovery_primitive(p)
    }
}

pub(crate) struct Episode {
    pub(crate) start: Option<StartInfo>,
    pub(crate) steps: Vec<Step>,
    /// Commands sent to clear faults, in the order sent.
    pub(crate) recovery: Vec<RecoveryCommand>,
    pub(crate) end: Option<EndInfo>,
    /// Anything a reader should know that is not in the tables: missing frames, records out of
    /// place.
    pub(crate) notes: Vec<String>,
    pub(crate) contact_sheet: bool,
    /// The simulated world's verdict on the final cable, from the run folder's ground-truth
    /// file: the planner cannot see it, so the journal's end record never holds it.
    pub(crate) simulator_ground_truth: Option<String>,
    /// Each start of the simulated world during the episode (its run-folder file); none on a
    /// robot.
    pub(crate) world_starts: Vec<String>,
}

impl Episode {
    pub(crate) fn from_records(records: Vec<Record>) -> Self {
        let mut episode = Episode {
            start: None,
            steps: Vec::new(),
            recovery: Vec::new(),
            end: None,
            notes: Vec::new(),
            contact_sheet: false,
            simulator_ground_truth: None,
            world_starts: Vec::new(),
        };
        let mut starts = 0;
        for record in records {
            match record {
                Record::Start {
                    episode_id,
                    policy,
                    scenario,
                    started_unix_s,
                } => {
                    starts += 1;
                    if episode.start.is_none() {
                        episode.start = Some(StartInfo {
                            episode_id,
                            policy,
                            scenario,
                            started_unix_s,
                        });
                    }
                }
                Record::Sent {
                    step,
                    reason,
                    perception,
                    command,
                    frame_png,
                    after: _,
                } => episode.steps.push(Step {
                    step,
                    reason,
                    perception,
                    command,
                    frame_png,
                    outcome: None,
                    decision_ms: None,
                    frame: Frame::NotSaved,
                    figure: None,
                }),
                Record::Outcome {
                    step,
                    command_id,
                    outcome,
                    outcome_kind,
                    arm_s,
                    decision_ms,
                    ..
                } => {
                    let sent = episode.steps.iter_mut().rev().find(|s| {
                        s.step == step && s.command.command_id == command_id && s.outcome.is_none()
                    });
                    match sent {
                        Some(s) => {
                            s.outcome = Some((outcome, outcome_kind, arm_s));
                            s.decision_ms = decision_ms.filter(|v| v.is_finite());
                        }
                        None => episode.notes.push(format!(
                            "an outcome for step {step} (command {command_id}, \"{outcome}\") \
                             has no sent record before it; ignored"
                        )),
                    }
                }
                Record::RecoverySent {
                    command_id,
                    primitive,
                    attempt,
                    ..
                } => episode.recovery.push(RecoveryCommand {
                    command_id,
                    primitive,
                    attempt,
                    outcome: None,
                }),
                Record::RecoveryOutcome {
                    command_id,
                    outcome,
                    ..
                } => {
                    let sent = episode
                        .recovery
                        .iter_mut()
                        .rev()
                        .find(|r| r.command_id == command_id && r.outcome.is_none());
                    match sent {
                        Some(r) => r.outcome = Some(outcome),
                        None => episode.notes.push(format!(
                            "a recovery outcome for command {command_id} (\"{outcome}\") has no \
                             sent record before it; ignored"
                        )),
                    }
                }
                Record::End {
                    reason,
                    end_kind: _,
                    actions,
                    node_deletions,
                    recoveries,
                    ground_truth,
                    frame_png,
                } => {
                    if episode.end.is_some() {
                        episode.notes.push(
                            "the journal holds more than one end record; the last is used".into(),
                        );
                    }
                    episode.end = Some(EndInfo {
                        reason,
                        actions,
                        node_deletions,
                        recoveries,
                        ground_truth,
                        frame_png,
                        frame: Frame::NotSaved,
                    });
                }
            }
        }
        if starts == 0 {
            episode
                .notes
                .push("the journal has no start record (policy and scenario unknown)".into());
        } else if starts > 1 {
            episode.notes.push(format!(
                "the journal holds {starts} start records (the planner restarted?); the first is used"
            ));
        }
        for s in &episode.steps {
            if s.outcome.is_none() {
                episode.notes.push(format!(
                    "step {}: no outcome recorded (the planner stopped while its command ran?)",
                    s.step
                ));
            }
        }
        if episode.end.is_none() {
            episode
                .notes
                .push("the journal has no end record: the episode did not finish".into());
        }
        episode
    }
}

/// Length of an arm's move in the image, pixels.
pub(crate) fn move_len(a: &ArmRecord) -> f32 {
    a.move_px[0].hypot(a.move_px[1])
}

/// An arm that neither moves nor rotates (by more than half a pixel or degree) holds the cable.
pub(crate) fn is_holding(a: &ArmRecord) -> bool {
    move_len(a) <= 0.5 && a.rotate_deg.abs() <= 0.5
}
