//! Planner <-> perception queries: one request/response pair per step of Algorithm 1.

use iceoryx2::prelude::*;

use super::{PixelPoint, wire_enum};
use crate::fixed::{FixedStr, FixedVec};

/// Most LOKI refinements one query can ask for (the four HULK keypoints plus the contour points).
pub const MAX_REFINEMENTS: usize = 8;
/// Most density comparisons in one query (Eq. 3 needs 2, Eq. 4 needs 2).
pub const MAX_DENSITY_COMPARISONS: usize = 6;
/// Keyframe descriptors a query may carry (I_{t'}, I_{t'-1}, I_{t'-2}, I_{t'-5}, spare).
pub const MAX_KEYFRAMES: usize = 8;
/// Length of the per-image density descriptor of the siamese SPiDERMan model.
pub const DENSITY_DESCRIPTOR_LEN: usize = 16;

wire_enum! {
    /// The points perception can name; the first four are HULK's heatmaps (Sec. IV-B), the
    /// last three come from the contour analysis (Sec. V-B).
    KeypointKind, "keypoint" {
        Left = 0,
        Right = 1,
        Pull = 2,
        Hold = 3,
        /// p_c, the cable centre projected onto the contour.
        Centre = 4,
        /// The contour point nearest w_l.
        FarLeft = 5,
        /// The contour point nearest w_r.
        FarRight = 6,
    }
}

wire_enum! {
    /// Which frame a query is about.
    FrameSelectorKind, "frame selector" {
        /// The newest frame captured strictly after `value` (CLOCK_MONOTONIC ns).
        NewestAfterTime = 1,
        /// The newest frame with a sequence number strictly greater than `value`.
        NewestAfterSeq = 2,
    }
}

wire_enum! {
    /// One side of a density comparison.
    ImageRefKind, "image reference" {
        /// The frame this query is about (I_t').
        Current = 1,
        /// A stored keyframe, by its Node Deletion count t'.
        Keyframe = 2,
        /// I_ref: a knot-free cable with a single crossing.
        Reference = 3,
    }
}

wire_enum! {
    /// Outcome of a query.
    PerceptionStatus, "perception status" {
        Ok = 0,
        /// No frame matching the selector arrived in time (a dead camera shows as this).
        NoFrame = 1,
        StaleFrame = 2,
        BadFrame = 3,
        /// A model gave NaN or infinite output.
        ModelOutputInvalid = 4,
        /// A comparison named a keyframe that is neither stored nor carried by the request.
        UnknownKeyframe = 5,
        BadRequest = 6,
        InternalError = 7,
        /// The frame shows nothing to act on: no cable contour, a scene the contour analysis
        /// cannot read as a cable on a dark table, or no endpoint HULK is confident of. The
        /// answer still carries the keypoints and the contour, for the journal.
        NoCable = 8,
        /// The stack spans two PCs and the perception PC did not answer in time: the link
        /// between them, or its gateway or perception_proc, is down. Asking again is right.
        Unreachable = 9,
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct FrameSelector {
    /// A [`FrameSelectorKind`] code.
    pub kind: u32,
    pub value: u64,
}

impl FrameSelector {
    /// Whether `frame` is one the selector asks for; Err: its kind is no selector's.
    pub fn admits(&self, frame: &crate::messages::Frame) -> Result<bool, String> {
        match FrameSelectorKind::try_from(self.kind) {
            Ok(FrameSelectorKind::NewestAfterTime) => Ok(frame.capture_time_ns > self.value),
            Ok(FrameSelectorKind::NewestAfterSeq) => Ok(frame.seq > self.value),
            Err(e) => Err(e.to_string()),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ImageRef {
    /// An [`ImageRefKind`] code.
    pub kind: u32,
    /// t' of the keyframe when `kind` is Keyframe.
    pub keyframe: u32,
}

impl ImageRef {
    /// The frame the request is answered on.
    pub fn current() -> Self {
        Self::of(ImageRefKind::Current, 0)
    }

    /// The keyframe of step `t`.
    pub fn keyframe(t: u32) -> Self {
        Self::of(ImageRefKind::Keyframe, t)
    }

    /// The untangled reference image (Eq. 4's I_ref).
    pub fn reference() -> Self {
        Self::of(ImageRefKind::Reference, 0)
    }

    fn of(kind: ImageRefKind, keyframe: u32) -> Self {
        Self {
            kind: kind.code(),
            keyframe,
        }
    }
}

/// d(first, second): is `first` denser than `second`?
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct DensityComparison {
    pub first: ImageRef,
    pub second: ImageRef,
}

/// The density model's summary of one image, cached so a comparison against a past frame needs
/// no past pixels; the planner keeps the descriptors of its keyframes and sends them back, so a
/// restarted perception process rebuilds its keyframe store from the next request.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct DensityDescriptor {
    /// t' of this keyframe.
    pub keyframe: u32,
    /// 1 when `values` hold a descriptor.
    pub valid: u32,
    pub frame_seq: u64,
    pub values: [f32; DENSITY_DESCRIPTOR_LEN],
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PerceptionRequest {
    pub request_id: u64,
    pub episode_id: u64,
    pub sent_ns: u64,
    pub frame: FrameSelector,
    /// Wait at most this long for a matching frame.
    pub frame_wait_ms: u32,
    /// Bit i set: refine [`KeypointKind`] code i with LOKI.
    pub refine_mask: u32,
    pub comparisons: FixedVec<DensityComparison, MAX_DENSITY_COMPARISONS>,
    /// 1: store this frame as keyframe `store_as_keyframe`.
    pub store_keyframe: u32,
    pub store_as_keyframe: u32,
    /// Descriptors of the keyframes the planner holds (see [`DensityDescriptor`]).
    pub known_keyframes: FixedVec<DensityDescriptor, MAX_KEYFRAMES>,
    /// Gripper jaw pixels g_l, g_r at the home poses, for the wedge test of Eq. 5.
    pub gripper_left_px: PixelPoint,
    pub gripper_right_px: PixelPoint,
}

impl PerceptionRequest {
    pub fn wants_refinement(&self, kind: KeypointKind) -> bool {
        self.refine_mask & (1 << kind.code()) != 0
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Keypoint {
    pub point: PixelPoint,
    /// Heatmap peak value, 0..1.
    pub confidence: f32,
    /// Orientation of the cable around the point, degrees in [0, 180): the first principal
    /// axis of the thresholded cable pixels in the crop around it (the analytic grasp planning
    /// of the policies without LOKI grasps across it). Meaningful when `axis_valid` is 1.
    pub axis_deg: f32,
    pub axis_valid: u32,
}

/// LOKI's answer for one keypoint (Sec. V-A): the refined point p + p_off and the grasp angle.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Refinement {
    /// A [`KeypointKind`] code.
    pub kind: u32,
    pub coarse: PixelPoint,
    /// p_off in frame pixels (already scaled by gamma = 60/200).
    pub offset: PixelPoint,
    /// Grasp angle about the table normal, degrees in [0, 180).
    pub angle_deg: f32,
    pub confidence: f32,
}

/// The contour analysis of Sec. V-B and the checks of Eq. 5 and Eq. 6.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ContourAnalysis {
    /// 1 when a cable contour passed the area filter.
    pub found: u32,
    pub area_px: f32,
    /// Pixels of the whole frame above the threshold (before the closing): a cable covers a
    /// small part of the frame; a bright scene (a test pattern, a lit table) covers much more.
    pub bright_px: u32,
    pub centre: PixelPoint,
    pub far_left: PixelPoint,
    pub far_right: PixelPoint,
    /// ||p_c - g_l|| and ||p_c - g_r||.
    pub dist_gripper_left_px: f32,
    pub dist_gripper_right_px: f32,
    /// ||p_c - w_c||.
    pub dist_workspace_centre_px: f32,
    /// Eq. 5, per side.
    pub wedged_left: u32,
    pub wedged_right: u32,
    /// Eq. 6.
    pub leaving_workspace: u32,
    /// Cable orientation (see [`Keypoint::axis_deg`]) at centre, far_left, far_right.
    pub axis_deg: [f32; 3],
    /// Bit i set: `axis_deg[i]` is meaningful.
    pub axis_valid: u32,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct DensityResult {
    pub comparison: DensityComparison,
    /// d(first, second) as a probability that `first` is denser.
    pub probability_first_denser: f32,
    /// The decision at the 0.5 threshold.
    pub first_denser: u32,
}

wire_enum! {
    /// Stages whose time is budgeted.
    Stage, "stage" {
        Hulk = 0,
        Loki = 1,
        Density = 2,
        Contour = 3,
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct StageTimings {
    /// Nanoseconds per [`Stage`] code; 0 when the stage did not run.
    pub stage_ns: [u64; 4],
    /// Frame capture to answer sent.
    pub total_ns: u64,
    /// Bit i set: stage i ran over its budget.
    pub over_budget_mask: u32,
}

impl StageTimings {
    pub fn over_budget(&self, stage: Stage) -> bool {
        self.over_budget_mask & (1 << stage.code()) != 0
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PerceptionResponse {
    pub request_id: u64,
    /// A [`PerceptionStatus`] code.
    pub status: u32,
    /// What went wrong, for a person, when status is not Ok.
    pub error: FixedStr<128>,
    pub frame_seq: u64,
    pub frame_capture_ns: u64,
    /// HULK's four keypoints, indexed by [`KeypointKind`] code 0..4.
    pub keypoints: [Keypoint; 4],
    pub refinements: FixedVec<Refinement, MAX_REFINEMENTS>,
    pub contour: ContourAnalysis,
    pub density: FixedVec<DensityResult, MAX_DENSITY_COMPARISONS>,
    /// This frame's descriptor; the planner keeps it when it stored this frame as a keyframe.
    pub descriptor: DensityDescriptor,
    pub timings: StageTimings,
}

impl PerceptionResponse {
    /// The answer that refuses query `request_id`, with the reason for a person.
    pub fn refusal(request_id: u64, status: PerceptionStatus, why: &str) -> Self {
        Self {
            request_id,
            status: status.code(),
            error: FixedStr::truncated(why),
            ..Default::default()
        }
    }
}

/// A query perception answered, as it tells the recorder: what was asked and what it said.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PerceptionAnswer {
    pub request: PerceptionRequest,
    pub response: PerceptionResponse,
    /// When the answer was sent (CLOCK_MONOTONIC ns).
    pub answered_ns: u64,
}
