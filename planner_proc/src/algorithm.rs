//! Algorithm 1 of the paper as an explicit state machine, in image pixels. It asks perception
//! one query per state of the cable ([`Algorithm::query`]), decides from the answer
//! ([`Algorithm::decide`]) and learns the arm's outcome ([`Algorithm::completed`]). No IPC and no
//! clock: the planner process, the lock-step evaluation and the unit tests drive the same code.
//!
//! ```text
//! Reidemeister move (left, right)
//! while not Eq. 4:                      Termination
//!     while Eq. 5: Wedged Recovery      Wedge, WedgeRetreat(side)      (SPiDERMan)
//!     if Eq. 3: Re-Pose (Rotation)      PoorActions                    (SPiDERMan)
//!     if Eq. 6: Re-Pose (Translation)   LeavingWorkspace               (SPiDERMan)
//!     Node Deletion                     NodeDeletion
//! ```
//! One answer can pass several checks (Termination, Wedge, PoorActions, LeavingWorkspace,
//! NodeDeletion) until one of them acts; after every motion the next answer is about a new frame.

use bus::messages::{
    ArmSide, DensityComparison, DensityResult, ImageRef, KeypointKind, PerceptionResponse,
    PixelPoint, PrimitiveKind,
};
use stack_config::{LokiTakes, Policy, PullFrom};

/// What a policy of Sec. VI-A uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PolicyFlags {
    /// LOKI's offsets and angles for every grasp; without: analytic angles, no offsets.
    pub loki: bool,
    /// SPiDERMan's recovery primitives (Eq. 3, 5, 6); every policy terminates by Eq. 4.
    pub spiderman: bool,
}

impl From<Policy> for PolicyFlags {
    fn from(p: Policy) -> Self {
        match p {
            Policy::H => Self {
                loki: false,
                spiderman: false,
            },
            Policy::HL => Self {
                loki: true,
                spiderman: false,
            },
            Policy::HS => Self {
                loki: false,
                spiderman: true,
            },
            Policy::HLS => Self {
                loki: true,
                spiderman: true,
            },
        }
    }
}

/// The fixed points and distances of the workspace, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    pub w_l: PixelPoint,
    pub w_c: PixelPoint,
    pub w_r: PixelPoint,
    /// |n|, the Node Deletion pull.
    pub pull_distance_px: f32,
    /// The longest LOKI offset taken (a longer one leaves H's grasp). 60 px takes every one:
    /// limiting it did not help on the development seeds (README, step 3's table).
    pub loki_max_offset_px: f32,
    /// What a taken LOKI refinement gives the grasp: its offset, its angle, or both (the paper).
    pub loki_takes: LokiTakes,
    /// Whether the Node Deletion pulls away from the hold grasp as taken, or along HULK's
    /// hold-to-pull keypoints.
    pub pull_from: PullFrom,
    /// Eq. 4 looks back this many Node Deletions (the paper's 5).
    pub progress_horizon: u32,
    pub max_actions: u32,
}

/// Where in Algorithm 1 the next decision starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cursor {
    Reidemeister,
    Termination,
    Wedge,
    /// The second step of a Wedged Recovery of the given arm.
    WedgeRetreat(ArmSide),
    PoorActions,
    LeavingWorkspace,
    NodeDeletion,
    Finished,
}

impl Cursor {
    pub fn name(&self) -> String {
        match self {
            Cursor::WedgeRetreat(side) => format!("WedgeRetreat({side:?})"),
            other => format!("{other:?}"),
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "Reidemeister" => Cursor::Reidemeister,
            "Termination" => Cursor::Termination,
            "Wedge" => Cursor::Wedge,
            "WedgeRetreat(Left)" => Cursor::WedgeRetreat(ArmSide::Left),
            "WedgeRetreat(Right)" => Cursor::WedgeRetreat(ArmSide::Right),
            "PoorActions" => Cursor::PoorActions,
            "LeavingWorkspace" => Cursor::LeavingWorkspace,
            "NodeDeletion" => Cursor::NodeDeletion,
            "Finished" => Cursor::Finished,
            _ => return None,
        })
    }
}

/// One arm's action of Eq. 2 in image pixels: grasp at `grasp` with the jaws closing along
/// `angle_deg`, move by `move_px`, turn by `rotate_deg`; `grasp` false moves without closing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelAction {
    pub grasp_px: PixelPoint,
    pub angle_deg: f32,
    pub move_px: [f32; 2],
    pub rotate_deg: f32,
    pub grasp: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    Act {
        primitive: PrimitiveKind,
        /// Indexed by [`ArmSide`] code; None leaves that arm at home.
        arms: [Option<PixelAction>; 2],
        /// Which check chose it, for the journal and the console.
        reason: String,
    },
    Finish {
        reason: EndReason,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndReason {
    /// Eq. 4, second term: I_ref is denser than I_t'.
    Untangled,
    /// Eq. 4, first term: I_t' is as dense as I_{t'-horizon}.
    NoProgress,
    ActionCap,
    /// A grasp the planner had to refuse: outside the reachable workspace, and Re-Posing (or
    /// the policy) could not bring the cable back.
    OutOfReach,
}

impl EndReason {
    pub fn describe(&self) -> &'static str {
        match self {
            EndReason::Untangled => "untangled (Eq. 4: I_ref is denser than I_t')",
            EndReason::NoProgress => "no progress (Eq. 4: I_t' is as dense as I_t'-5)",
            EndReason::ActionCap => "action cap reached",
            EndReason::OutOfReach => "cable out of reach (a grasp outside the workspace)",
        }
    }
}

/// What to ask perception for the next decision.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct QueryPlan {
    pub refine_mask: u32,
    pub comparisons: Vec<DensityComparison>,
    /// Store this frame as keyframe t'.
    pub store_keyframe: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecideError {
    #[error("perception answered status {0}, not Ok")]
    NotOk(u32),
    #[error("perception did not return the density comparison {0} asked for")]
    MissingComparison(String),
    #[error("{0} is not finite")]
    NotFinite(&'static str),
    #[error("the episode is finished")]
    Finished,
}

fn current() -> ImageRef {
    ImageRef::current()
}
fn keyframe(t: u32) -> ImageRef {
    ImageRef::keyframe(t)
}
fn reference() -> ImageRef {
    ImageRef::reference()
}
fn compare(first: ImageRef, second: ImageRef) -> DensityComparison {
    DensityComparison { first, second }
}
fn bit(kind: KeypointKind) -> u32 {
    1 << kind.code()
}

/// The state of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Algorithm {
    pub flags: PolicyFlags,
    pub workspace: Workspace,
    pub cursor: Cursor,
    /// Node Deletions completed.
    pub t_prime: u32,
    /// SPiDERMan scores of I_0 .. I_t', index t' (what the planner sends back as keyframes).
    pub keyframe_scores: Vec<f32>,
    pub actions: u32,
    pub node_deletions: u32,
    pub recoveries: u32,
    /// The primitive decided and not yet completed, with the cursor it leads to.
    pending: Option<(PrimitiveKind, Cursor)>,
    /// Grasps refused as outside the workspace since the last completed primitive.
    refusals: u32,
    /// The next Eq. 6 check re-poses whatever the distance says (after a refused grasp).
    force_repose: bool,
    /// Where the last decision started (cursor and `force_repose`): where a primitive the
    /// arm refused untried is decided again from.
    decided_from: (Cursor, bool),
    /// Why the episode ended, once it has.
    pub end: Option<EndReason>,
}

impl Algorithm {
    pub fn new(flags: PolicyFlags, workspace: Workspace) -> Self {
        Self {
            flags,
            workspace,
            cursor: Cursor::Reidemeister,
            t_prime: 0,
            keyframe_scores: Vec::new(),
            actions: 0,
            node_deletions: 0,
            recoveries: 0,
            pending: None,
            refusals: 0,
            force_repose: false,
            decided_from: (Cursor::Reidemeister, false),
            end: None,
        }
    }

    /// Rebuilds the state a journal recorded after a completed step.
    #[allow(clippy::too_many_arguments)]
    pub fn resume(
        flags: PolicyFlags,
        workspace: Workspace,
        cursor: Cursor,
        t_prime: u32,
        keyframe_scores: Vec<f32>,
        actions: u32,
        node_deletions: u32,
        recoveries: u32,
    ) -> Self {
        Self {
            flags,
            workspace,
            cursor,
            t_prime,
            keyframe_scores,
            actions,
            node_deletions,
            recoveries,
            pending: None,
            refusals: 0,
            force_repose: false,
            decided_from: (cursor, false),
            end: None,
        }
    }

    /// I_t' is stored at the first query after the Reidemeister move and after each Node
    /// Deletion (the Termination check), whenever it is not stored yet (a failed move changes
    /// nothing). When the Reidemeister move itself was refused, the first query after the
    /// refusal is I_0 (the re-pose's, not a Termination check): without it the next keyframe
    /// would be filed as I_0 and every later one labelled one too low.
    fn keyframe_due(&self) -> bool {
        self.keyframe_scores.len() <= self.t_prime as usize
            && !matches!(self.cursor, Cursor::Reidemeister | Cursor::Finished)
    }

    pub fn is_finished(&self) -> bool {
        self.cursor == Cursor::Finished
    }

    /// The query for the current state of the cable.
    pub fn query(&self) -> QueryPlan {
        let loki = self.flags.loki;
        let s = self.flags.spiderman;
        let mut plan = QueryPlan::default();
        let contour_points =
            bit(KeypointKind::Centre) | bit(KeypointKind::FarLeft) | bit(KeypointKind::FarRight);
        match self.cursor {
            Cursor::Reidemeister => {
                if loki {
                    plan.refine_mask = bit(KeypointKind::Left) | bit(KeypointKind::Right);
                }
            }
            Cursor::WedgeRetreat(side) => {
                if loki {
                    // The arm that was not wedged holds the far point on its own side.
                    plan.refine_mask = match side {
                        ArmSide::Left => bit(KeypointKind::FarRight),
                        ArmSide::Right => bit(KeypointKind::FarLeft),
                    };
                }
            }
            Cursor::Finished => {}
            cursor => {
                if loki {
                    plan.refine_mask = bit(KeypointKind::Pull) | bit(KeypointKind::Hold);
                    if s {
                        plan.refine_mask |= contour_points;
                    }
                }
                if cursor == Cursor::Termination {
                    let t = self.t_prime;
                    // Eq. 4: d(I_ref, I_t') and, once there are enough, d(I_t', I_t'-5).
                    plan.comparisons.push(compare(reference(), current()));
                    if t >= self.workspace.progress_horizon {
                        plan.comparisons.push(compare(
                            current(),
                            keyframe(t - self.workspace.progress_horizon),
                        ));
                    }
                    // Eq. 3: d(I_t', I_t'-1) and d(I_t'-1, I_t'-2).
                    if s && t >= 2 {
                        plan.comparisons.push(compare(current(), keyframe(t - 1)));
                        plan.comparisons
                            .push(compare(keyframe(t - 1), keyframe(t - 2)));
                    }
                }
            }
        }
        if self.keyframe_due() {
            plan.store_keyframe = Some(self.t_prime);
        }
        plan
    }

    /// Decides the next primitive (or the end) from perception's answer to [`Self::query`].
    pub fn decide(&mut self, answer: &PerceptionResponse) -> Result<Decision, DecideError> {
        if answer.status != 0 {
            return Err(DecideError::NotOk(answer.status));
        }
        if self.is_finished() {
            return Err(DecideError::Finished);
        }
        for k in &answer.keypoints {
            if !k.point.is_finite() {
                return Err(DecideError::NotFinite("a HULK keypoint"));
            }
        }
        self.store_keyframe(answer)?;
        // The last guard, whatever the loop is doing (recoveries included).
        if self.actions >= self.workspace.max_actions {
            return Ok(self.finish(EndReason::ActionCap));
        }
        self.decided_from = (self.cursor, self.force_repose);
        loop {
            match self.cursor {
                Cursor::Reidemeister => {
                    let left = self.grasp_at(answer, KeypointKind::Left);
                    let right = self.grasp_at(answer, KeypointKind::Right);
                    let w = self.workspace;
                    let arms = [
                        Some(PixelAction {
                            move_px: [w.w_l.x - left.0.x, w.w_l.y - left.0.y],
                            ..grasp(left)
                        }),
                        Some(PixelAction {
                            move_px: [w.w_r.x - right.0.x, w.w_r.y - right.0.y],
                            ..grasp(right)
                        }),
                    ];
                    return Ok(self.act(
                        PrimitiveKind::Reidemeister,
                        arms,
                        Cursor::Termination,
                        "initial Reidemeister move: ends to w_l and w_r".into(),
                    ));
                }
                Cursor::Termination => {
                    let t = self.t_prime;
                    if density(answer, compare(reference(), current()))? {
                        return Ok(self.finish(EndReason::Untangled));
                    }
                    let h = self.workspace.progress_horizon;
                    if t >= h && density(answer, compare(current(), keyframe(t - h)))? {
                        return Ok(self.finish(EndReason::NoProgress));
                    }
                    if self.actions >= self.workspace.max_actions {
                        return Ok(self.finish(EndReason::ActionCap));
                    }
                    self.cursor = Cursor::Wedge;
                }
                Cursor::Wedge => {
                    let c = &answer.contour;
                    if self.flags.spiderman
                        && c.found == 1
                        && (c.wedged_left == 1 || c.wedged_right == 1)
                    {
                        if self.actions >= self.workspace.max_actions {
                            return Ok(self.finish(EndReason::ActionCap));
                        }
                        // Sec. V-B: the wedged arm carries the stuck cable from its home to
                        // w_c and lets go.
                        let side = if c.wedged_left == 1 {
                            ArmSide::Left
                        } else {
                            ArmSide::Right
                        };
                        let (home, dist) = match side {
                            ArmSide::Left => (self.workspace.w_l, c.dist_gripper_left_px),
                            ArmSide::Right => (self.workspace.w_r, c.dist_gripper_right_px),
                        };
                        let w_c = self.workspace.w_c;
                        let mut arms = [None, None];
                        arms[side.code() as usize] = Some(PixelAction {
                            grasp_px: home,
                            angle_deg: 0.0,
                            move_px: [w_c.x - home.x, w_c.y - home.y],
                            rotate_deg: 0.0,
                            grasp: true,
                        });
                        return Ok(self.act(
                            PrimitiveKind::WedgedRecoveryRelease,
                            arms,
                            Cursor::WedgeRetreat(side),
                            format!("Eq. 5: cable wedged in the {side:?} gripper (p_c {dist:.0} px from its jaws)"),
                        ));
                    }
                    self.cursor = Cursor::PoorActions;
                }
                Cursor::WedgeRetreat(side) => {
                    let c = &answer.contour;
                    let (far_kind, far, axis, home) = match side {
                        ArmSide::Left => {
                            (KeypointKind::FarRight, c.far_right, 2, self.workspace.w_l)
                        }
                        ArmSide::Right => {
                            (KeypointKind::FarLeft, c.far_left, 1, self.workspace.w_r)
                        }
                    };
                    let other = match side {
                        ArmSide::Left => ArmSide::Right,
                        ArmSide::Right => ArmSide::Left,
                    };
                    let w_c = self.workspace.w_c;
                    let mut arms = [None, None];
                    if c.found == 1 {
                        let hold = self.grasp_at_point(
                            answer,
                            far_kind,
                            far,
                            across_contour(answer, axis),
                        );
                        arms[other.code() as usize] = Some(grasp(hold));
                    }
                    arms[side.code() as usize] = Some(PixelAction {
                        grasp_px: w_c,
                        angle_deg: 0.0,
                        move_px: [home.x - w_c.x, home.y - w_c.y],
                        rotate_deg: 0.0,
                        grasp: false,
                    });
                    return Ok(self.act(
                        PrimitiveKind::WedgedRecoveryRetreat,
                        arms,
                        Cursor::Wedge,
                        format!("Wedged Recovery, step 2: {other:?} arm holds the far point, {side:?} arm returns home"),
                    ));
                }
                Cursor::PoorActions => {
                    let t = self.t_prime;
                    if self.flags.spiderman
                        && t >= 2
                        && density(answer, compare(current(), keyframe(t - 1)))?
                        && density(answer, compare(keyframe(t - 1), keyframe(t - 2)))?
                        && answer.contour.found == 1
                    {
                        return Ok(self.repose(answer, true));
                    }
                    self.cursor = Cursor::LeavingWorkspace;
                }
                Cursor::LeavingWorkspace => {
                    let leaving = answer.contour.leaving_workspace == 1 || self.force_repose;
                    if self.flags.spiderman && answer.contour.found == 1 && leaving {
                        self.force_repose = false;
                        return Ok(self.repose(answer, false));
                    }
                    self.cursor = Cursor::NodeDeletion;
                }
                Cursor::NodeDeletion => {
                    let coarse_pull = answer.keypoints[KeypointKind::Pull.code() as usize].point;
                    let coarse_hold = answer.keypoints[KeypointKind::Hold.code() as usize].point;
                    // Sec. IV-B: analytic angles along the pull-hold direction and across it,
                    // where LOKI does not refine (H, or a refinement not taken).
                    let along = (coarse_pull.y - coarse_hold.y)
                        .atan2(coarse_pull.x - coarse_hold.x)
                        .to_degrees();
                    let (pull_px, pull_angle) =
                        self.grasp_at_point(answer, KeypointKind::Pull, coarse_pull, along);
                    let (hold_px, hold_angle) =
                        self.grasp_at_point(answer, KeypointKind::Hold, coarse_hold, along + 90.0);
                    let away = match self.workspace.pull_from {
                        PullFrom::Grasps => [pull_px.x - hold_px.x, pull_px.y - hold_px.y],
                        PullFrom::Keypoints => {
                            [coarse_pull.x - coarse_hold.x, coarse_pull.y - coarse_hold.y]
                        }
                    };
                    let len = away[0].hypot(away[1]).max(1e-3);
                    let n = self.workspace.pull_distance_px;
                    let arms = [
                        Some(PixelAction {
                            grasp_px: pull_px,
                            angle_deg: pull_angle,
                            move_px: [away[0] / len * n, away[1] / len * n],
                            rotate_deg: 0.0,
                            grasp: true,
                        }),
                        Some(PixelAction {
                            grasp_px: hold_px,
                            angle_deg: hold_angle,
                            move_px: [0.0, 0.0],
                            rotate_deg: 0.0,
                            grasp: true,
                        }),
                    ];
                    return Ok(self.act(
                        PrimitiveKind::NodeDeletion,
                        arms,
                        Cursor::Termination,
                        format!(
                            "Node Deletion {}: pull away from hold by {n:.0} px",
                            self.t_prime + 1
                        ),
                    ));
                }
                Cursor::Finished => return Err(DecideError::Finished),
            }
        }
    }

    /// Keeps the score of I_t' that [`Self::query`] asked perception to store, under index t'.
    fn store_keyframe(&mut self, answer: &PerceptionResponse) -> Result<(), DecideError> {
        if !self.keyframe_due() {
            return Ok(());
        }
        let score = answer.descriptor.values[0];
        if !score.is_finite() || answer.descriptor.valid != 1 {
            return Err(DecideError::NotFinite("the keyframe descriptor"));
        }
        self.keyframe_scores.truncate(self.t_prime as usize);
        self.keyframe_scores.push(score);
        Ok(())
    }

    /// The arm finished the decided primitive (`done`), or failed it.
    pub fn completed(&mut self, done: bool) {
        let Some((primitive, next)) = self.pending.take() else {
            return;
        };
        if !done {
            // A failed primitive changed the cable in unknown ways: look again from the top.
            self.cursor = Cursor::Termination;
            return;
        }
        self.cursor = next;
        match primitive {
            PrimitiveKind::Reidemeister => {
                self.refusals = 0;
            }
            PrimitiveKind::NodeDeletion => {
                self.refusals = 0;
                self.t_prime += 1;
                self.node_deletions += 1;
            }
            PrimitiveKind::RePoseRotation
            | PrimitiveKind::RePoseTranslation
            | PrimitiveKind::WedgedRecoveryRelease
            | PrimitiveKind::WedgedRecoveryRetreat => self.recoveries += 1,
            _ => {}
        }
    }

    /// The arm refused the decided primitive before trying it: it held a latched fault. The
    /// decision is taken back: not counted as an action, and decided again, from where it
    /// started, on the next answer (after the arm's recovery; the cable has not moved).
    pub fn not_attempted(&mut self) {
        if self.pending.take().is_some() {
            self.actions = self.actions.saturating_sub(1);
            (self.cursor, self.force_repose) = self.decided_from;
        }
    }

    /// The planner refused the decided primitive: a grasp outside the reachable workspace.
    /// With SPiDERMan the cable is re-posed to w_c first (once); otherwise, or when that did not
    /// help, the episode ends (the paper's failure mode E).
    pub fn refused_outside(&mut self) {
        self.pending = None;
        self.refusals += 1;
        if self.flags.spiderman && self.refusals == 1 {
            self.force_repose = true;
            self.cursor = Cursor::LeavingWorkspace;
        } else {
            self.finish(EndReason::OutOfReach);
        }
    }

    /// The cursor the pending primitive leads to when done (for the journal's `after` state).
    pub fn pending_next(&self) -> Option<Cursor> {
        self.pending.map(|(_, c)| c)
    }

    fn act(
        &mut self,
        primitive: PrimitiveKind,
        arms: [Option<PixelAction>; 2],
        next: Cursor,
        reason: String,
    ) -> Decision {
        self.actions += 1;
        self.pending = Some((primitive, next));
        Decision::Act {
            primitive,
            arms,
            reason,
        }
    }

    fn finish(&mut self, reason: EndReason) -> Decision {
        self.cursor = Cursor::Finished;
        self.end = Some(reason);
        Decision::Finish { reason }
    }

    /// Re-Posing (Sec. V-B): the right arm grasps the cable at p_c, carries it to w_c and,
    /// after two poor actions (Eq. 3), turns it by 180 degrees.
    fn repose(&mut self, answer: &PerceptionResponse, rotate: bool) -> Decision {
        let c = &answer.contour;
        let centre = self.grasp_at_point(
            answer,
            KeypointKind::Centre,
            c.centre,
            across_contour(answer, 0),
        );
        let w_c = self.workspace.w_c;
        let arms = [
            None,
            Some(PixelAction {
                move_px: [w_c.x - centre.0.x, w_c.y - centre.0.y],
                rotate_deg: if rotate { 180.0 } else { 0.0 },
                ..grasp(centre)
            }),
        ];
        if rotate {
            self.act(
                PrimitiveKind::RePoseRotation,
                arms,
                Cursor::LeavingWorkspace,
                "Eq. 3: two poor actions in a row; Re-Pose (Rotation) at p_c".into(),
            )
        } else {
            self.act(
                PrimitiveKind::RePoseTranslation,
                arms,
                Cursor::NodeDeletion,
                format!(
                    "Eq. 6: cable leaving the workspace (p_c {:.0} px from w_c); Re-Pose (Translation)",
                    c.dist_workspace_centre_px
                ),
            )
        }
    }

    /// A HULK keypoint as a grasp: LOKI's refined point and angle under H+L / H+L+S, else the
    /// coarse point with the analytic angle (the endpoints' principal axis for the
    /// Reidemeister move; callers replace it where the paper defines another).
    fn grasp_at(&self, answer: &PerceptionResponse, kind: KeypointKind) -> (PixelPoint, f32) {
        let k = &answer.keypoints[kind.code() as usize];
        let analytic = if k.axis_valid == 1 {
            k.axis_deg + 90.0
        } else {
            0.0
        };
        self.grasp_at_point(answer, kind, k.point, analytic)
    }

    fn grasp_at_point(
        &self,
        answer: &PerceptionResponse,
        kind: KeypointKind,
        point: PixelPoint,
        analytic_deg: f32,
    ) -> (PixelPoint, f32) {
        if self.flags.loki
            && let Some(r) = answer.refinements.iter().find(|r| r.kind == kind.code())
            && r.offset.is_finite()
            && r.angle_deg.is_finite()
            && loki_offset_is_local(r.offset, self.workspace.loki_max_offset_px)
        {
            let takes = self.workspace.loki_takes;
            let refined = PixelPoint::new(point.x + r.offset.x, point.y + r.offset.y);
            return match takes {
                LokiTakes::Both => (refined, r.angle_deg),
                LokiTakes::Offset => (refined, analytic_deg),
                LokiTakes::Angle => (point, r.angle_deg),
            };
        }
        (point, analytic_deg)
    }
}

/// Whether a LOKI offset refines HULK's point rather than moving it: a crop around a crossing
/// shows two strands, and an offset longer than `max_px` may have taken the grasp to the other
/// one (the hypothesis this limit tests; README, step 3's table).
fn loki_offset_is_local(offset: PixelPoint, max_px: f32) -> bool {
    offset.x.hypot(offset.y) <= max_px
}

/// The analytic grasp angle at contour point `i` (0 p_c, 1 far-left, 2 far-right): across the
/// cable's principal axis there, 0 when unknown.
fn across_contour(answer: &PerceptionResponse, i: usize) -> f32 {
    let c = &answer.contour;
    if c.axis_valid & (1 << i) != 0 {
        c.axis_deg[i] + 90.0
    } else {
        0.0
    }
}

fn grasp((point, angle): (PixelPoint, f32)) -> PixelAction {
    PixelAction {
        grasp_px: point,
        angle_deg: angle,
        move_px: [0.0, 0.0],
        rotate_deg: 0.0,
        grasp: true,
    }
}

/// The decision of the comparison `c` in the answer.
fn density(answer: &PerceptionResponse, c: DensityComparison) -> Result<bool, DecideError> {
    answer
        .density
        .iter()
        .find(|d: &&DensityResult| d.comparison == c)
        .map(|d| d.first_denser == 1)
        .ok_or_else(|| DecideError::MissingComparison(format!("{c:?}")))
}
