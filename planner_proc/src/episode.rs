//! One episode of Algorithm 1 between a perceiver (what the cable looks like now) and an
//! executor (the arm), with the journal: the planner process drives it over iceoryx2, the
//! lock-step evaluation in-process with the simulator. Both see the same decisions.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use bus::fixed::FixedVec;
use bus::messages::{
    ArmCommand, ArmSide, DensityDescriptor, FrameSelector, FrameSelectorKind, ImageRef,
    ImageRefKind, KeypointKind, MAX_KEYFRAMES, PerceptionRequest, PerceptionResponse,
    PerceptionStatus, PrimitiveKind, Stage,
};

use crate::algorithm::{
    Algorithm, Cursor, Decision, EndReason, PixelAction, PolicyFlags, Workspace,
};
use crate::commander::{CommandError, Commander};
use journal::{
    ArmRecord, CommandRecord, ContourRecord, DensityRecord, EndKind, Journal, JournalError,
    OutcomeKind, PerceptionRecord, Record, RefinementRecord, StateRecord, TimingsRecord,
};

/// The arm's answer to one command.
#[derive(Debug, Clone, PartialEq)]
pub enum ArmResult {
    Done,
    Fault(String),
    /// The arm_proc that took the command restarted and never heard of it: whatever the
    /// motion came to is lost. Recovered from as a fault, but not a fault that came back: the
    /// launcher's start limit (5 in 60 s) is what bounds restarts.
    Lost(String),
    /// Refused without motion.
    Rejected(Refusal),
    Timeout,
}

/// Who refused a command, and why.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// The planner never sent it: the calibration or the table workspace rules a target out.
    Planner(CommandError),
    /// The arm's validation: a grasp or release point outside the table workspace (its words).
    OutsideWorkspace(String),
    /// The arm refused it untried because it held a latched fault (its words): a recovery is
    /// due, and the primitive was no action.
    ArmFaulted(String),
    /// The arm, for another reason (its words).
    Arm(String),
}

impl ArmResult {
    /// The outcome as the journal and the console write it.
    pub fn describe(&self) -> String {
        match self {
            ArmResult::Done => "done".into(),
            ArmResult::Fault(r) | ArmResult::Lost(r) => format!("fault: {r}"),
            ArmResult::Rejected(Refusal::Planner(e)) => {
                format!("rejected: refused by the planner: {e}")
            }
            ArmResult::Rejected(
                Refusal::OutsideWorkspace(r) | Refusal::ArmFaulted(r) | Refusal::Arm(r),
            ) => {
                format!("rejected: {r}")
            }
            ArmResult::Timeout => "timeout".into(),
        }
    }

    /// The outcome's kind, as the journal keeps it beside the text.
    pub fn kind(&self) -> OutcomeKind {
        match self {
            ArmResult::Done => OutcomeKind::Done,
            ArmResult::Fault(_) => OutcomeKind::Fault,
            ArmResult::Lost(_) => OutcomeKind::Lost,
            ArmResult::Rejected(Refusal::ArmFaulted(_)) => OutcomeKind::RejectedArmFaulted,
            ArmResult::Rejected(_) => OutcomeKind::Rejected,
            ArmResult::Timeout => OutcomeKind::Timeout,
        }
    }

    /// Refused for a grasp or release point off the table workspace, by the planner or by the
    /// arm: the cable is out of reach (the evaluation's failure mode E).
    pub fn refused_outside_workspace(&self) -> bool {
        matches!(
            self,
            ArmResult::Rejected(
                Refusal::Planner(CommandError::GraspOutside { .. }) | Refusal::OutsideWorkspace(_)
            )
        )
    }
}

/// What the cable looks like now.
pub trait Perceiver {
    /// Answers `request` (its frame selector names frames after the last motion).
    fn perceive(&mut self, request: &PerceptionRequest) -> Result<PerceptionResponse, String>;
    /// Writes the frame with sequence number `seq` as a PNG at `path`; false when it cannot.
    fn save_frame(&mut self, _seq: u64, _path: &Path) -> bool {
        false
    }
}

/// The arm.
pub trait Executor {
    /// Runs `command` to its outcome.
    fn execute(&mut self, command: &ArmCommand) -> Result<ArmResult, String>;
    /// Waits for the outcome of a command that was sent (issued at `issued_ns`) before a
    /// restart; never sends it.
    fn await_sent(&mut self, command_id: u64, issued_ns: u64) -> Result<ArmResult, String>;
    /// What clears a fault and brings the arms home, in order: the driver sends (and journals)
    /// each. A robot's arm resets its latched fault first; the lock-step arm needs only Home.
    /// The last is Home: a recovery is over once its Home is done (what a resumed planner
    /// reads from the journal).
    fn recovery_primitives(&self) -> &'static [PrimitiveKind] {
        &[PrimitiveKind::ResetFault, PrimitiveKind::Home]
    }
    /// Between two recovery attempts: time for a fault that clears by itself (a measurement
    /// gap: the robot restarting) to clear.
    fn pause_before_retry(&mut self) {}
    /// The clock frames are stamped with (CLOCK_MONOTONIC, or the simulation's).
    fn now_ns(&self) -> u64;
}

#[derive(Debug, Clone)]
pub struct EpisodeSettings {
    pub episode_id: u64,
    pub policy: stack_config::Policy,
    pub workspace: Workspace,
    /// Where the journal and frames go; None: neither (the evaluation's many trials).
    pub run_dir: Option<PathBuf>,
    /// "tier 1 seed 3" in simulation.
    pub scenario: String,
    /// Print a line per action.
    pub verbose: bool,
    /// How long a query may wait for its frame.
    pub frame_wait: Duration,
    /// Perception failures in a row before the episode gives up.
    pub max_perception_failures: u32,
    /// Answers in a row with no cable in view before the episode ends.
    pub no_cable_frames: u32,
}

/// One executed (or refused) action.
#[derive(Debug, Clone, PartialEq)]
pub struct StepSummary {
    pub primitive: PrimitiveKind,
    pub reason: String,
    pub result: ArmResult,
    /// Per [`Stage`] code, ms.
    pub stage_ms: [f64; 4],
    pub perception_total_ms: f64,
    /// Frame capture to the command leaving the planner, ms; None when it was not sent.
    pub decision_ms: Option<f64>,
    pub arm_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum EpisodeEnd {
    Algorithm(EndReason),
    /// The arm failed in a way the planner cannot act on: no outcome in time (journaled as
    /// [`EndKind::NoArmOutcome`]).
    ArmFailed(String),
    /// The arm faulted again and again after resets, or could not be recovered: it holds,
    /// faulted, for a person to look at the robot.
    NeedsOperator(String),
    PerceptionFailed(String),
    /// Perception saw no cable to act on in `no_cable_frames` frames in a row (the last one's
    /// words); no motion was commanded from any of them.
    NoCableInView(String),
    /// The journal says the episode ended before this run: nothing was driven.
    AlreadyEnded,
}

impl EpisodeEnd {
    /// The journal's kind of this end; None for an episode that had ended before this run
    /// (no End record is written for it).
    pub fn kind(&self) -> Option<EndKind> {
        Some(match self {
            EpisodeEnd::Algorithm(EndReason::Untangled) => EndKind::Untangled,
            EpisodeEnd::Algorithm(EndReason::NoProgress) => EndKind::NoProgress,
            EpisodeEnd::Algorithm(EndReason::ActionCap) => EndKind::ActionCap,
            EpisodeEnd::Algorithm(EndReason::OutOfReach) => EndKind::OutOfReach,
            EpisodeEnd::ArmFailed(_) => EndKind::NoArmOutcome,
            EpisodeEnd::NeedsOperator(_) => EndKind::NeedsOperator,
            EpisodeEnd::PerceptionFailed(_) => EndKind::PerceptionFailed,
            EpisodeEnd::NoCableInView(_) => EndKind::NoCableInView,
            EpisodeEnd::AlreadyEnded => return None,
        })
    }

    pub fn describe(&self) -> String {
        match self {
            EpisodeEnd::Algorithm(r) => r.describe().into(),
            EpisodeEnd::ArmFailed(r) => format!("arm failed: {r}"),
            EpisodeEnd::NeedsOperator(r) => format!("robot needs an operator: {r}"),
            EpisodeEnd::PerceptionFailed(r) => format!("perception failed: {r}"),
            EpisodeEnd::NoCableInView(r) => format!("nothing to act on: {r}"),
            EpisodeEnd::AlreadyEnded => {
                "journal: the journal says this episode already ended".into()
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    pub end: EpisodeEnd,
    pub steps: Vec<StepSummary>,
    pub actions: u32,
    pub node_deletions: u32,
    pub recoveries: u32,
    /// Arm faults and refusals seen (the action counted, the cable looked at again).
    pub failed_actions: u32,
    /// Jaw pixels at home (for callers that classify wedges).
    pub last_answer: Option<PerceptionResponse>,
}

/// A command the journal says was sent and not answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unanswered {
    pub step: u32,
    pub command_id: u64,
    pub issued_ns: u64,
    pub primitive: PrimitiveKind,
}

/// A recovery command the journal says was sent and not answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnansweredRecovery {
    pub command_id: u64,
    pub issued_ns: u64,
    pub primitive: PrimitiveKind,
    pub attempt: u32,
}

/// A recovery the journal says was due and not finished: the last primitive failed (or the
/// faulted arm refused it), and no recovery's Home was done after it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PendingRecovery {
    /// Its command in flight when the last planner died, if any.
    pub unanswered: Option<UnansweredRecovery>,
}

/// Where an episode stands, from a journal.
#[derive(Debug, Clone)]
pub struct ResumePoint {
    pub algorithm: Algorithm,
    pub next_step: u32,
    pub next_command_id: u64,
    /// A command sent and not answered in the journal: (step, command id, primitive).
    pub unanswered: Option<Unanswered>,
    /// A recovery begun (or due) and not finished.
    pub recovery: Option<PendingRecovery>,
    /// The journal says the episode is over.
    pub finished: bool,
}

fn state_record(a: &Algorithm) -> StateRecord {
    StateRecord {
        t_prime: a.t_prime,
        keyframe_scores: a.keyframe_scores.clone(),
        cursor: a.cursor.name(),
        actions: a.actions,
        node_deletions: a.node_deletions,
        recoveries: a.recoveries,
    }
}

fn algorithm_from(flags: PolicyFlags, ws: Workspace, s: &StateRecord) -> Algorithm {
    Algorithm::resume(
        flags,
        ws,
        Cursor::parse(&s.cursor).unwrap_or(Cursor::Termination),
        s.t_prime,
        s.keyframe_scores.clone(),
        s.actions,
        s.node_deletions,
        s.recoveries,
    )
}

/// Rebuilds the episode's state from its journal records (empty: a new episode).
pub fn resume_point(records: &[Record], flags: PolicyFlags, ws: Workspace) -> ResumePoint {
    let mut point = ResumePoint {
        algorithm: Algorithm::new(flags, ws),
        next_step: 0,
        next_command_id: 1,
        unanswered: None,
        recovery: None,
        finished: false,
    };
    for r in records {
        match r {
            Record::Start { .. } => {}
            Record::Sent { step, command, .. } => {
                point.next_step = step + 1;
                point.next_command_id = point.next_command_id.max(command.command_id + 1);
                point.unanswered = Some(Unanswered {
                    step: *step,
                    command_id: command.command_id,
                    issued_ns: command.issued_ns,
                    primitive: primitive_named(&command.primitive).unwrap_or(PrimitiveKind::Hold),
                });
                // A primitive is planned only once the arm is recovered.
                point.recovery = None;
            }
            Record::Outcome {
                step,
                command_id,
                state,
                outcome_kind,
                ..
            } => {
                if point.unanswered.is_some_and(|u| u.step == *step) {
                    point.unanswered = None;
                }
                point.next_command_id = point.next_command_id.max(command_id + 1);
                if let Some(s) = state {
                    point.algorithm = algorithm_from(flags, ws, s);
                }
                if let Some(kind) = outcome_kind {
                    point.recovery = kind.needs_recovery().then(PendingRecovery::default);
                }
            }
            Record::RecoverySent {
                command_id,
                issued_ns,
                primitive,
                attempt,
            } => {
                point.next_command_id = point.next_command_id.max(command_id + 1);
                point.recovery = Some(PendingRecovery {
                    unanswered: Some(UnansweredRecovery {
                        command_id: *command_id,
                        issued_ns: *issued_ns,
                        primitive: primitive_named(primitive).unwrap_or(PrimitiveKind::Hold),
                        attempt: *attempt,
                    }),
                });
            }
            Record::RecoveryOutcome {
                command_id,
                outcome_kind,
                ..
            } => {
                if let Some(recovery) = point.recovery.as_mut()
                    && let Some(sent) = recovery.unanswered.filter(|u| u.command_id == *command_id)
                {
                    recovery.unanswered = None;
                    if sent.primitive == PrimitiveKind::Home
                        && *outcome_kind == Some(OutcomeKind::Done)
                    {
                        point.recovery = None;
                    }
                }
            }
            Record::End { .. } => point.finished = true,
        }
    }
    point
}

/// The primitive a journal names (its `PrimitiveKind` name).
fn primitive_named(name: &str) -> Option<PrimitiveKind> {
    PrimitiveKind::ALL
        .iter()
        .copied()
        .find(|k| format!("{k:?}") == name)
}

fn kind_name(code: u32) -> String {
    match KeypointKind::try_from(code) {
        Ok(KeypointKind::Left) => "left",
        Ok(KeypointKind::Right) => "right",
        Ok(KeypointKind::Pull) => "pull",
        Ok(KeypointKind::Hold) => "hold",
        Ok(KeypointKind::Centre) => "centre",
        Ok(KeypointKind::FarLeft) => "far_left",
        Ok(KeypointKind::FarRight) => "far_right",
        Err(_) => "unknown",
    }
    .into()
}

fn image_name(r: &ImageRef) -> String {
    match ImageRefKind::try_from(r.kind) {
        Ok(ImageRefKind::Current) => "current".into(),
        Ok(ImageRefKind::Reference) => "ref".into(),
        Ok(ImageRefKind::Keyframe) => format!("keyframe {}", r.keyframe),
        Err(_) => "unknown".into(),
    }
}

pub fn perception_record(a: &PerceptionResponse, round_trip_ms: f64) -> PerceptionRecord {
    let ms = |ns: u64| ns as f64 / 1e6;
    let t = &a.timings;
    let c = &a.contour;
    PerceptionRecord {
        request_id: a.request_id,
        frame_seq: a.frame_seq,
        frame_capture_ns: a.frame_capture_ns,
        keypoints: a
            .keypoints
            .iter()
            .map(|k| [k.point.x, k.point.y, k.confidence])
            .collect(),
        refinements: a
            .refinements
            .iter()
            .map(|r| RefinementRecord {
                kind: kind_name(r.kind),
                coarse: [r.coarse.x, r.coarse.y],
                offset: [r.offset.x, r.offset.y],
                angle_deg: r.angle_deg,
            })
            .collect(),
        contour: ContourRecord {
            found: c.found == 1,
            centre: [c.centre.x, c.centre.y],
            far_left: [c.far_left.x, c.far_left.y],
            far_right: [c.far_right.x, c.far_right.y],
            wedged_left: c.wedged_left == 1,
            wedged_right: c.wedged_right == 1,
            leaving_workspace: c.leaving_workspace == 1,
        },
        density: a
            .density
            .iter()
            .map(|d| DensityRecord {
                first: image_name(&d.comparison.first),
                second: image_name(&d.comparison.second),
                probability: d.probability_first_denser,
                first_denser: d.first_denser == 1,
            })
            .collect(),
        score: a.descriptor.values[0],
        timings_ms: TimingsRecord {
            hulk: ms(t.stage_ns[Stage::Hulk.code() as usize]),
            loki: ms(t.stage_ns[Stage::Loki.code() as usize]),
            density: ms(t.stage_ns[Stage::Density.code() as usize]),
            contour: ms(t.stage_ns[Stage::Contour.code() as usize]),
            total: ms(t.total_ns),
            round_trip: round_trip_ms,
        },
        over_budget: Stage::ALL
            .iter()
            .filter(|s| t.over_budget(**s))
            .map(|s| format!("{s:?}"))
            .collect(),
    }
}

fn command_record(command: &ArmCommand, arms: &[Option<PixelAction>; 2]) -> CommandRecord {
    let mut out = Vec::new();
    for side in ArmSide::ALL {
        let i = side.code() as usize;
        if let Some(p) = &arms[i] {
            let a = &command.actions[i];
            out.push(ArmRecord {
                side: if *side == ArmSide::Left {
                    "left"
                } else {
                    "right"
                }
                .into(),
                grasp_px: [p.grasp_px.x, p.grasp_px.y],
                angle_deg: p.angle_deg,
                move_px: p.move_px,
                rotate_deg: p.rotate_deg,
                grasp: p.grasp,
                table: [a.x_m, a.y_m, a.theta_rad, a.dx_m, a.dy_m, a.dtheta_rad],
            });
        }
    }
    CommandRecord {
        command_id: command.command_id,
        primitive: PrimitiveKind::try_from(command.primitive)
            .map(|k| format!("{k:?}"))
            .unwrap_or_default(),
        based_on_frame_seq: command.based_on_frame_seq,
        issued_ns: command.issued_ns,
        arms: out,
    }
}

/// A command the planner refused: nothing of it was sent, so no arms.
fn refused_command_record(
    command_id: u64,
    primitive: PrimitiveKind,
    based_on_frame_seq: u64,
) -> CommandRecord {
    CommandRecord {
        command_id,
        primitive: format!("{primitive:?}"),
        based_on_frame_seq,
        issued_ns: 0,
        arms: Vec::new(),
    }
}

/// The perception request for the algorithm's next decision.
fn request_for(
    algorithm: &Algorithm,
    request_id: u64,
    episode_id: u64,
    after_ns: u64,
    commander: &Commander,
    frame_wait: Duration,
) -> PerceptionRequest {
    let plan = algorithm.query();
    let mut known = FixedVec::<DensityDescriptor, MAX_KEYFRAMES>::new();
    // The newest keyframes first fit; Algorithm 1 looks back at most five.
    let scores = &algorithm.keyframe_scores;
    for (t, s) in scores
        .iter()
        .enumerate()
        .skip(scores.len().saturating_sub(MAX_KEYFRAMES))
    {
        let mut d = DensityDescriptor {
            keyframe: t as u32,
            valid: 1,
            ..Default::default()
        };
        d.values[0] = *s;
        let _ = known.push(d);
    }
    PerceptionRequest {
        request_id,
        episode_id,
        sent_ns: after_ns,
        frame: FrameSelector {
            kind: FrameSelectorKind::NewestAfterTime.code(),
            value: after_ns,
        },
        frame_wait_ms: frame_wait.as_millis() as u32,
        refine_mask: plan.refine_mask,
        comparisons: FixedVec::from_slice(&plan.comparisons).unwrap_or_default(),
        store_keyframe: plan.store_keyframe.is_some() as u32,
        store_as_keyframe: plan.store_keyframe.unwrap_or(0),
        known_keyframes: known,
        gripper_left_px: commander.gripper_px[0],
        gripper_right_px: commander.gripper_px[1],
    }
}

fn console_line(step: u32, decision: &Decision, answer: &PerceptionResponse) -> String {
    let t = &answer.timings;
    let ms = |s: Stage| t.stage_ns[s.code() as usize] as f64 / 1e6;
    let lat = format!(
        "hulk {:.1} ms, loki {:.1} ms, density {:.1} ms, contour {:.2} ms",
        ms(Stage::Hulk),
        ms(Stage::Loki),
        ms(Stage::Density),
        ms(Stage::Contour)
    );
    let k = &answer.keypoints;
    let pts = format!(
        "keypoints L ({:.0},{:.0}) R ({:.0},{:.0}) pull ({:.0},{:.0}) hold ({:.0},{:.0})",
        k[0].point.x,
        k[0].point.y,
        k[1].point.x,
        k[1].point.y,
        k[2].point.x,
        k[2].point.y,
        k[3].point.x,
        k[3].point.y
    );
    match decision {
        Decision::Act {
            primitive, reason, ..
        } => {
            format!("step {step}: {primitive:?} | {pts} | {reason} | {lat}")
        }
        Decision::Finish { reason } => format!("end: {} | {lat}", reason.describe()),
    }
}

/// Runs (or resumes, from the journal in `settings.run_dir`) an episode to its end.
pub fn run_episode(
    settings: &EpisodeSettings,
    commander: &Commander,
    perceiver: &mut dyn Perceiver,
    executor: &mut dyn Executor,
) -> Result<EpisodeSummary, JournalError> {
    let (records, journal) = open_journal(settings)?;
    let point = resume_point(
        &records,
        PolicyFlags::from(settings.policy),
        settings.workspace,
    );
    let mut driver = Driver {
        settings,
        commander,
        perceiver,
        executor,
        journal,
        console: Console {
            verbose: settings.verbose,
        },
        algorithm: point.algorithm.clone(),
        step: point.next_step,
        next_id: point.next_command_id,
        request_id: 0,
        last_motion_ns: 0,
        faults_in_a_row: 0,
        refused_as_faulted: false,
        summary: EpisodeSummary {
            end: EpisodeEnd::Algorithm(EndReason::ActionCap),
            steps: Vec::new(),
            actions: 0,
            node_deletions: 0,
            recoveries: 0,
            failed_actions: 0,
            last_answer: None,
        },
    };
    if records.is_empty() {
        driver.record(&start_record(settings))?;
    }
    // The two early ends leave the summary's counts at zero: nothing was driven in this run.
    if point.finished {
        return Ok(driver.summary_of(EpisodeEnd::AlreadyEnded));
    }
    if let Some(unanswered) = point.unanswered
        && let ControlFlow::Break(end) = driver.resume_unanswered(unanswered, &records)?
    {
        let end = driver.end_episode(end, None)?;
        return Ok(driver.summary_of(end));
    }
    if let Some(recovery) = point.recovery
        && let ControlFlow::Break(end) = driver.resume_recovery(recovery)?
    {
        let end = driver.end_episode(end, None)?;
        return Ok(driver.summary_of(end));
    }
    let end = driver.drive_to_end()?;
    driver.summary.actions = driver.algorithm.actions;
    driver.summary.node_deletions = driver.algorithm.node_deletions;
    driver.summary.recoveries = driver.algorithm.recoveries;
    Ok(driver.summary_of(end))
}

/// The run folder's journal: its records so far, and the journal to append to. Neither without
/// a run folder (the evaluation's many trials).
fn open_journal(
    settings: &EpisodeSettings,
) -> Result<(Vec<Record>, Option<Journal>), JournalError> {
    let Some(path) = settings.run_dir.as_ref().map(|d| d.join("journal.jsonl")) else {
        return Ok((Vec::new(), None));
    };
    let records = journal::read(&path)?;
    Ok((records, Some(Journal::open(&path)?)))
}

/// One episode being driven: Algorithm 1's state, where the episode stands (step, ids, the last
/// motion) and what it has done so far.
struct Driver<'a> {
    settings: &'a EpisodeSettings,
    commander: &'a Commander,
    perceiver: &'a mut dyn Perceiver,
    executor: &'a mut dyn Executor,
    journal: Option<Journal>,
    console: Console,
    algorithm: Algorithm,
    step: u32,
    next_id: u64,
    request_id: u64,
    /// Frames stamped before this do not show the cable as the last motion left it.
    last_motion_ns: u64,
    /// Primitives in a row that ended in a fault (each after a reset): a fault that keeps
    /// coming back needs a person, not another reset.
    faults_in_a_row: u32,
    /// The last primitive was refused untried because the arm held a fault.
    refused_as_faulted: bool,
    summary: EpisodeSummary,
}

/// Faults in a row (each after a reset) that end the episode for an operator.
pub const FAULTS_BEFORE_OPERATOR: u32 = 3;

/// ResetFault + Home tries after a fault.
pub const RECOVERY_ATTEMPTS: u32 = 5;

impl Driver<'_> {
    /// Appends `r` to the journal, if the episode has one.
    fn record(&mut self, r: &Record) -> Result<(), JournalError> {
        match self.journal.as_mut() {
            Some(j) => j.append(r),
            None => Ok(()),
        }
    }

    fn summary_of(self, end: EpisodeEnd) -> EpisodeSummary {
        EpisodeSummary {
            end,
            ..self.summary
        }
    }

    /// A command in flight when the last planner died: its outcome (awaited, never sent a
    /// second time), the state it led to, and a recovery unless it completed.
    fn resume_unanswered(
        &mut self,
        unanswered: Unanswered,
        records: &[Record],
    ) -> Result<ControlFlow<EpisodeEnd>, JournalError> {
        let Unanswered {
            step,
            command_id,
            primitive,
            issued_ns,
        } = unanswered;
        let result = self
            .executor
            .await_sent(command_id, issued_ns)
            .unwrap_or_else(ArmResult::Fault);
        let done = result == ArmResult::Done;
        // The state it leads to is in its Sent record.
        if let Some(after) = sent_after(records, step) {
            if done {
                self.algorithm = algorithm_from(
                    PolicyFlags::from(self.settings.policy),
                    self.settings.workspace,
                    after,
                );
            } else {
                self.algorithm.actions = after.actions;
                self.algorithm.cursor = Cursor::Termination;
            }
        }
        self.console.resumed(step, primitive, command_id, &result);
        self.record(&outcome_record(
            step,
            command_id,
            &result,
            (0.0, None),
            &self.algorithm,
        ))?;
        if done {
            return Ok(ControlFlow::Continue(()));
        }
        if let ArmResult::Fault(_) = result {
            self.faults_in_a_row += 1;
        }
        self.recover_after_fault()
    }

    /// A recovery the last planner began (or owed) and did not finish: its command in flight
    /// awaited, never sent again, and journaled; then a whole recovery before anything is
    /// planned, unless that command was the recovery's Home and it was done. The arm may hold
    /// a fault (a planner dying during a motion faults it) or stand wherever the failed
    /// primitive left it, in the camera's view.
    fn resume_recovery(
        &mut self,
        recovery: PendingRecovery,
    ) -> Result<ControlFlow<EpisodeEnd>, JournalError> {
        if let Some(sent) = recovery.unanswered {
            let result = self
                .executor
                .await_sent(sent.command_id, sent.issued_ns)
                .unwrap_or_else(ArmResult::Fault);
            self.record(&Record::RecoveryOutcome {
                command_id: sent.command_id,
                outcome: result.describe(),
                outcome_kind: Some(result.kind()),
            })?;
            self.console
                .recovery(sent.attempt, sent.primitive, sent.command_id, &result);
            if sent.primitive == PrimitiveKind::Home && result == ArmResult::Done {
                return Ok(ControlFlow::Continue(()));
            }
        }
        self.recover_after_fault()
    }

    /// Algorithm 1's loop: look, decide, act, until the algorithm, the arm or perception ends
    /// the episode.
    fn drive_to_end(&mut self) -> Result<EpisodeEnd, JournalError> {
        self.last_motion_ns = self.executor.now_ns();
        // Request ids of a resumed episode do not repeat those of the planner before it.
        self.request_id = (self.step as u64 + 1) * 1000;
        loop {
            let (answer, round_trip_ms) = match self.perceive_with_retries() {
                ControlFlow::Continue(a) => a,
                ControlFlow::Break(end) => return self.end_episode(end, None),
            };
            let decision = match self.algorithm.decide(&answer) {
                Ok(d) => d,
                Err(e) => {
                    return self.end_episode(EpisodeEnd::PerceptionFailed(e.to_string()), None);
                }
            };
            self.console.decision(self.step, &decision, &answer);
            self.summary.last_answer = Some(answer);
            let (primitive, arms, reason) = match decision {
                Decision::Finish { reason } => {
                    let frame_png = self.save_frame(answer.frame_seq, "final");
                    return self.end_episode(EpisodeEnd::Algorithm(reason), frame_png);
                }
                Decision::Act {
                    primitive,
                    arms,
                    reason,
                } => (primitive, arms, reason),
            };
            let result = self.send_primitive_and_await_outcome(
                &answer,
                round_trip_ms,
                primitive,
                arms,
                reason,
            )?;
            if let Some(reason) = self.algorithm.end {
                return self.end_episode(EpisodeEnd::Algorithm(reason), None);
            }
            let refused_before = std::mem::replace(
                &mut self.refused_as_faulted,
                matches!(result, ArmResult::Rejected(Refusal::ArmFaulted(_))),
            );
            match result {
                ArmResult::Done => self.faults_in_a_row = 0,
                ArmResult::Timeout => {
                    let end = EpisodeEnd::ArmFailed("no outcome from the arm in time".into());
                    return self.end_episode(end, None);
                }
                ArmResult::Lost(_) => {
                    // Cleared and looked at again like a fault, not counted as one that came
                    // back.
                    self.summary.failed_actions += 1;
                    if let ControlFlow::Break(end) = self.recover_after_fault()? {
                        return self.end_episode(end, None);
                    }
                    self.last_motion_ns = self.executor.now_ns();
                }
                ArmResult::Fault(reason) => {
                    // Counted, cleared, and the cable looked at again; unless it keeps coming
                    // back.
                    self.summary.failed_actions += 1;
                    self.faults_in_a_row += 1;
                    if let Some(end) = self.fault_needs_operator(&reason) {
                        return self.end_episode(end, None);
                    }
                    if let ControlFlow::Break(end) = self.recover_after_fault()? {
                        return self.end_episode(end, None);
                    }
                    self.last_motion_ns = self.executor.now_ns();
                }
                ArmResult::Rejected(Refusal::ArmFaulted(reason)) => {
                    // No action (the algorithm took it back): the arm's recovery comes first,
                    // one this planner may not know it owed (the planner before it died in
                    // one). Refused so again right after a recovery, the fault is not one a
                    // reset clears.
                    if refused_before {
                        let end = EpisodeEnd::NeedsOperator(format!(
                            "the arm refused the next primitive as faulted again after a reset ({reason}); it holds"
                        ));
                        return self.end_episode(end, None);
                    }
                    if let ControlFlow::Break(end) = self.recover_after_fault()? {
                        return self.end_episode(end, None);
                    }
                    self.last_motion_ns = self.executor.now_ns();
                }
                ArmResult::Rejected(_) => {
                    self.summary.failed_actions += 1;
                    self.last_motion_ns = self.executor.now_ns();
                }
            }
        }
    }

    /// Perception's answer for the algorithm's next decision, asked again while it fails (it
    /// may be restarting), up to `max_perception_failures` times in a row, and while it sees no
    /// cable, up to `no_cable_frames` frames in a row, each a newer frame than the last; with
    /// its round trip, ms. Break: perception gave out, or there is nothing to act on.
    fn perceive_with_retries(&mut self) -> ControlFlow<EpisodeEnd, (PerceptionResponse, f64)> {
        let mut failures = 0;
        let mut no_cable = 0;
        loop {
            self.request_id += 1;
            let request = request_for(
                &self.algorithm,
                self.request_id,
                self.settings.episode_id,
                self.last_motion_ns,
                self.commander,
                self.settings.frame_wait,
            );
            let asked = Instant::now();
            match answer_to(self.perceiver, &request) {
                Ok(answer) => {
                    return ControlFlow::Continue((answer, asked.elapsed().as_secs_f64() * 1e3));
                }
                Err(NoAnswer::NoCable(why)) => {
                    failures = 0;
                    no_cable += 1;
                    if no_cable >= self.settings.no_cable_frames {
                        self.console.no_cable(&why, None);
                        return ControlFlow::Break(EpisodeEnd::NoCableInView(format!(
                            "{why} ({no_cable} frames in a row)"
                        )));
                    }
                    if no_cable == 1 {
                        self.console
                            .no_cable(&why, Some(self.settings.no_cable_frames));
                    }
                    // The next query is about a frame taken after this answer.
                    self.last_motion_ns = self.executor.now_ns();
                }
                Err(NoAnswer::Failed(why)) => {
                    failures += 1;
                    self.console.perception_failed(&why);
                    if failures >= self.settings.max_perception_failures {
                        return ControlFlow::Break(EpisodeEnd::PerceptionFailed(why));
                    }
                }
            }
        }
    }

    /// Sends the decided primitive and waits for its outcome. The Sent record goes first, with
    /// the state the primitive leads to, for a planner that dies while it runs; a command the
    /// commander refuses (a target off the table) is journaled and never sent. The algorithm
    /// learns the outcome, which is journaled and printed.
    fn send_primitive_and_await_outcome(
        &mut self,
        answer: &PerceptionResponse,
        round_trip_ms: f64,
        primitive: PrimitiveKind,
        arms: [Option<PixelAction>; 2],
        reason: String,
    ) -> Result<ArmResult, JournalError> {
        let step = self.step;
        let frame_png = self.save_frame(answer.frame_seq, &format!("step_{step:03}"));
        let id = self.next_id;
        self.next_id += 1;
        let perception = perception_record(answer, round_trip_ms);
        let stage_ms = stage_ms(&perception.timings_ms);
        let command = self.commander.command(
            id,
            self.settings.episode_id,
            primitive,
            &arms,
            answer.frame_seq,
            self.executor.now_ns(),
        );
        let (result, arm_s, decision_ms) = match command {
            Err(refusal) => {
                let refused = ArmResult::Rejected(Refusal::Planner(refusal));
                let record = refused_command_record(id, primitive, answer.frame_seq);
                let after = state_after(&self.algorithm, &refused);
                self.record(&sent_record(
                    step, &reason, perception, record, frame_png, &after,
                ))?;
                (refused, 0.0, None)
            }
            Ok(command) => {
                let record = command_record(&command, &arms);
                let after = state_after(&self.algorithm, &ArmResult::Done);
                self.record(&sent_record(
                    step, &reason, perception, record, frame_png, &after,
                ))?;
                // The command leaves now: the frame's age is the decision latency.
                let started = self.executor.now_ns();
                let decision_ms = started.saturating_sub(answer.frame_capture_ns) as f64 / 1e6;
                let result = self
                    .executor
                    .execute(&command)
                    .unwrap_or_else(ArmResult::Fault);
                let arm_s = self.executor.now_ns().saturating_sub(started) as f64 / 1e9;
                (result, arm_s, Some(decision_ms))
            }
        };
        learn_outcome(&mut self.algorithm, &result);
        self.last_motion_ns = self.executor.now_ns();
        self.record(&outcome_record(
            step,
            id,
            &result,
            (arm_s, decision_ms),
            &self.algorithm,
        ))?;
        self.console.step_outcome(step, primitive, &result, arm_s);
        self.summary.steps.push(StepSummary {
            primitive,
            reason,
            result: result.clone(),
            stage_ms,
            perception_total_ms: answer.timings.total_ns as f64 / 1e6,
            decision_ms,
            arm_s,
        });
        self.step += 1;
        Ok(result)
    }

    /// The end for a fault that came back [`FAULTS_BEFORE_OPERATOR`] times in a row, each
    /// after a reset: the arm holds, faulted, and no further reset is tried.
    fn fault_needs_operator(&self, reason: &str) -> Option<EpisodeEnd> {
        (self.faults_in_a_row >= FAULTS_BEFORE_OPERATOR).then(|| {
            EpisodeEnd::NeedsOperator(format!(
                "the arm faulted {} times in a row, each after a reset (last: {reason}); it holds",
                self.faults_in_a_row
            ))
        })
    }

    /// Clears a fault and brings the arms home: the executor's recovery primitives, each
    /// journaled before it goes out and when answered, with the next free command ids; up to
    /// [`RECOVERY_ATTEMPTS`] tries. Break: the arm could not be recovered.
    fn recover_after_fault(&mut self) -> Result<ControlFlow<EpisodeEnd>, JournalError> {
        let mut last = String::new();
        for attempt in 1..=RECOVERY_ATTEMPTS {
            if attempt > 1 {
                self.executor.pause_before_retry();
            }
            match self.try_recovery(attempt)? {
                Ok(()) => return Ok(ControlFlow::Continue(())),
                Err(why) => last = why,
            }
        }
        Ok(ControlFlow::Break(EpisodeEnd::NeedsOperator(format!(
            "recovery after a fault failed {RECOVERY_ATTEMPTS} times (last: {last})"
        ))))
    }

    /// One recovery attempt; Err: the recovery primitive that did not succeed, and its outcome.
    fn try_recovery(&mut self, attempt: u32) -> Result<Result<(), String>, JournalError> {
        for &primitive in self.executor.recovery_primitives() {
            let command = ArmCommand {
                command_id: self.next_id,
                episode_id: self.settings.episode_id,
                issued_ns: self.executor.now_ns(),
                primitive: primitive.code(),
                ..Default::default()
            };
            self.next_id += 1;
            self.record(&Record::RecoverySent {
                command_id: command.command_id,
                issued_ns: command.issued_ns,
                primitive: format!("{primitive:?}"),
                attempt,
            })?;
            let result = self
                .executor
                .execute(&command)
                .unwrap_or_else(ArmResult::Fault);
            self.record(&Record::RecoveryOutcome {
                command_id: command.command_id,
                outcome: result.describe(),
                outcome_kind: Some(result.kind()),
            })?;
            self.console
                .recovery(attempt, primitive, command.command_id, &result);
            if result != ArmResult::Done {
                return Ok(Err(format!("{primitive:?}: {}", result.describe())));
            }
        }
        Ok(Ok(()))
    }

    /// Journals why the episode ended (with the frame it ended on, when saved) and returns it.
    fn end_episode(
        &mut self,
        end: EpisodeEnd,
        frame_png: Option<String>,
    ) -> Result<EpisodeEnd, JournalError> {
        self.record(&end_record(&self.algorithm, &end, frame_png))?;
        Ok(end)
    }

    /// Saves frame `seq` as `frames/{name}.png` in the run folder; its path there, or None
    /// without a run folder or when the perceiver cannot.
    fn save_frame(&mut self, seq: u64, name: &str) -> Option<String> {
        let dir = self.settings.run_dir.as_ref()?;
        let rel = format!("frames/{name}.png");
        let path = dir.join(&rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).ok()?;
        }
        self.perceiver.save_frame(seq, &path).then_some(rel)
    }
}

/// Why a query gave nothing to decide on.
#[derive(Debug, Clone, PartialEq)]
enum NoAnswer {
    /// Perception read the frame and saw no cable in it (its words).
    NoCable(String),
    /// No answer, or one that is not Ok or not for this request.
    Failed(String),
}

/// Perception's answer to `request`, or why there is none.
fn answer_to(
    perceiver: &mut dyn Perceiver,
    request: &PerceptionRequest,
) -> Result<PerceptionResponse, NoAnswer> {
    let id = request.request_id;
    match perceiver.perceive(request) {
        Ok(a) if a.request_id != id => Err(NoAnswer::Failed(format!(
            "query {id} got the answer to query {}",
            a.request_id
        ))),
        Ok(a) if a.status == PerceptionStatus::Ok.code() => Ok(a),
        Ok(a) if a.status == PerceptionStatus::NoCable.code() => {
            Err(NoAnswer::NoCable(a.error.as_str().to_string()))
        }
        Ok(a) => Err(NoAnswer::Failed(format!(
            "refused query {id}: status {}: {}",
            a.status,
            a.error.as_str()
        ))),
        Err(e) => Err(NoAnswer::Failed(format!("no answer to query {id}: {e}"))),
    }
}

/// What the algorithm learns from a primitive's outcome: the planner's refusal (a target off
/// the table) leads to Re-Posing or to the end; everything else completed, or failed.
fn learn_outcome(algorithm: &mut Algorithm, result: &ArmResult) {
    match result {
        ArmResult::Rejected(Refusal::Planner(_)) => algorithm.refused_outside(),
        ArmResult::Rejected(Refusal::ArmFaulted(_)) => algorithm.not_attempted(),
        other => algorithm.completed(*other == ArmResult::Done),
    }
}

/// The algorithm's state should the primitive end with `result`.
fn state_after(algorithm: &Algorithm, result: &ArmResult) -> Algorithm {
    let mut after = algorithm.clone();
    learn_outcome(&mut after, result);
    after
}

/// The journal's first record.
fn start_record(settings: &EpisodeSettings) -> Record {
    Record::Start {
        episode_id: settings.episode_id,
        policy: format!("{:?}", settings.policy),
        scenario: settings.scenario.clone(),
        started_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0),
    }
}

/// A primitive about to be sent (or refused), with what led to it and the state it leads to.
fn sent_record(
    step: u32,
    reason: &str,
    perception: PerceptionRecord,
    command: CommandRecord,
    frame_png: Option<String>,
    after: &Algorithm,
) -> Record {
    Record::Sent {
        step,
        reason: reason.to_string(),
        perception,
        command,
        frame_png,
        after: state_record(after),
    }
}

/// A primitive's outcome and the state after it, with the arm's seconds and the decision
/// latency (None when this planner did not send it).
fn outcome_record(
    step: u32,
    command_id: u64,
    result: &ArmResult,
    (arm_s, decision_ms): (f64, Option<f64>),
    algorithm: &Algorithm,
) -> Record {
    Record::Outcome {
        step,
        command_id,
        outcome: result.describe(),
        outcome_kind: Some(result.kind()),
        arm_s,
        state: Some(state_record(algorithm)),
        decision_ms,
    }
}

/// The journal's last record: why the episode ended and its counts.
fn end_record(algorithm: &Algorithm, end: &EpisodeEnd, frame_png: Option<String>) -> Record {
    Record::End {
        reason: end.describe(),
        end_kind: end.kind(),
        actions: algorithm.actions,
        node_deletions: algorithm.node_deletions,
        recoveries: algorithm.recoveries,
        ground_truth: None,
        frame_png,
    }
}

/// The state a step's Sent record says it leads to.
fn sent_after(records: &[Record], step: u32) -> Option<&StateRecord> {
    records.iter().rev().find_map(|r| match r {
        Record::Sent { step: s, after, .. } if *s == step => Some(after),
        _ => None,
    })
}

/// Per [`Stage`] code, ms.
fn stage_ms(t: &TimingsRecord) -> [f64; 4] {
    [t.hulk, t.loki, t.density, t.contour]
}

/// The driver's console lines, printed with `settings.verbose`: a line per decision and per
/// outcome. They are the episode's account for the person watching (the main job, the
/// lock-step `trial` binary) rather than log lines, so they go to stdout with their own
/// `planner: ` prefix, whatever the log levels; tests and people read them by that text.
struct Console {
    verbose: bool,
}

// Every line printed here is a console line, not a log line (see `Console`).
impl Console {
    fn resumed(&self, step: u32, primitive: PrimitiveKind, command_id: u64, result: &ArmResult) {
        if self.verbose {
            println!(
                "planner: resumed; step {step} ({primitive:?}, command {command_id}) was {}",
                result.describe()
            );
        }
    }

    fn perception_failed(&self, why: &str) {
        if self.verbose {
            println!("planner: perception {why}");
        }
    }

    /// No cable in view: once when the wait starts (with how many frames it lasts at most),
    /// and once when it ends the episode.
    fn no_cable(&self, why: &str, waiting_for: Option<u32>) {
        if self.verbose {
            match waiting_for {
                Some(n) => println!(
                    "planner: {why}; commanding no motion, waiting up to {n} frames for a cable"
                ),
                None => println!("planner: {why}; still nothing to act on, ending the episode"),
            }
        }
    }

    fn decision(&self, step: u32, decision: &Decision, answer: &PerceptionResponse) {
        if self.verbose {
            println!("planner: {}", console_line(step, decision, answer));
        }
    }

    fn recovery(
        &self,
        attempt: u32,
        primitive: PrimitiveKind,
        command_id: u64,
        result: &ArmResult,
    ) {
        if self.verbose {
            println!(
                "planner: recovery {attempt}: {primitive:?} (command {command_id}) -> {}",
                result.describe()
            );
        }
    }

    fn step_outcome(&self, step: u32, primitive: PrimitiveKind, result: &ArmResult, arm_s: f64) {
        if self.verbose {
            println!(
                "planner: step {step}: {primitive:?} -> {} ({arm_s:.1} s)",
                result.describe()
            );
        }
    }
}

/// Algorithm 1's workspace from the stack's configuration.
pub fn workspace_from(config: &stack_config::StackConfig) -> Workspace {
    Workspace {
        w_l: config.workspace.w_l,
        w_c: config.workspace.w_c,
        w_r: config.workspace.w_r,
        pull_distance_px: config.planner.pull_distance_px as f32,
        loki_max_offset_px: config.planner.loki_max_offset_px as f32,
        loki_takes: config.planner.loki_takes,
        pull_from: config.planner.pull_from,
        progress_horizon: config.planner.progress_horizon,
        max_actions: config.planner.max_actions,
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;
    use std::collections::VecDeque;

    use bus::messages::{ContourAnalysis, DensityResult, Keypoint, PixelPoint};
    use stack_config::{Policy, StackConfig};

    use super::*;

    /// What the scripted perception does with one query.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Answer {
        /// A quiet cable, denser than I_ref by every comparison: Reidemeister first, then
        /// untangled at the first termination check.
        Good,
        /// No answer (perception restarting).
        Down,
        /// An answer that is not Ok.
        Refused,
        /// Perception read the frame and saw no cable (HULK's guesses still in the answer).
        NoCable,
        /// As Good, but no image is denser than another: never untangled.
        Knotted,
    }

    struct Camera {
        script: VecDeque<Answer>,
        /// Where HULK puts the left endpoint.
        left: PixelPoint,
        asked: Vec<u64>,
    }

    impl Camera {
        fn new(script: &[Answer]) -> Self {
            Self {
                script: script.iter().copied().collect(),
                left: PixelPoint::new(250.0, 250.0),
                asked: Vec::new(),
            }
        }
    }

    impl Perceiver for Camera {
        fn perceive(&mut self, request: &PerceptionRequest) -> Result<PerceptionResponse, String> {
            self.asked.push(request.request_id);
            let mut r = PerceptionResponse {
                request_id: request.request_id,
                frame_seq: request.request_id,
                ..Default::default()
            };
            let answer = self.script.pop_front().unwrap_or(Answer::Good);
            match answer {
                Answer::Down => return Err("perception is down".into()),
                Answer::Refused => {
                    r.status = PerceptionStatus::NoFrame.code();
                    return Ok(r);
                }
                Answer::NoCable | Answer::Good | Answer::Knotted => {}
            }
            let points = [
                self.left,
                PixelPoint::new(390.0, 230.0),
                PixelPoint::new(330.0, 260.0),
                PixelPoint::new(300.0, 220.0),
            ];
            for (k, p) in r.keypoints.iter_mut().zip(points) {
                *k = Keypoint {
                    point: p,
                    confidence: 0.9,
                    axis_deg: 10.0,
                    axis_valid: 1,
                };
            }
            r.contour = ContourAnalysis {
                found: 1,
                centre: PixelPoint::new(318.0, 244.0),
                far_left: PixelPoint::new(245.0, 250.0),
                far_right: PixelPoint::new(395.0, 228.0),
                dist_gripper_left_px: 300.0,
                dist_gripper_right_px: 300.0,
                dist_workspace_centre_px: 10.0,
                ..Default::default()
            };
            let denser = answer != Answer::Knotted;
            for c in request.comparisons.iter() {
                let _ = r.density.push(DensityResult {
                    comparison: *c,
                    probability_first_denser: if denser { 0.8 } else { 0.2 },
                    first_denser: denser as u32,
                });
            }
            r.descriptor.valid = 1;
            r.descriptor.values[0] = 1.0;
            if matches!(answer, Answer::NoCable) {
                // Everything a good answer has, but the status: the planner must not act on it.
                r.status = PerceptionStatus::NoCable.code();
                r.error = bus::fixed::FixedStr::truncated("no cable in view: no contour");
            }
            Ok(r)
        }
    }

    #[derive(Default)]
    struct Arm {
        /// Outcomes of the commands executed, in turn (then done).
        results: VecDeque<ArmResult>,
        /// The outcome of a command sent before a restart.
        sent_result: Option<ArmResult>,
        recovery_fails: bool,
        /// Holds a latched fault, as arm_proc does: everything but ResetFault is refused
        /// untried until a reset clears it.
        faulted: bool,
        /// A fault that comes back at once after each reset and Home (both done).
        fault_sticks: bool,
        executed: Vec<u64>,
        awaited: Vec<u64>,
        recovered_from: Vec<u64>,
        /// Every command received, in order, with its primitive.
        log: Vec<(u64, PrimitiveKind)>,
        clock: Cell<u64>,
    }

    impl Executor for Arm {
        fn execute(&mut self, command: &ArmCommand) -> Result<ArmResult, String> {
            let kind = PrimitiveKind::try_from(command.primitive).unwrap();
            self.log.push((command.command_id, kind));
            if kind == PrimitiveKind::ResetFault {
                self.recovered_from.push(command.command_id);
                if self.recovery_fails {
                    return Ok(ArmResult::Timeout);
                }
                self.faulted &= self.fault_sticks;
                return Ok(ArmResult::Done);
            }
            if self.faulted && !(self.fault_sticks && kind == PrimitiveKind::Home) {
                return Ok(ArmResult::Rejected(Refusal::ArmFaulted(format!(
                    "command {}: the arm is faulted (the planner died during the primitive: holding); send ResetFault first",
                    command.command_id
                ))));
            }
            if kind == PrimitiveKind::Home {
                return Ok(ArmResult::Done);
            }
            self.executed.push(command.command_id);
            Ok(self.results.pop_front().unwrap_or(ArmResult::Done))
        }

        fn await_sent(&mut self, command_id: u64, _issued_ns: u64) -> Result<ArmResult, String> {
            self.awaited.push(command_id);
            Ok(self.sent_result.clone().unwrap_or(ArmResult::Done))
        }

        fn now_ns(&self) -> u64 {
            self.clock.set(self.clock.get() + 1_000_000);
            self.clock.get()
        }
    }

    fn config() -> StackConfig {
        StackConfig::defaults().unwrap()
    }

    fn settings(run_dir: Option<PathBuf>) -> EpisodeSettings {
        EpisodeSettings {
            episode_id: 7,
            policy: Policy::H,
            workspace: workspace_from(&config()),
            run_dir,
            scenario: "scripted".into(),
            verbose: false,
            frame_wait: Duration::ZERO,
            max_perception_failures: 3,
            no_cable_frames: 4,
        }
    }

    fn run(run_dir: Option<PathBuf>, camera: &mut Camera, arm: &mut Arm) -> EpisodeSummary {
        run_episode(&settings(run_dir), &Commander::new(&config()), camera, arm).unwrap()
    }

    /// A fresh run folder for one test.
    fn run_dir(name: &str) -> (test_support::TempDir, PathBuf) {
        let guard = test_support::temp_dir(&format!("episode_{name}"));
        let dir = guard.path().join("run");
        (guard, dir)
    }

    fn journal(dir: &Path) -> Vec<Record> {
        journal::read(&dir.join("journal.jsonl")).unwrap()
    }

    fn end_reason(records: &[Record]) -> Option<&str> {
        match records.last() {
            Some(Record::End { reason, .. }) => Some(reason),
            _ => None,
        }
    }

    #[test]
    fn an_episode_is_journaled_from_start_to_end() {
        let (_guard, dir) = run_dir("whole");
        let (mut camera, mut arm) = (Camera::new(&[]), Arm::default());
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert_eq!(s.end, EpisodeEnd::Algorithm(EndReason::Untangled));
        assert_eq!((s.actions, s.failed_actions), (1, 0));
        assert_eq!(s.steps.len(), 1);
        assert_eq!(s.steps[0].primitive, PrimitiveKind::Reidemeister);
        assert_eq!(s.steps[0].result, ArmResult::Done);
        assert_eq!(arm.executed, [1]);
        assert_eq!(camera.asked, [1001, 1002]);
        let records = journal(&dir);
        assert!(matches!(records[0], Record::Start { episode_id: 7, .. }));
        match &records[1] {
            Record::Sent {
                step,
                command,
                after,
                ..
            } => {
                assert_eq!((*step, command.command_id), (0, 1));
                assert_eq!(command.arms.len(), 2);
                // The state should it complete, for a planner that dies while it runs.
                assert_eq!((after.actions, after.cursor.as_str()), (1, "Termination"));
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            &records[2],
            Record::Outcome { step: 0, command_id: 1, outcome, .. } if outcome == "done"
        ));
        assert_eq!(records.len(), 4);
        assert_eq!(end_reason(&records), Some(EndReason::Untangled.describe()));
    }

    #[test]
    fn perception_is_asked_again_until_it_fails_too_often_in_a_row() {
        // Two failures, an answer (the count starts again), then three: the end.
        use Answer::*;
        let (_guard, dir) = run_dir("perception");
        let mut camera = Camera::new(&[Down, Refused, Good, Down, Refused, Down]);
        let mut arm = Arm::default();
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert_eq!(camera.asked, [1001, 1002, 1003, 1004, 1005, 1006]);
        assert_eq!(
            s.end,
            EpisodeEnd::PerceptionFailed("no answer to query 1006: perception is down".into())
        );
        assert_eq!(
            arm.executed,
            [1],
            "the Reidemeister move, after the third query"
        );
        assert_eq!(
            end_reason(&journal(&dir)),
            Some("perception failed: no answer to query 1006: perception is down")
        );
    }

    #[test]
    fn no_cable_in_view_moves_nothing_and_ends_the_episode_after_enough_frames() {
        use Answer::*;
        let (_guard, dir) = run_dir("no_cable");
        let mut camera = Camera::new(&[NoCable, NoCable, NoCable, NoCable, Good]);
        let mut arm = Arm::default();
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert!(
            arm.executed.is_empty(),
            "no motion from a frame without a cable"
        );
        assert!(arm.recovered_from.is_empty());
        assert_eq!(camera.asked.len(), 4, "no_cable_frames is 4");
        assert_eq!(
            s.end,
            EpisodeEnd::NoCableInView("no cable in view: no contour (4 frames in a row)".into())
        );
        assert_eq!(
            end_reason(&journal(&dir)),
            Some("nothing to act on: no cable in view: no contour (4 frames in a row)")
        );
    }

    #[test]
    fn the_planner_waits_through_frames_without_a_cable_and_acts_on_the_next_usable_one() {
        use Answer::*;
        // Three without a cable, a perception failure between (it does not reset the wait's
        // purpose, only its own count), then a cable.
        let mut camera = Camera::new(&[NoCable, NoCable, Down, NoCable, Good]);
        let mut arm = Arm::default();
        let s = run(None, &mut camera, &mut arm);
        assert_eq!(
            arm.executed,
            [1],
            "the Reidemeister move, on the usable frame"
        );
        assert_eq!(camera.asked[..5], [1001, 1002, 1003, 1004, 1005]);
        assert_eq!(s.end, EpisodeEnd::Algorithm(EndReason::Untangled));
    }

    #[test]
    fn a_fault_is_counted_and_recovered_with_the_next_command_ids() {
        let mut camera = Camera::new(&[]);
        let mut arm = Arm {
            results: [ArmResult::Fault("lost grip".into())].into(),
            ..Default::default()
        };
        let s = run(None, &mut camera, &mut arm);
        assert_eq!(arm.recovered_from, [2]);
        assert_eq!(s.failed_actions, 1);
        assert_eq!(s.steps[0].result, ArmResult::Fault("lost grip".into()));
        // A failed primitive: the cable is looked at again from the top (untangled here).
        assert_eq!(s.end, EpisodeEnd::Algorithm(EndReason::Untangled));
        assert_eq!(camera.asked.len(), 2);
    }

    #[test]
    fn recovery_commands_are_journaled_before_they_go_out_and_when_answered() {
        let (_guard, dir) = run_dir("recovery_journal");
        let mut arm = Arm {
            results: [ArmResult::Fault("lost grip".into())].into(),
            ..Default::default()
        };
        run(Some(dir.clone()), &mut Camera::new(&[]), &mut arm);
        let recovery: Vec<(u64, String)> = journal(&dir)
            .into_iter()
            .filter_map(|r| match r {
                Record::RecoverySent {
                    command_id,
                    primitive,
                    attempt: 1,
                    ..
                } => Some((command_id, primitive)),
                Record::RecoveryOutcome {
                    command_id,
                    outcome,
                    ..
                } => Some((command_id, outcome)),
                _ => None,
            })
            .collect();
        let expected = [(2, "ResetFault"), (2, "done"), (3, "Home"), (3, "done")]
            .map(|(id, s)| (id, s.to_string()));
        assert_eq!(recovery, expected);
        // A resumed planner continues after the recovery's ids.
        let point = resume_point(
            &journal(&dir),
            PolicyFlags::from(config().planner.policy),
            workspace_from(&config()),
        );
        assert!(point.next_command_id >= 4);
    }

    #[test]
    fn a_fault_that_comes_back_after_each_reset_ends_for_an_operator_and_holds() {
        let (_guard, dir) = run_dir("operator");
        let fault = || ArmResult::Fault("PSM1 joint 1 tracking error".into());
        let mut arm = Arm {
            results: [fault(), fault(), fault(), fault()].into(),
            ..Default::default()
        };
        let mut camera = Camera::new(&[Answer::Knotted; 8]);
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert!(
            matches!(&s.end, EpisodeEnd::NeedsOperator(r) if r.contains("3 times in a row")),
            "{:?}",
            s.end
        );
        assert!(s.end.describe().starts_with("robot needs an operator"));
        // Two resets (after the first and second faults), none after the third: it holds.
        assert_eq!(arm.recovered_from.len(), 2);
        assert_eq!(arm.executed.len(), 3, "no fourth primitive");
        assert_eq!(end_reason(&journal(&dir)), Some(s.end.describe().as_str()));
    }

    #[test]
    fn an_arm_proc_restart_between_faults_is_recovered_from_but_not_counted_as_one_back() {
        let fault = || ArmResult::Fault("no measurement for 150 ms".into());
        let lost = || ArmResult::Lost("arm_proc restarted: its outcome is lost".into());
        let mut arm = Arm {
            results: [lost(), fault(), lost(), fault(), lost()].into(),
            ..Default::default()
        };
        let mut camera = Camera::new(&[Answer::Knotted; 8]);
        let s = run(None, &mut camera, &mut arm);
        assert!(
            !matches!(s.end, EpisodeEnd::NeedsOperator(_)),
            "two faults and three restarts are not a fault that keeps coming back: {:?}",
            s.end
        );
        assert_eq!(arm.recovered_from.len(), 5, "each one recovered from");
        assert!(arm.executed.len() > 5, "the episode went on");
    }

    #[test]
    fn a_failed_recovery_or_a_timeout_ends_the_episode() {
        let (_guard, dir) = run_dir("recovery");
        let mut arm = Arm {
            results: [ArmResult::Fault("lost grip".into())].into(),
            recovery_fails: true,
            ..Default::default()
        };
        let s = run(Some(dir.clone()), &mut Camera::new(&[]), &mut arm);
        let end = EpisodeEnd::NeedsOperator(
            "recovery after a fault failed 5 times (last: ResetFault: timeout)".into(),
        );
        assert_eq!(s.end, end);
        assert_eq!(arm.recovered_from, [2, 3, 4, 5, 6], "one id per try");
        assert_eq!(end_reason(&journal(&dir)), Some(end.describe().as_str()));

        let mut arm = Arm {
            results: [ArmResult::Timeout].into(),
            ..Default::default()
        };
        let s = run(None, &mut Camera::new(&[]), &mut arm);
        assert_eq!(
            s.end,
            EpisodeEnd::ArmFailed("no outcome from the arm in time".into())
        );
        assert!(arm.recovered_from.is_empty());
        assert_eq!(s.failed_actions, 0);
    }

    #[test]
    fn a_grasp_off_the_table_is_journaled_and_never_sent() {
        let (_guard, dir) = run_dir("refused");
        let mut camera = Camera::new(&[]);
        camera.left = PixelPoint::new(-5000.0, 240.0);
        let mut arm = Arm::default();
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert!(arm.executed.is_empty());
        assert!(matches!(
            s.steps[0].result,
            ArmResult::Rejected(Refusal::Planner(CommandError::GraspOutside { .. }))
        ));
        assert!(s.steps[0].result.refused_outside_workspace());
        assert_eq!(s.failed_actions, 0, "the episode ends on it first");
        // Without SPiDERMan there is no Re-Posing to bring the cable back.
        assert_eq!(s.end, EpisodeEnd::Algorithm(EndReason::OutOfReach));
        let records = journal(&dir);
        assert!(matches!(&records[1], Record::Sent { command, .. } if command.arms.is_empty()));
        assert!(matches!(
            &records[2],
            Record::Outcome { outcome, .. }
                if outcome.starts_with("rejected: refused by the planner: Left arm")
        ));
    }

    #[test]
    fn the_typed_refusals_read_as_before() {
        let outside = ArmResult::Rejected(Refusal::OutsideWorkspace("command 3: ...".into()));
        assert!(outside.refused_outside_workspace());
        assert_eq!(outside.describe(), "rejected: command 3: ...");
        let busy = ArmResult::Rejected(Refusal::Arm("command 3: busy".into()));
        assert!(!busy.refused_outside_workspace());
        assert_eq!(busy.describe(), "rejected: command 3: busy");
        let unmappable = ArmResult::Rejected(Refusal::Planner(CommandError::Unmappable {
            side: ArmSide::Left,
            x: 1.0,
            y: 2.0,
            detail: "at infinity".into(),
        }));
        assert!(!unmappable.refused_outside_workspace());
    }

    /// A run folder whose journal ends with the first command sent and not answered, as a
    /// planner that died while it ran leaves it.
    fn died_during_the_first_command(name: &str) -> (test_support::TempDir, PathBuf) {
        let (guard, dir) = run_dir(name);
        run(
            Some(dir.clone()),
            &mut Camera::new(&[]),
            &mut Arm::default(),
        );
        let path = dir.join("journal.jsonl");
        let text = std::fs::read_to_string(&path).unwrap();
        let kept: Vec<&str> = text.lines().take(2).collect();
        std::fs::write(&path, kept.join("\n") + "\n").unwrap();
        (guard, dir)
    }

    #[test]
    fn a_resumed_episode_awaits_its_unanswered_command_and_goes_on() {
        let (_guard, dir) = died_during_the_first_command("resume");
        let (mut camera, mut arm) = (Camera::new(&[]), Arm::default());
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert_eq!(arm.awaited, [1]);
        assert!(arm.executed.is_empty(), "never sent a second time");
        // From the Sent record's state: the move done, the termination check next.
        assert_eq!(s.actions, 1);
        assert_eq!(s.end, EpisodeEnd::Algorithm(EndReason::Untangled));
        assert_eq!(
            camera.asked,
            [2001],
            "request ids follow the journal's steps"
        );
        let records = journal(&dir);
        assert!(matches!(
            &records[2],
            Record::Outcome { step: 0, command_id: 1, outcome, .. } if outcome == "done"
        ));
        assert!(matches!(records[3], Record::End { .. }));
        assert_eq!(records.len(), 4, "no second Start");

        // Over: a third run drives nothing.
        let (mut camera, mut arm) = (Camera::new(&[]), Arm::default());
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert_eq!(s.end, EpisodeEnd::AlreadyEnded);
        assert!(camera.asked.is_empty() && arm.executed.is_empty() && arm.awaited.is_empty());
        assert_eq!(journal(&dir).len(), 4);
    }

    #[test]
    fn a_resumed_command_that_failed_is_recovered_or_left_for_the_next_planner() {
        let (_guard, dir) = died_during_the_first_command("resume_fault");
        let mut arm = Arm {
            sent_result: Some(ArmResult::Fault("lost grip".into())),
            recovery_fails: true,
            ..Default::default()
        };
        let s = run(Some(dir.clone()), &mut Camera::new(&[]), &mut arm);
        assert_eq!(arm.recovered_from[0], 2);
        assert!(matches!(s.end, EpisodeEnd::NeedsOperator(_)));
        // The resumed outcome, the recovery tries, and the End: the episode is over.
        let records = journal(&dir);
        assert!(records.iter().any(|r| matches!(
            r,
            Record::Outcome { outcome, state: Some(state), .. }
                if outcome == "fault: lost grip" && state.cursor == "Termination"
        )));
        assert!(matches!(records.last(), Some(Record::End { .. })));
    }

    /// What the arm was sent, by primitive, in order.
    fn sent_kinds(arm: &Arm) -> Vec<PrimitiveKind> {
        arm.log.iter().map(|(_, k)| *k).collect()
    }

    /// A run folder whose journal is that of an episode whose first primitive faulted, cut
    /// after its first `keep` records, as a planner killed there leaves it; the last record
    /// kept is `last`. Its records: Start, Sent, Outcome (fault), RecoverySent (ResetFault),
    /// RecoveryOutcome, RecoverySent (Home), RecoveryOutcome, Sent, ...
    fn died_in_a_recovery(
        name: &str,
        keep: usize,
        last: fn(&Record) -> bool,
    ) -> (test_support::TempDir, PathBuf) {
        let (guard, dir) = run_dir(name);
        let mut arm = Arm {
            results: [ArmResult::Fault("no measurement for 150.1 ms".into())].into(),
            ..Default::default()
        };
        run(Some(dir.clone()), &mut Camera::new(&[]), &mut arm);
        let path = dir.join("journal.jsonl");
        let text = std::fs::read_to_string(&path).unwrap();
        let kept: Vec<&str> = text.lines().take(keep).collect();
        std::fs::write(&path, kept.join("\n") + "\n").unwrap();
        let records = journal(&dir);
        assert!(last(records.last().unwrap()), "{:?}", records.last());
        (guard, dir)
    }

    /// The resumed episode sent `sent` (its recovery, then the primitive it planned, which
    /// ran) and untangled; no primitive was refused, and the actions are the faulted move of
    /// before and the one planned.
    fn assert_recovered_then_planned(s: &EpisodeSummary, arm: &Arm, sent: &[PrimitiveKind]) {
        assert_eq!(sent_kinds(arm), sent);
        assert_eq!(s.end, EpisodeEnd::Algorithm(EndReason::Untangled));
        assert_eq!(s.steps.len(), 1, "{:?}", s.steps);
        assert_eq!(s.steps[0].result, ArmResult::Done);
        assert_eq!(Some(&s.steps[0].primitive), sent.last());
        assert_eq!(s.actions, 2);
    }

    /// After the recovery the cable is still knotted: a primitive is planned.
    fn still_knotted() -> Camera {
        Camera::new(&[Answer::Knotted])
    }

    #[test]
    fn a_planner_killed_after_a_fault_before_its_recovery_recovers_before_it_plans() {
        use PrimitiveKind::*;
        let (_guard, dir) = died_in_a_recovery("killed_after_fault", 3, |r| {
            matches!(
                r,
                Record::Outcome {
                    outcome_kind: Some(OutcomeKind::Fault),
                    ..
                }
            )
        });
        let mut arm = Arm {
            faulted: true,
            ..Default::default()
        };
        let s = run(Some(dir.clone()), &mut still_knotted(), &mut arm);
        assert!(arm.awaited.is_empty());
        assert_recovered_then_planned(&s, &arm, &[ResetFault, Home, NodeDeletion]);
    }

    #[test]
    fn a_planner_killed_during_reset_fault_awaits_it_and_recovers_before_it_plans() {
        use PrimitiveKind::*;
        let (_guard, dir) = died_in_a_recovery(
            "killed_in_reset",
            4,
            |r| matches!(r, Record::RecoverySent { primitive, .. } if primitive == "ResetFault"),
        );
        // The reset went through: the arm is unfaulted, but not home.
        let mut arm = Arm::default();
        let s = run(Some(dir.clone()), &mut still_knotted(), &mut arm);
        assert_eq!(
            arm.awaited,
            [2],
            "the reset in flight, awaited, never sent again"
        );
        assert_recovered_then_planned(&s, &arm, &[ResetFault, Home, NodeDeletion]);
        let records = journal(&dir);
        assert!(matches!(
            &records[4],
            Record::RecoveryOutcome {
                command_id: 2,
                outcome_kind: Some(OutcomeKind::Done),
                ..
            }
        ));
    }

    #[test]
    fn a_planner_killed_between_reset_fault_and_home_recovers_before_it_plans() {
        use PrimitiveKind::*;
        let (_guard, dir) = died_in_a_recovery("killed_between", 5, |r| {
            matches!(r, Record::RecoveryOutcome { command_id: 2, .. })
        });
        let mut arm = Arm::default();
        let s = run(Some(dir.clone()), &mut still_knotted(), &mut arm);
        assert!(arm.awaited.is_empty());
        assert_recovered_then_planned(&s, &arm, &[ResetFault, Home, NodeDeletion]);
    }

    #[test]
    fn a_planner_killed_during_home_awaits_it_and_resets_and_homes_before_it_plans() {
        use PrimitiveKind::*;
        let (_guard, dir) = died_in_a_recovery(
            "killed_in_home",
            6,
            |r| matches!(r, Record::RecoverySent { primitive, .. } if primitive == "Home"),
        );
        // arm_proc faulted the Home when the planner died during it.
        let mut arm = Arm {
            faulted: true,
            sent_result: Some(ArmResult::Fault(
                "the planner died during the primitive: holding".into(),
            )),
            ..Default::default()
        };
        let s = run(Some(dir.clone()), &mut still_knotted(), &mut arm);
        assert_eq!(arm.awaited, [3]);
        assert_recovered_then_planned(&s, &arm, &[ResetFault, Home, NodeDeletion]);

        // The Home finished before the planner came back: the recovery is over.
        let (_guard, dir) = died_in_a_recovery(
            "killed_in_home_done",
            6,
            |r| matches!(r, Record::RecoverySent { primitive, .. } if primitive == "Home"),
        );
        let mut arm = Arm::default();
        let s = run(Some(dir.clone()), &mut still_knotted(), &mut arm);
        assert_eq!(arm.awaited, [3]);
        assert_recovered_then_planned(&s, &arm, &[NodeDeletion]);
    }

    #[test]
    fn a_primitive_refused_by_a_faulted_arm_is_no_action_and_is_answered_with_a_recovery() {
        use PrimitiveKind::*;
        // A planner that cannot know the arm is faulted (its journal predates outcome kinds,
        // or the arm faulted between two commands).
        let mut arm = Arm {
            faulted: true,
            ..Default::default()
        };
        let s = run(None, &mut Camera::new(&[]), &mut arm);
        assert_eq!(
            sent_kinds(&arm),
            [Reidemeister, ResetFault, Home, Reidemeister]
        );
        assert_eq!(s.end, EpisodeEnd::Algorithm(EndReason::Untangled));
        assert!(matches!(
            s.steps[0].result,
            ArmResult::Rejected(Refusal::ArmFaulted(_))
        ));
        assert_eq!(
            (s.actions, s.failed_actions),
            (1, 0),
            "the refusal is no action"
        );
    }

    #[test]
    fn a_faulted_arm_that_refuses_again_after_a_recovery_ends_for_an_operator() {
        use PrimitiveKind::*;
        let mut arm = Arm {
            faulted: true,
            fault_sticks: true,
            ..Default::default()
        };
        let s = run(None, &mut Camera::new(&[]), &mut arm);
        assert!(
            matches!(&s.end, EpisodeEnd::NeedsOperator(r) if r.contains("faulted again after a reset")),
            "{:?}",
            s.end
        );
        assert_eq!(
            sent_kinds(&arm),
            [Reidemeister, ResetFault, Home, Reidemeister],
            "one recovery, then the end"
        );
        assert_eq!(s.actions, 0);

        // And a resumed planner after a kill during the recovery: the same, never the cap.
        let (_guard, dir) = died_in_a_recovery(
            "killed_sticky",
            6,
            |r| matches!(r, Record::RecoverySent { primitive, .. } if primitive == "Home"),
        );
        let mut arm = Arm {
            faulted: true,
            fault_sticks: true,
            sent_result: Some(ArmResult::Fault(
                "the planner died during the primitive: holding".into(),
            )),
            ..Default::default()
        };
        let mut camera = Camera::new(&[Answer::Knotted, Answer::Knotted]);
        let s = run(Some(dir.clone()), &mut camera, &mut arm);
        assert!(matches!(s.end, EpisodeEnd::NeedsOperator(_)), "{:?}", s.end);
        assert_eq!(
            sent_kinds(&arm),
            [
                ResetFault,
                Home,
                NodeDeletion,
                ResetFault,
                Home,
                NodeDeletion
            ]
        );
    }
}
