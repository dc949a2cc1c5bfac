//! Every primitive, planned and streamed through the real loop logic to the in-process joint
//! model: the tool tips reach every waypoint within 1 mm, the jaws close and open where they
//! should, and no streamed per-tick joint step exceeds the velocity limits.

#![allow(clippy::needless_range_loop)]

use arm_proc::backend::sim::SimBackend;
use arm_proc::controller::{Controller, Input};
use arm_proc::primitives::PrimitivePlanner;
use arm_proc::rt::{LoopCore, LoopShared};
use arm_proc::trajectory::DualPose;
use bus::messages::{ArmAction, ArmCommand, ArmStatus, PrimitiveKind};

use crate::common::action;
use dvrk::kinematics::{JAW_VELOCITY_LIMIT, VELOCITY_LIMITS};
use stack_config::StackConfig;

const TICK_NS: u64 = 1_000_000;

/// One command per primitive, with actions like the planner's (Sec. IV-B, V-B).
fn commands() -> Vec<ArmCommand> {
    let idle = ArmAction::default();
    let cases = [
        // Reidemeister: both endpoints pulled towards w_l and w_r.
        (
            PrimitiveKind::Reidemeister,
            [
                action(-0.02, 0.01, 80.0, -0.05, 0.0, 0.0, 1),
                action(0.03, -0.01, 100.0, 0.045, 0.005, 0.0, 1),
            ],
        ),
        // Node Deletion: left pulls, right holds.
        (
            PrimitiveKind::NodeDeletion,
            [
                action(0.0, 0.02, 30.0, -0.03, 0.02, 0.0, 1),
                action(0.01, 0.0, 120.0, 0.0, 0.0, 0.0, 1),
            ],
        ),
        // Re-Pose (rotation): right grasps the centre, moves to w_c, turns half a turn.
        (
            PrimitiveKind::RePoseRotation,
            [idle, action(0.04, 0.03, 45.0, -0.04, -0.03, 180.0, 1)],
        ),
        (
            PrimitiveKind::RePoseTranslation,
            [idle, action(-0.06, -0.05, 10.0, 0.06, 0.05, 0.0, 1)],
        ),
        // Wedged Recovery, left wedged: bring the cable from w_l to w_c and release...
        (
            PrimitiveKind::WedgedRecoveryRelease,
            [action(-0.075, 0.0, 0.0, 0.075, 0.0, 0.0, 1), idle],
        ),
        // ... then the right holds the far-right point while the left returns without grasping.
        (
            PrimitiveKind::WedgedRecoveryRetreat,
            [
                action(0.0, 0.0, 0.0, -0.075, 0.0, 0.0, 0),
                action(0.05, 0.0, 90.0, 0.0, 0.0, 0.0, 1),
            ],
        ),
        (PrimitiveKind::Home, [idle, idle]),
    ];
    cases
        .into_iter()
        .enumerate()
        .map(|(i, (kind, actions))| ArmCommand {
            command_id: i as u64 + 1,
            primitive: kind.code(),
            actions,
            ..Default::default()
        })
        .collect()
}

#[test]
fn every_primitive_reaches_its_waypoints_within_limits() {
    let config = StackConfig::defaults().unwrap();
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
    let tick_s = TICK_NS as f64 * 1e-9;
    let mut core = LoopCore {
        controller: Controller::new(tick_s, config.arm.measurement_timeout_ms / 1e3),
        backend: SimBackend::new(&planner.home(), config.sim_robot.lag_ms / 1e3),
        lateness: Default::default(),
    };
    let shared = LoopShared::new(*core.controller.report());
    let mut now = 1_000_000_000u64;
    core.tick(&shared, now);

    for command in commands() {
        let kind = PrimitiveKind::try_from(command.primitive).unwrap();
        let start = core.controller.report().setpoint;
        let plan = planner
            .plan(&command, &start)
            .unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        let boundaries: Vec<f64> = plan
            .segments
            .iter()
            .scan(0.0, |t, s| {
                *t += s.duration_s;
                Some(*t)
            })
            .collect();
        let waypoints = plan.waypoints.clone();
        let segments = plan.segments.clone();
        let names = plan.names.clone();
        let phase = |name: &str| {
            let i = names.iter().position(|n| *n == name).unwrap();
            segments[i]
        };
        shared.inputs.push(Input::Execute(Box::new(plan))).unwrap();

        let t0 = now + TICK_NS;
        let mut prev: Option<DualPose> = None;
        let mut next_boundary = 0;
        loop {
            now += TICK_NS;
            core.tick(&shared, now);
            let report = *core.controller.report();
            assert_ne!(
                report.status,
                ArmStatus::Fault,
                "{kind:?}: {}",
                report.fault.as_str()
            );
            if let Some(p) = prev {
                for a in 0..2 {
                    for j in 0..6 {
                        let step = (report.setpoint.joints[a][j] - p.joints[a][j]).abs();
                        assert!(
                            step <= VELOCITY_LIMITS[j] * tick_s * (1.0 + 1e-9),
                            "{kind:?} arm {a} joint {j} step {step}"
                        );
                    }
                    assert!(
                        (report.setpoint.jaws[a] - p.jaws[a]).abs()
                            <= JAW_VELOCITY_LIMIT * tick_s * (1.0 + 1e-9)
                    );
                }
            }
            prev = Some(report.setpoint);
            let t = (now - t0) as f64 * 1e-9;
            // At each segment's end, the measured tips are at the waypoint.
            if next_boundary < boundaries.len() && t >= boundaries[next_boundary] {
                for side in 0..2 {
                    let tip = planner.workcell.mounts[side].forward(&report.measured.joints[side]);
                    let w = waypoints[next_boundary][side];
                    let err = ((tip.translation.x - w[0]).powi(2)
                        + (tip.translation.y - w[1]).powi(2)
                        + (tip.translation.z - w[2]).powi(2))
                    .sqrt();
                    assert!(
                        err < 1e-3,
                        "{kind:?} segment {next_boundary} arm {side}: {:.3} mm from the waypoint",
                        err * 1e3
                    );
                    // The jaw is where the plan put it by the end of the segment (within the
                    // first millisecond of the next one).
                    let jaw_goal = segments[next_boundary].to.jaws[side];
                    assert!(
                        (report.setpoint.jaws[side] - jaw_goal).abs() < 1e-3,
                        "{kind:?} jaw"
                    );
                    assert!(
                        (report.measured.jaws[side] - jaw_goal).abs() < 0.02,
                        "{kind:?} measured jaw"
                    );
                }
                next_boundary += 1;
            }
            if report.status == ArmStatus::Done && report.command_id == command.command_id {
                break;
            }
            assert!(t < 60.0, "{kind:?} never finished");
        }
        assert_eq!(
            next_boundary,
            boundaries.len(),
            "{kind:?}: every waypoint checked"
        );
        // Jaw schedule of a grasping arm: closed from the grasp to the release, open after.
        for side in 0..2 {
            let a = command.actions[side];
            if kind != PrimitiveKind::Home && a.active == 1 {
                let closed = planner.jaw_closed;
                let open = planner.jaw_open;
                let expect_closed = if a.grasp == 1 { closed } else { open };
                assert_eq!(
                    phase("grasp point").to.jaws[side],
                    open,
                    "{kind:?}: open at the grasp point"
                );
                assert_eq!(
                    phase("jaw closed").to.jaws[side],
                    expect_closed,
                    "{kind:?}: jaw closes"
                );
                assert_eq!(
                    phase("lowered").to.jaws[side],
                    expect_closed,
                    "{kind:?}: still closed when lowered"
                );
                assert_eq!(phase("released").to.jaws[side], open, "{kind:?}: released");
            }
        }
    }
}

#[test]
fn unreachable_and_invalid_commands_are_refused_before_any_motion() {
    let config = StackConfig::defaults().unwrap();
    let planner = PrimitivePlanner::new(&config.arm, config.workspace.table).unwrap();
    let home = planner.home();
    let mut c = commands()[1];
    c.actions[0].x_m = f64::INFINITY;
    assert!(planner.plan(&c, &home).is_err());
    let mut c = commands()[1];
    c.actions[0].dx_m = 0.3; // release point off the table
    assert!(
        planner
            .plan(&c, &home)
            .unwrap_err()
            .to_string()
            .contains("outside the table workspace")
    );
    let mut hold = commands()[0];
    hold.primitive = PrimitiveKind::Hold.code();
    assert!(
        planner.plan(&hold, &home).is_err(),
        "Hold is not a motion plan"
    );
}
