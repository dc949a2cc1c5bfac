//! One episode of Algorithm 1 between a perceiver (what the cable looks like now) and an
//! executor (the arm), with the journal: the planner process drives it over iceoryx2, the
//! lock-step evaluation in-process with the simulator. Both see the same decisions.

use std::path::{Path, PathBuf};
use std::time::Duration;

use bus::fixed::FixedVec;
use bus::messages::{
    ArmCommand, ArmSide, DensityDescriptor, FrameSelector, FrameSelectorKind, ImageRef,
    ImageRefKind, KeypointKind, MAX_KEYFRAMES, PerceptionRequest, PerceptionResponse,
    PerceptionStatus, PrimitiveKind, Stage,
};
use journal::{
    ArmRecord, CommandRecord, ContourRecord, DensityRecord, Journal, JournalError,
    PerceptionRecord, Record, RefinementRecord, StateRecord, TimingsRecord,
};

use crate::algorithm::{
    Algorithm, Cursor, Decision, EndReason, PixelAction, PolicyFlags, Workspace,
};
use crate::commander::Commander;

/// The arm's answer to one command.
#[derive(Debug, Clone, PartialEq)]
pub enum ArmResult {
    Done,
    Fault(String),
    Rejected(String),
    Timeout,
}

impl ArmResult {
    pub fn describe(&self) -> String {
        match self {
            ArmResult::Done => "done".into(),
            ArmResult::Fault(r) => format!("fault: {r}"),
            ArmResult::Rejected(r) => format!("rejected: {r}"),
            ArmResult::Timeout => "timeout".into(),
        }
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
    /// Waits for the outcome of a command that was sent before a restart (never sends it).
    fn await_sent(&mut self, command_id: u64) -> Result<ArmResult, String>;
    /// After a fault: clear it and bring the arms home (command ids from `next_id`); returns the
    /// ids used.
    fn recover(&mut self, next_id: u64) -> Result<u64, String>;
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
}

/// One executed (or refused) action.
#[derive(Debug, Clone, PartialEq)]
pub struct StepSummary {
    pub primitive: PrimitiveKind,
    pub reason: String,
    pub outcome: String,
    /// Per [`Stage`] code, ms.
    pub stage_ms: [f64; 4],
    pub perception_total_ms: f64,
    pub arm_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum EpisodeEnd {
    Algorithm(EndReason),
    /// The arm failed in a way the planner cannot act on (timeouts).
    ArmFailed(String),
    PerceptionFailed(String),
    Journal(String),
}

impl EpisodeEnd {
    pub fn describe(&self) -> String {
        match self {
            EpisodeEnd::Algorithm(r) => r.describe().into(),
            EpisodeEnd::ArmFailed(r) => format!("arm failed: {r}"),
            EpisodeEnd::PerceptionFailed(r) => format!("perception failed: {r}"),
            EpisodeEnd::Journal(r) => format!("journal: {r}"),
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

/// Where an episode stands, from a journal.
#[derive(Debug, Clone)]
pub struct ResumePoint {
    pub algorithm: Algorithm,
    pub next_step: u32,
    pub next_command_id: u64,
    /// A command sent and not answered in the journal: (step, command id, primitive).
    pub unanswered: Option<(u32, u64, PrimitiveKind)>,
    /// The journal says the episode is over.
    pub finished: bool,
}

fn state_record(a: &Algorithm, cursor: Cursor) -> StateRecord {
    StateRecord {
        t_prime: a.t_prime,
        keyframe_scores: a.keyframe_scores.clone(),
        cursor: cursor.name(),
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
        finished: false,
    };
    for r in records {
        match r {
            Record::Start { .. } => {}
            Record::Sent { step, command, .. } => {
                point.next_step = step + 1;
                point.next_command_id = point.next_command_id.max(command.command_id + 1);
                let kind = PrimitiveKind::ALL
                    .iter()
                    .copied()
                    .find(|k| format!("{k:?}") == command.primitive)
                    .unwrap_or(PrimitiveKind::Hold);
                point.unanswered = Some((*step, command.command_id, kind));
            }
            Record::Outcome {
                step,
                command_id,
                state,
                ..
            } => {
                if point.unanswered.is_some_and(|(s, _, _)| s == *step) {
                    point.unanswered = None;
                }
                point.next_command_id = point.next_command_id.max(command_id + 1);
                if let Some(s) = state {
                    point.algorithm = algorithm_from(flags, ws, s);
                }
            }
            Record::End { .. } => point.finished = true,
        }
    }
    point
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
        arms: out,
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
    let flags = PolicyFlags::from(settings.policy);
    let journal_path = settings.run_dir.as_ref().map(|d| d.join("journal.jsonl"));
    let records = match &journal_path {
        Some(p) => journal::read(p)?,
        None => Vec::new(),
    };
    let mut point = resume_point(&records, flags, settings.workspace);
    let mut journal = match &journal_path {
        Some(p) => Some(Journal::open(p)?),
        None => None,
    };
    let mut write = |r: &Record| -> Result<(), JournalError> {
        match journal.as_mut() {
            Some(j) => j.append(r),
            None => Ok(()),
        }
    };
    if records.is_empty() {
        write(&Record::Start {
            episode_id: settings.episode_id,
            policy: format!("{:?}", settings.policy),
            scenario: settings.scenario.clone(),
            started_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs_f64())
                .unwrap_or(0.0),
        })?;
    }
    let mut summary = EpisodeSummary {
        end: EpisodeEnd::Algorithm(EndReason::ActionCap),
        steps: Vec::new(),
        actions: 0,
        node_deletions: 0,
        recoveries: 0,
        failed_actions: 0,
        last_answer: None,
    };
    let mut algorithm = point.algorithm.clone();
    let mut step = point.next_step;
    let mut next_id = point.next_command_id;
    if point.finished {
        summary.end = EpisodeEnd::Journal("the journal says this episode already ended".into());
        return Ok(summary);
    }

    // A command in flight when the last planner died: its outcome, never a second send.
    if let Some((s, id, primitive)) = point.unanswered.take() {
        let result = executor.await_sent(id).unwrap_or_else(ArmResult::Fault);
        let done = result == ArmResult::Done;
        // The state it leads to is in its Sent record.
        if let Some(Record::Sent { after, .. }) = records
            .iter()
            .rev()
            .find(|r| matches!(r, Record::Sent { step, .. } if *step == s))
        {
            if done {
                algorithm = algorithm_from(flags, settings.workspace, after);
            } else {
                algorithm.actions = after.actions;
                algorithm.cursor = Cursor::Termination;
            }
        }
        if settings.verbose {
            println!(
                "planner: resumed; step {s} ({primitive:?}, command {id}) was {}",
                result.describe()
            );
        }
        write(&Record::Outcome {
            step: s,
            command_id: id,
            outcome: result.describe(),
            arm_s: 0.0,
            state: Some(state_record(&algorithm, algorithm.cursor)),
        })?;
        if !done {
            match recover(executor, next_id) {
                Ok(id) => next_id = id,
                Err(end) => {
                    summary.end = end;
                    return Ok(summary);
                }
            }
        }
    }

    let mut last_motion_ns = executor.now_ns();
    let mut request_id = (step as u64 + 1) * 1000;
    let mut perception_failures = 0;
    loop {
        request_id += 1;
        let request = request_for(
            &algorithm,
            request_id,
            settings.episode_id,
            last_motion_ns,
            commander,
            settings.frame_wait,
        );
        let asked = std::time::Instant::now();
        let answer = match perceiver.perceive(&request) {
            Ok(a) if a.status == PerceptionStatus::Ok.code() && a.request_id == request_id => Ok(a),
            Ok(a) => Err(format!(
                "refused query {request_id}: status {}: {}",
                a.status,
                a.error.as_str()
            )),
            Err(e) => Err(format!("no answer to query {request_id}: {e}")),
        };
        let answer = match answer {
            Ok(a) => a,
            Err(why) => {
                perception_failures += 1;
                if settings.verbose {
                    println!("planner: perception {why}");
                }
                if perception_failures >= settings.max_perception_failures {
                    summary.end = EpisodeEnd::PerceptionFailed(why);
                    write(&end_record(&algorithm, summary.end.describe(), None))?;
                    break;
                }
                continue;
            }
        };
        perception_failures = 0;
        let round_trip_ms = asked.elapsed().as_secs_f64() * 1e3;
        let decision = match algorithm.decide(&answer) {
            Ok(d) => d,
            Err(e) => {
                summary.end = EpisodeEnd::PerceptionFailed(e.to_string());
                write(&end_record(&algorithm, summary.end.describe(), None))?;
                break;
            }
        };
        if settings.verbose {
            println!("planner: {}", console_line(step, &decision, &answer));
        }
        summary.last_answer = Some(answer);
        let (primitive, arms, reason) = match decision {
            Decision::Finish { reason } => {
                summary.end = EpisodeEnd::Algorithm(reason);
                let frame_png = save_frame(settings, perceiver, answer.frame_seq, "final");
                write(&end_record(&algorithm, reason.describe().into(), frame_png))?;
                break;
            }
            Decision::Act {
                primitive,
                arms,
                reason,
            } => (primitive, arms, reason),
        };

        let frame_png = save_frame(
            settings,
            perceiver,
            answer.frame_seq,
            &format!("step_{step:03}"),
        );
        let id = next_id;
        next_id += 1;
        let perception = perception_record(&answer, round_trip_ms);
        let command = commander.command(
            id,
            settings.episode_id,
            primitive,
            &arms,
            answer.frame_seq,
            executor.now_ns(),
        );
        let stage_ms = perception.timings_ms.clone();
        let stage_ms = [
            stage_ms.hulk,
            stage_ms.loki,
            stage_ms.density,
            stage_ms.contour,
        ];
        let command_refused = command.is_err();
        let (result, arm_s, command_record) = match command {
            Err(refusal) => {
                let record = CommandRecord {
                    command_id: id,
                    primitive: format!("{primitive:?}"),
                    based_on_frame_seq: answer.frame_seq,
                    arms: Vec::new(),
                };
                let mut after = algorithm.clone();
                after.refused_outside();
                write(&Record::Sent {
                    step,
                    reason: reason.clone(),
                    perception,
                    command: record.clone(),
                    frame_png,
                    after: state_record(&after, after.cursor),
                })?;
                (
                    ArmResult::Rejected(format!("refused by the planner: {refusal}")),
                    0.0,
                    record,
                )
            }
            Ok(cmd) => {
                // The state if it completes, for a planner that dies while it runs.
                let mut after = algorithm.clone();
                after.completed(true);
                let record = command_record(&cmd, &arms);
                write(&Record::Sent {
                    step,
                    reason: reason.clone(),
                    perception,
                    command: record.clone(),
                    frame_png,
                    after: state_record(&after, after.cursor),
                })?;
                let started = executor.now_ns();
                let result = executor.execute(&cmd).unwrap_or_else(ArmResult::Fault);
                let arm_s = executor.now_ns().saturating_sub(started) as f64 / 1e9;
                (result, arm_s, record)
            }
        };
        let _ = command_record;
        let done = result == ArmResult::Done;
        if command_refused {
            algorithm.refused_outside();
        } else {
            algorithm.completed(done);
        }
        last_motion_ns = executor.now_ns();
        write(&Record::Outcome {
            step,
            command_id: id,
            outcome: result.describe(),
            arm_s,
            state: Some(state_record(&algorithm, algorithm.cursor)),
        })?;
        if settings.verbose {
            println!(
                "planner: step {step}: {primitive:?} -> {} ({arm_s:.1} s)",
                result.describe()
            );
        }
        summary.steps.push(StepSummary {
            primitive,
            reason,
            outcome: result.describe(),
            stage_ms,
            perception_total_ms: answer.timings.total_ns as f64 / 1e6,
            arm_s,
        });
        step += 1;
        if let Some(reason) = algorithm.end {
            summary.end = EpisodeEnd::Algorithm(reason);
            write(&end_record(&algorithm, reason.describe().into(), None))?;
            break;
        }
        match result {
            ArmResult::Done => {}
            ArmResult::Timeout => {
                summary.end = EpisodeEnd::ArmFailed("no outcome from the arm in time".into());
                write(&end_record(&algorithm, summary.end.describe(), None))?;
                break;
            }
            ArmResult::Fault(_) | ArmResult::Rejected(_) => {
                summary.failed_actions += 1;
                if matches!(result, ArmResult::Fault(_)) {
                    match recover(executor, next_id) {
                        Ok(id) => next_id = id,
                        Err(end) => {
                            summary.end = end;
                            write(&end_record(&algorithm, summary.end.describe(), None))?;
                            break;
                        }
                    }
                }
                last_motion_ns = executor.now_ns();
            }
        }
    }
    summary.actions = algorithm.actions;
    summary.node_deletions = algorithm.node_deletions;
    summary.recoveries = algorithm.recoveries;
    Ok(summary)
}

/// The journal's last record: why the episode ended and its counts.
fn end_record(algorithm: &Algorithm, reason: String, frame_png: Option<String>) -> Record {
    Record::End {
        reason,
        actions: algorithm.actions,
        node_deletions: algorithm.node_deletions,
        recoveries: algorithm.recoveries,
        ground_truth: None,
        frame_png,
    }
}

/// Clears a fault and brings the arms home; Err ends the episode.
fn recover(executor: &mut dyn Executor, next_id: u64) -> Result<u64, EpisodeEnd> {
    executor
        .recover(next_id)
        .map(|used| next_id + used)
        .map_err(|e| EpisodeEnd::ArmFailed(format!("recovery after a fault failed: {e}")))
}

fn save_frame(
    settings: &EpisodeSettings,
    perceiver: &mut dyn Perceiver,
    seq: u64,
    name: &str,
) -> Option<String> {
    let dir = settings.run_dir.as_ref()?;
    let rel = format!("frames/{name}.png");
    let path = dir.join(&rel);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).ok()?;
    }
    perceiver.save_frame(seq, &path).then_some(rel)
}

/// Algorithm 1's workspace from the stack's configuration.
pub fn workspace_from(config: &stack_config::StackConfig) -> Workspace {
    Workspace {
        w_l: config.workspace.w_l,
        w_c: config.workspace.w_c,
        w_r: config.workspace.w_r,
        pull_distance_px: config.planner.pull_distance_px as f32,
        progress_horizon: config.planner.progress_horizon,
        max_actions: config.planner.max_actions,
    }
}
