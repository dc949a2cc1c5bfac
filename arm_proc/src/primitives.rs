//! Primitive execution: an `ArmCommand` (Eq. 2 for each arm, table coordinates) becomes one plan
//! of time-synchronised joint-space segments for both arms, through Cartesian waypoints solved
//! by inverse kinematics.
//!
//! Each active arm goes through the same nine phases, so both arms move in step:
//! above the grasp point (open) -> down the tilted approach to the grasp point -> close the jaw
//! (if `grasp` = 1) -> lift -> translate by (dx, dy) and turn by dtheta -> lower -> open ->
//! back up the approach -> home. Between home and the box the tool swings about its RCM only
//! drawn back to home's insertion ("aimed" before the first phase, "withdrawn" before home,
//! and before a plan from anywhere else), so no swing passes through the table. A holding arm
//! (dx = dy = dtheta = 0) stays at its grasp point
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
    /// What each segment ends at: a phase's name, "withdrawn" or "aimed".
    pub names: heapless::Vec<&'static str, MAX_SEGMENTS>,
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
            PrimitiveKind::Home
            | PrimitiveKind::Hold
            | PrimitiveKind::ResetFault
            | PrimitiveKind::ShowMarker => d.home_s,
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
            names: heapless::Vec::new(),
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
                let mut current = *start;
                self.push_withdrawal(&mut plan, &mut current);
                self.push(
                    &mut plan,
                    Segment::new(current, home, total),
                    self.home_tips(),
                    "home",
                );
                return Ok(plan);
            }
            PrimitiveKind::ShowMarker => {
                self.push_marker_shown(&mut plan, command, start, total)?;
                return Ok(plan);
            }
            _ => {}
        }
        let phases: [[Target; 9]; 2] = [0, 1].map(|side| self.phases(side, &command.actions[side]));
        let mut current = *start;
        // Out of the cell before any swing: the tool drawn back along its shaft first.
        self.push_withdrawal(&mut plan, &mut current);
        for (k, share) in PHASE_SHARE.iter().enumerate() {
            let mut next = current;
            let mut tips = [[0.0; 3]; 2];
            for (side, side_phases) in phases.iter().enumerate() {
                let target = side_phases[k];
                next.joints[side] =
                    self.solve(command, side, &target.pose, &current, PHASE_NAMES[k])?;
                next.jaws[side] = target.jaw;
                let t = target.pose.translation.vector;
                tips[side] = [t.x, t.y, t.z];
            }
            if k == 0 {
                // Swung to the approach at home's insertion, then inserted along the shaft.
                let mut aimed = next;
                aimed.jaws = current.jaws;
                aimed.joints = aimed.joints.map(|q| self.withdrawn(&q));
                self.push_joint_segment(&mut plan, &mut current, aimed, "aimed");
            }
            self.push(
                &mut plan,
                Segment::new(current, next, share * total),
                tips,
                PHASE_NAMES[k],
            );
            current = next;
            if PHASE_NAMES[k] == "retreated" {
                self.push_withdrawal(&mut plan, &mut current);
            }
        }
        Ok(plan)
    }

    /// Joints of arm `side` for `pose`, from `current`; a pose out of reach refuses `command`,
    /// naming the waypoint.
    fn solve(
        &self,
        command: &ArmCommand,
        side: usize,
        pose: &Isometry3<f64>,
        current: &DualPose,
        waypoint: &'static str,
    ) -> Result<dvrk::kinematics::Joints, PlanError> {
        self.workcell
            .solve(side, pose, &current.joints[side])
            .map_err(|error| PlanError::Unreachable {
                command_id: command.command_id,
                side: if side == 0 {
                    ArmSide::Left
                } else {
                    ArmSide::Right
                },
                waypoint,
                error,
            })
    }

    /// ShowMarker: each active arm's tool drawn back, swung at home's insertion, then inserted
    /// to its pose at (x, y, z), where the plan ends and the arm holds; an arm not active goes
    /// (or stays) home.
    fn push_marker_shown(
        &self,
        plan: &mut Plan,
        command: &ArmCommand,
        start: &DualPose,
        duration_s: f64,
    ) -> Result<(), PlanError> {
        let mut current = *start;
        self.push_withdrawal(plan, &mut current);
        let mut shown = current;
        let mut tips = self.home_tips();
        for (side, a) in command.actions.iter().enumerate() {
            let pose = if a.active == 1 {
                self.workcell
                    .tool_pose(side, a.x_m, a.y_m, a.z_m, a.theta_rad)
            } else {
                self.workcell.home_poses[side]
            };
            shown.joints[side] = self.solve(command, side, &pose, &current, "marker shown")?;
            shown.jaws[side] = self.jaw_open;
            let t = pose.translation.vector;
            tips[side] = [t.x, t.y, t.z];
        }
        let mut aimed = shown;
        aimed.jaws = current.jaws;
        aimed.joints = aimed.joints.map(|q| self.withdrawn(&q));
        self.push_joint_segment(plan, &mut current, aimed, "aimed");
        self.push(
            plan,
            Segment::new(current, shown, duration_s),
            tips,
            "marker shown",
        );
        Ok(())
    }

    /// `q` with the tool drawn back along its shaft to home's insertion (never pushed in). A
    /// change of insertion alone moves the tip on a straight line through the RCM, away from
    /// the table; a joint-space swing of a deeply inserted tool about its RCM arcs below the
    /// straight line between its ends, and from the far side of the box home it went 27 mm
    /// into the table (`no_primitive_takes_a_tool_tip_below_its_grasp_height`).
    fn withdrawn(&self, q: &dvrk::kinematics::Joints) -> dvrk::kinematics::Joints {
        let home = &self.workcell.home_joints;
        // Both arms share the home insertion depth (their homes mirror each other).
        let depth = home[0][2].min(home[1][2]);
        let mut out = *q;
        out[2] = q[2].min(depth);
        out
    }

    /// Draws both tools back along their shafts from `current` (a segment only if one moves).
    fn push_withdrawal(&self, plan: &mut Plan, current: &mut DualPose) {
        let mut out = *current;
        out.joints = current.joints.map(|q| self.withdrawn(&q));
        self.push_joint_segment(plan, current, out, "withdrawn");
    }

    /// A segment from `current` to `to` at the limits' pace, when it moves at all.
    fn push_joint_segment(
        &self,
        plan: &mut Plan,
        current: &mut DualPose,
        to: DualPose,
        name: &'static str,
    ) {
        if to == *current {
            return;
        }
        let tips = [0, 1].map(|side| {
            let t = self.workcell.mounts[side]
                .forward(&to.joints[side])
                .translation
                .vector;
            [t.x, t.y, t.z]
        });
        self.push(plan, Segment::new(*current, to, 0.0), tips, name);
        *current = to;
    }

    fn push(&self, plan: &mut Plan, segment: Segment, tips: [[f64; 3]; 2], name: &'static str) {
        // MAX_SEGMENTS holds the nine phases and the three withdrawals: these pushes cannot fail.
        // Every segment of every primitive at the configured pace (arm.speed_scale).
        let _ = plan
            .segments
            .push(segment.slowed(self.durations.speed_scale));
        let _ = plan.waypoints.push(tips);
        let _ = plan.names.push(name);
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

#[cfg(test)]
mod tests {
    use super::*;
    use stack_config::StackConfig;

    fn action(x: f64, y: f64, theta_deg: f64, dx: f64, dy: f64) -> ArmAction {
        ArmAction {
            active: 1,
            x_m: x,
            y_m: y,
            theta_rad: theta_deg.to_radians(),
            dx_m: dx,
            dy_m: dy,
            dtheta_rad: 0.0,
            grasp: 1,
            z_m: 0.0,
        }
    }

    /// The lowest tool tip of `plan` over every segment, sampled every 5 ms, table frame.
    fn lowest_tip(planner: &PrimitivePlanner, plan: &Plan) -> f64 {
        let mut lowest = f64::INFINITY;
        for seg in &plan.segments {
            let n = (seg.duration_s / 0.005).ceil().max(1.0) as usize;
            for i in 0..=n {
                let pose = seg.at(seg.duration_s * i as f64 / n as f64);
                for side in 0..2 {
                    let tip = planner.workcell.mounts[side].forward(&pose.joints[side]);
                    lowest = lowest.min(tip.translation.z);
                }
            }
        }
        lowest
    }

    /// ShowMarker takes PSM1's tool from anywhere to its pose over (x, y), jaws open, and ends
    /// there; PSM2, not active, goes home; no tip passes below the pose's height on the way.
    #[test]
    fn show_marker_ends_with_the_tool_over_its_point_and_the_other_arm_home() {
        let config = StackConfig::defaults().unwrap();
        let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
        let mut start = planner.home();
        let mut previous = None;
        for (x, y, z, theta) in [(0.03, 0.02, 0.03, 0.0), (-0.02, -0.03, 0.05, 40.0)] {
            let command = ArmCommand {
                command_id: 1,
                primitive: PrimitiveKind::ShowMarker.code(),
                actions: [
                    ArmAction {
                        grasp: 0,
                        z_m: z,
                        ..action(x, y, theta, 0.0, 0.0)
                    },
                    ArmAction::default(),
                ],
                ..Default::default()
            };
            let plan = planner.plan(&command, &start).unwrap();
            let (end, _) = plan.at(plan.duration_s()).unwrap();
            let tip = planner.workcell.mounts[0].forward(&end.joints[0]);
            let want = Vector3::new(x, y, z);
            assert!(
                (tip.translation.vector - want).norm() < 1e-6,
                "{x}, {y}: the tip at {}",
                tip.translation.vector
            );
            assert_eq!(end.jaws[0], planner.jaw_open);
            assert_eq!(end.joints[1], planner.workcell.home_joints[1]);
            assert_ne!(Some(end.joints[0]), previous, "each pose its own joints");
            assert!(lowest_tip(&planner, &plan) > 0.03 - 1e-3);
            previous = Some(end.joints[0]);
            start = end;
        }
    }

    /// A speed scale of one half makes every segment of a primitive twice as long, through
    /// the same waypoints: a first episode on a robot, slowed, goes where the full-speed one
    /// would.
    #[test]
    fn the_speed_scale_slows_every_segment_and_moves_through_the_same_waypoints() {
        let config = StackConfig::defaults().unwrap();
        assert_eq!(
            config.arm.speed_scale, 1.0,
            "the shipped pace is the limits'"
        );
        let full = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
        let mut arm = config.arm.clone();
        arm.speed_scale = 0.5;
        let half = PrimitivePlanner::new(&arm, config.workspace.table).unwrap();
        let command = ArmCommand {
            command_id: 1,
            primitive: PrimitiveKind::NodeDeletion.code(),
            actions: [
                action(-0.02, 0.01, 45.0, 0.03, 0.0),
                action(0.02, 0.0, 90.0, 0.0, 0.0),
            ],
            ..Default::default()
        };
        let (a, b) = (
            full.plan(&command, &full.home()).unwrap(),
            half.plan(&command, &half.home()).unwrap(),
        );
        assert_eq!(a.segments.len(), b.segments.len());
        for (x, y) in a.segments.iter().zip(&b.segments) {
            assert_eq!((x.from, x.to), (y.from, y.to));
            assert!((y.duration_s - 2.0 * x.duration_s).abs() < 1e-9);
        }
    }

    /// A joint-space sweep between a far grasp and home swung the inserted tool through an arc
    /// about its RCM: a right arm returning home from the box's left half plunged its tip 15 mm
    /// into the table, through the cable lying there. No primitive, between any two points of
    /// the box, takes a tip below its grasp height (less a millimetre of interpolation).
    #[test]
    fn no_primitive_takes_a_tool_tip_below_its_grasp_height() {
        let config = StackConfig::defaults().unwrap();
        let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
        let b = config.workspace.table;
        let floor = config.arm.grasp_height_m - 0.001;
        let xs = [b.x_min + 0.005, 0.0, b.x_max - 0.005];
        let ys = [b.y_min + 0.005, 0.0, b.y_max - 0.005];
        let points: Vec<(f64, f64)> = xs
            .iter()
            .flat_map(|&x| ys.iter().map(move |&y| (x, y)))
            .collect();
        let home = planner.home();
        let mut worst = (f64::INFINITY, String::new());
        for &(px, py) in &points {
            for &(hx, hy) in &points {
                if (px, py) == (hx, hy) {
                    continue;
                }
                // The pull arm draws 3 cm towards the workspace centre, the other holds.
                let d = 0.03 / px.hypot(py).max(1e-9);
                let (dx, dy) = if px.hypot(py) < 1e-9 {
                    (0.03, 0.0)
                } else {
                    (-px * d, -py * d)
                };
                for pull_side in 0..2 {
                    let mut actions = [action(hx, hy, 90.0, 0.0, 0.0); 2];
                    actions[pull_side] = action(px, py, 45.0, dx, dy);
                    let command = ArmCommand {
                        command_id: 1,
                        primitive: PrimitiveKind::NodeDeletion.code(),
                        actions,
                        ..Default::default()
                    };
                    let plan = planner.plan(&command, &home).unwrap();
                    let low = lowest_tip(&planner, &plan);
                    if low < worst.0 {
                        worst = (
                            low,
                            format!("pull {px},{py} hold {hx},{hy} side {pull_side}"),
                        );
                    }
                    // Sent home from the deepest pose of that plan (as after a fault).
                    let deepest = plan
                        .segments
                        .iter()
                        .map(|s| s.to)
                        .max_by(|a, b| a.joints[pull_side][2].total_cmp(&b.joints[pull_side][2]))
                        .unwrap();
                    let go_home = ArmCommand {
                        command_id: 2,
                        primitive: PrimitiveKind::Home.code(),
                        ..Default::default()
                    };
                    let plan = planner.plan(&go_home, &deepest).unwrap();
                    let low = lowest_tip(&planner, &plan);
                    if low < worst.0 {
                        worst = (low, format!("home from the pull at {px},{py}"));
                    }
                }
            }
        }
        assert!(
            worst.0 >= floor,
            "a tip went to z = {:.1} mm ({})",
            worst.0 * 1e3,
            worst.1
        );
    }
}
