//! Primitive execution: an `ArmCommand` (Eq. 2 for each arm, table coordinates) becomes one plan
//! of time-synchronised joint-space segments for both arms, through Cartesian waypoints solved
//! by inverse kinematics.
//!
//! Each active arm goes through the same nine phases, so both arms move in step:
//! above the grasp point (open) -> down the tilted approach to the grasp point -> close the jaw
//! (if `grasp` = 1) -> lift -> translate by (dx, dy) and turn by dtheta -> lower -> open ->
//! back up the approach -> home. A holding arm (dx = dy = dtheta = 0) stays at its grasp point
//! instead of lifting and moving. An arm that is not active goes (or stays) home.

use bus::messages::{ArmAction, ArmCommand, ArmSide, CommandRejection, PrimitiveKind, TableBounds};
use dvrk::kinematics::{KinematicsError, Workcell, WorkcellGeometry};
use nalgebra::{Isometry3, Translation3, Vector3};
use stack_config::ArmConfig;

use crate::trajectory::{DualPose, Segment};

pub const MAX_SEGMENTS: usize = 12;

/// Share of the primitive's duration given to each phase.
const PHASE_SHARE: [f64; 9] = [0.22, 0.10, 0.08, 0.10, 0.20, 0.08, 0.07, 0.05, 0.10];
const PHASE_NAMES: [&str; 9] = [
    "above the grasp point",
    "grasp point",
    "jaw closed",
    "lifted",
    "moved",
    "lowered",
    "released",
    "retreated",
    "home",
];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Rejected(#[from] CommandRejection),
    #[error("command {command_id}: {side:?} arm cannot reach its {waypoint} pose: {error}")]
    Unreachable {
        command_id: u64,
        side: ArmSide,
        waypoint: &'static str,
        error: KinematicsError,
    },
    #[error("command {command_id}: {primitive:?} is not a motion")]
    NotAMotion {
        command_id: u64,
        primitive: PrimitiveKind,
    },
}

/// A planned primitive: what the loop streams.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub command_id: u64,
    pub primitive: PrimitiveKind,
    pub segments: heapless::Vec<Segment, MAX_SEGMENTS>,
    /// Tool-tip positions (table frame, metres) of both arms at the end of each segment.
    pub waypoints: heapless::Vec<[[f64; 3]; 2], MAX_SEGMENTS>,
}

impl Plan {
    pub fn duration_s(&self) -> f64 {
        self.segments.iter().map(|s| s.duration_s).sum()
    }

    /// The pose at time `t` into the plan and the index of the segment it is in; past the end,
    /// the final pose and the segment count.
    pub fn at(&self, t: f64) -> Option<(DualPose, usize)> {
        let mut start = 0.0;
        for (i, seg) in self.segments.iter().enumerate() {
            if t < start + seg.duration_s {
                return Some((seg.at(t - start), i));
            }
            start += seg.duration_s;
        }
        self.segments.last().map(|s| (s.to, self.segments.len()))
    }
}

/// The geometry and timing the planner works with, from the configuration.
#[derive(Debug, Clone)]
pub struct PrimitivePlanner {
    pub workcell: Workcell,
    bounds: TableBounds,
    approach_distance: f64,
    grasp_height: f64,
    lift_height: f64,
    pub jaw_open: f64,
    pub jaw_closed: f64,
    durations: ArmConfig,
}

/// One arm's target in one phase.
#[derive(Debug, Clone, Copy)]
struct Target {
    pose: Isometry3<f64>,
    jaw: f64,
}

impl PrimitivePlanner {
    pub fn new(arm: &ArmConfig, bounds: TableBounds) -> Result<Self, KinematicsError> {
        Ok(Self {
            workcell: Workcell::new(&workcell_geometry(arm))?,
            bounds,
            approach_distance: arm.approach_distance_m,
            grasp_height: arm.grasp_height_m,
            lift_height: arm.lift_height_m,
            jaw_open: arm.jaw_open_deg.to_radians(),
            jaw_closed: arm.jaw_closed_deg.to_radians(),
            durations: arm.clone(),
        })
    }

    /// The pose both arms rest at.
    pub fn home(&self) -> DualPose {
        DualPose {
            joints: self.workcell.home_joints,
            jaws: [self.jaw_open; 2],
        }
    }

    fn duration_of(&self, kind: PrimitiveKind) -> f64 {
        let d = &self.durations;
        match kind {
            PrimitiveKind::Reidemeister => d.reidemeister_s,
            PrimitiveKind::NodeDeletion => d.node_deletion_s,
            PrimitiveKind::RePoseRotation | PrimitiveKind::RePoseTranslation => d.repose_s,
            PrimitiveKind::WedgedRecoveryRelease | PrimitiveKind::WedgedRecoveryRetreat => {
                d.wedged_recovery_s / 2.0
            }
            PrimitiveKind::Home | PrimitiveKind::Hold | PrimitiveKind::ResetFault => d.home_s,
        }
    }

    /// Plans `command` from the current pose `start`. Refuses invalid commands and any waypoint
    /// the kinematics cannot reach: then nothing moves.
    pub fn plan(&self, command: &ArmCommand, start: &DualPose) -> Result<Plan, PlanError> {
        let kind = command.validate(&self.bounds)?;
        let mut plan = Plan {
            command_id: command.command_id,
            primitive: kind,
            segments: heapless::Vec::new(),
            waypoints: heapless::Vec::new(),
        };
        let total = self.duration_of(kind);
        match kind {
            PrimitiveKind::Hold | PrimitiveKind::ResetFault => {
                return Err(PlanError::NotAMotion {
                    command_id: command.command_id,
                    primitive: kind,
                });
            }
            PrimitiveKind::Home => {
                let home = self.home();
                self.push(
                    &mut plan,
                    Segment::new(*start, home, total),
                    self.home_tips(),
                );
                return Ok(plan);
            }
            _ => {}
        }
        let phases: [[Target; 9]; 2] = [0, 1].map(|side| self.phases(side, &command.actions[side]));
        let mut current = *start;
        for (k, share) in PHASE_SHARE.iter().enumerate() {
            let mut next = current;
            let mut tips = [[0.0; 3]; 2];
            for (side, side_phases) in phases.iter().enumerate() {
                let target = side_phases[k];
                next.joints[side] = self
                    .workcell
                    .solve(side, &target.pose, &current.joints[side])
                    .map_err(|error| PlanError::Unreachable {
                        command_id: command.command_id,
                        side: if side == 0 {
                            ArmSide::Left
                        } else {
                            ArmSide::Right
                        },
                        waypoint: PHASE_NAMES[k],
                        error,
                    })?;
                next.jaws[side] = target.jaw;
                let t = target.pose.translation.vector;
                tips[side] = [t.x, t.y, t.z];
            }
            self.push(&mut plan, Segment::new(current, next, share * total), tips);
            current = next;
        }
        Ok(plan)
    }

    fn push(&self, plan: &mut Plan, segment: Segment, tips: [[f64; 3]; 2]) {
        // MAX_SEGMENTS exceeds the nine phases: these pushes cannot fail.
        let _ = plan.segments.push(segment);
        let _ = plan.waypoints.push(tips);
    }

    fn home_tips(&self) -> [[f64; 3]; 2] {
        self.workcell.home_poses.map(|p| {
            let t = p.translation.vector;
            [t.x, t.y, t.z]
        })
    }

    /// The nine phase targets of one arm.
    fn phases(&self, side: usize, a: &ArmAction) -> [Target; 9] {
        let open = self.jaw_open;
        let home = Target {
            pose: self.workcell.home_poses[side],
            jaw: open,
        };
        if a.active == 0 {
            return [home; 9];
        }
        let closed = if a.grasp == 1 { self.jaw_closed } else { open };
        let grasp = self
            .workcell
            .tool_pose(side, a.x_m, a.y_m, self.grasp_height, a.theta_rad);
        let back = |pose: &Isometry3<f64>| {
            let z = pose.rotation * Vector3::z();
            Isometry3::from_parts(
                Translation3::from(pose.translation.vector - self.approach_distance * z),
                pose.rotation,
            )
        };
        let holding = a.dx_m == 0.0 && a.dy_m == 0.0 && a.dtheta_rad == 0.0;
        let (lifted, moved, lowered) = if holding {
            (grasp, grasp, grasp)
        } else {
            let up = Vector3::new(0.0, 0.0, self.lift_height);
            let release = grasp.translation.vector + Vector3::new(a.dx_m, a.dy_m, 0.0);
            // The jaws turn by dtheta as seen from above while the tool keeps the lean of its
            // grasp, away from its RCM: turning the whole grasp pose about the table normal
            // would lean a tool turned half a turn towards its own RCM, beyond the wrist's
            // range from RCMs outside the camera's view. With dtheta = 0 this is the grasp's
            // own orientation (a pull does not twist the held cable).
            let turned = self
                .workcell
                .tool_pose(
                    side,
                    grasp.translation.x,
                    grasp.translation.y,
                    self.grasp_height,
                    a.theta_rad + a.dtheta_rad,
                )
                .rotation;
            (
                Isometry3::from_parts(
                    Translation3::from(grasp.translation.vector + up),
                    grasp.rotation,
                ),
                Isometry3::from_parts(Translation3::from(release + up), turned),
                Isometry3::from_parts(Translation3::from(release), turned),
            )
        };
        let t = |pose, jaw| Target { pose, jaw };
        [
            t(back(&grasp), open),
            t(grasp, open),
            t(grasp, closed),
            t(lifted, closed),
            t(moved, closed),
            t(lowered, closed),
            t(lowered, open),
            t(back(&lowered), open),
            home,
        ]
    }
}

/// The workcell's geometry from the `[arm]` configuration.
pub fn workcell_geometry(arm: &ArmConfig) -> WorkcellGeometry {
    WorkcellGeometry {
        rcm_m: arm.rcm_m,
        base_yaw_deg: arm.base_yaw_deg,
        home_m: arm.home_m,
        approach_tilt_deg: arm.approach_tilt_deg,
    }
}
