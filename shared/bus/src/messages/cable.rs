//! Ground truth of the simulated cable, published by the world process (simulation only; no
//! process but the simulated camera and the evaluation may read it).

use iceoryx2::prelude::*;

use crate::fixed::FixedVec;

/// Most simulated cable nodes (collision spheres) a state can hold.
pub const CABLE_MAX_NODES: usize = 256;

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CableNode {
    /// Table frame, metres.
    pub position: [f32; 3],
}

/// Where a simulated tool tip is, for the simulated camera (it draws the grippers in view).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct GripperPose {
    /// Tip (jaw pivot + jaw length) in the table frame, metres.
    pub tip: [f32; 3],
    /// Unit tool z axis: the direction the jaws point, from the wrist to the tip.
    pub approach: [f32; 3],
    /// Unit tool y axis: the direction the jaws open and close along.
    pub closing: [f32; 3],
    /// Opening angle between the jaws, radians (0 closed).
    pub jaw_angle_rad: f32,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CableState {
    pub seq: u64,
    /// Simulated time, ns since the episode started.
    pub sim_time_ns: u64,
    /// CLOCK_MONOTONIC ns when published.
    pub published_ns: u64,
    pub episode_id: u64,
    /// Seed of the episode: the simulated camera draws the scene's appearance from it.
    pub seed: u64,
    /// Cable radius, metres.
    pub radius_m: f32,
    /// Node index held by the left / right jaw, -1 for none.
    pub held_by: [i32; 2],
    /// 1 when a strand is caught between the jaws of that arm after opening.
    pub wedged: [u32; 2],
    /// Left and right tool tips.
    pub grippers: [GripperPose; 2],
    /// Ordered from the left end (index 0) to the right end.
    pub nodes: FixedVec<CableNode, CABLE_MAX_NODES>,
}
