//! Algorithm 1 driven by scripted perception answers: every check (Eq. 3, 4, 5, 6) true and
//! false, both wedge sides, and each policy's grasp parameters.

use bus::fixed::FixedVec;
use bus::messages::{
    ArmSide, ContourAnalysis, DensityComparison, DensityResult, ImageRefKind, Keypoint,
    KeypointKind, PerceptionResponse, PixelPoint, PrimitiveKind, Refinement,
};
use planner_proc::algorithm::{
    Algorithm, Cursor, Decision, EndReason, PixelAction, PolicyFlags, QueryPlan, Workspace,
};
use stack_config::{LokiTakes, PullFrom};

const H: PolicyFlags = PolicyFlags {
    loki: false,
    spiderman: false,
};
const HL: PolicyFlags = PolicyFlags {
    loki: true,
    spiderman: false,
};
const HS: PolicyFlags = PolicyFlags {
    loki: false,
    spiderman: true,
};
const HLS: PolicyFlags = PolicyFlags {
    loki: true,
    spiderman: true,
};

const WS: Workspace = Workspace {
    w_l: PixelPoint::new(120.0, 240.0),
    w_c: PixelPoint::new(320.0, 240.0),
    w_r: PixelPoint::new(520.0, 240.0),
    pull_distance_px: 60.0,
    loki_max_offset_px: 8.0,
    loki_takes: LokiTakes::Both,
    pull_from: PullFrom::Grasps,
    progress_horizon: 5,
    max_actions: 30,
};

const LEFT: PixelPoint = PixelPoint::new(250.0, 250.0);
const RIGHT: PixelPoint = PixelPoint::new(390.0, 230.0);
const PULL: PixelPoint = PixelPoint::new(330.0, 260.0);
const HOLD: PixelPoint = PixelPoint::new(300.0, 220.0);
const CENTRE: PixelPoint = PixelPoint::new(318.0, 244.0);
const FAR_LEFT: PixelPoint = PixelPoint::new(245.0, 250.0);
const FAR_RIGHT: PixelPoint = PixelPoint::new(395.0, 228.0);
/// LOKI's answer for every refined point.
const OFFSET: PixelPoint = PixelPoint::new(2.0, -1.5);
const LOKI_ANGLE: f32 = 33.0;
/// The cable's principal axis at every point (analytic grasps go across it).
const AXIS: f32 = 10.0;

/// The scripted world perception reports.
#[derive(Clone, Copy, Default)]
struct Scene {
    wedged_left: bool,
    wedged_right: bool,
    leaving: bool,
    /// d(I_ref, I_t'): untangled.
    untangled: bool,
    /// d(I_t', I_t'-5): no progress.
    no_progress: bool,
    /// Eq. 3's two terms.
    denser_than_last: bool,
    last_denser_than_before: bool,
}

fn is(kind: ImageRefKind, code: u32) -> bool {
    kind.code() == code
}

/// Perception's answer to `plan` in `scene`: every point it was asked to refine, every
/// comparison it was asked to run.
fn answer(plan: &QueryPlan, scene: Scene) -> PerceptionResponse {
    let mut r = PerceptionResponse::default();
    for (i, p) in [LEFT, RIGHT, PULL, HOLD].into_iter().enumerate() {
        r.keypoints[i] = Keypoint {
            point: p,
            confidence: 0.9,
            axis_deg: AXIS,
            axis_valid: 1,
        };
    }
    r.contour = ContourAnalysis {
        found: 1,
        centre: CENTRE,
        far_left: FAR_LEFT,
        far_right: FAR_RIGHT,
        dist_gripper_left_px: if scene.wedged_left { 12.0 } else { 300.0 },
        dist_gripper_right_px: if scene.wedged_right { 12.0 } else { 300.0 },
        wedged_left: scene.wedged_left as u32,
        wedged_right: scene.wedged_right as u32,
        leaving_workspace: scene.leaving as u32,
        dist_workspace_centre_px: if scene.leaving { 250.0 } else { 10.0 },
        axis_deg: [AXIS; 3],
        axis_valid: 0b111,
        ..Default::default()
    };
    let mut refinements = FixedVec::new();
    for kind in KeypointKind::ALL {
        if plan.refine_mask & (1 << kind.code()) != 0 {
            let coarse = match kind {
                KeypointKind::Centre => CENTRE,
                KeypointKind::FarLeft => FAR_LEFT,
                KeypointKind::FarRight => FAR_RIGHT,
                k => r.keypoints[k.code() as usize].point,
            };
            refinements
                .push(Refinement {
                    kind: kind.code(),
                    coarse,
                    offset: OFFSET,
                    angle_deg: LOKI_ANGLE,
                    confidence: 0.8,
                })
                .unwrap();
        }
    }
    r.refinements = refinements;
    let mut density = FixedVec::new();
    for c in &plan.comparisons {
        let (f, s) = (c.first, c.second);
        let denser = if is(ImageRefKind::Reference, f.kind) {
            scene.untangled
        } else if is(ImageRefKind::Current, f.kind) && s.kind == ImageRefKind::Keyframe.code() {
            // Eq. 4 (t' - 5) or Eq. 3's first term (t' - 1): told apart by the caller's scene.
            scene.no_progress || scene.denser_than_last
        } else {
            scene.last_denser_than_before
        };
        density
            .push(DensityResult {
                comparison: *c,
                probability_first_denser: if denser { 0.8 } else { 0.2 },
                first_denser: denser as u32,
            })
            .unwrap();
    }
    r.density = density;
    r.descriptor.valid = 1;
    r.descriptor.values[0] = 1.0;
    r
}

fn act(d: Decision) -> (PrimitiveKind, [Option<PixelAction>; 2], String) {
    match d {
        Decision::Act {
            primitive,
            arms,
            reason,
        } => (primitive, arms, reason),
        other => panic!("expected an action, got {other:?}"),
    }
}

/// One step: query, scripted answer, decision, and the arm's done.
fn step(a: &mut Algorithm, scene: Scene) -> Decision {
    let plan = a.query();
    let d = a.decide(&answer(&plan, scene)).unwrap();
    if matches!(d, Decision::Act { .. }) {
        a.completed(true);
    }
    d
}

fn close(a: PixelPoint, x: f32, y: f32) -> bool {
    (a.x - x).abs() < 1e-3 && (a.y - y).abs() < 1e-3
}

/// Runs the Reidemeister move and `n` Node Deletions in a quiet scene.
fn after_node_deletions(flags: PolicyFlags, n: u32) -> Algorithm {
    after_node_deletions_in(WS, flags, n)
}

fn after_node_deletions_in(ws: Workspace, flags: PolicyFlags, n: u32) -> Algorithm {
    let mut a = Algorithm::new(flags, ws);
    assert_eq!(
        act(step(&mut a, Scene::default())).0,
        PrimitiveKind::Reidemeister
    );
    for _ in 0..n {
        assert_eq!(
            act(step(&mut a, Scene::default())).0,
            PrimitiveKind::NodeDeletion
        );
    }
    a
}

#[test]
fn reidemeister_first_with_each_policys_grasps() {
    // H: coarse endpoints, jaws across the endpoints' principal axis; ends go to w_l and w_r.
    let mut a = Algorithm::new(H, WS);
    assert_eq!(a.query().refine_mask, 0, "H refines nothing");
    assert!(a.query().comparisons.is_empty());
    let (kind, arms, _) = act(step(&mut a, Scene::default()));
    assert_eq!(kind, PrimitiveKind::Reidemeister);
    let [l, r] = arms.map(Option::unwrap);
    assert_eq!(l.grasp_px, LEFT);
    assert_eq!(l.angle_deg, AXIS + 90.0);
    assert!(close(
        PixelPoint::new(l.grasp_px.x + l.move_px[0], l.grasp_px.y + l.move_px[1]),
        WS.w_l.x,
        WS.w_l.y
    ));
    assert_eq!(r.grasp_px, RIGHT);
    assert!(close(
        PixelPoint::new(r.grasp_px.x + r.move_px[0], r.grasp_px.y + r.move_px[1]),
        WS.w_r.x,
        WS.w_r.y
    ));
    assert!(l.grasp && r.grasp);

    // H+L: LOKI-refined endpoints and angles.
    let mut a = Algorithm::new(HL, WS);
    assert_eq!(a.query().refine_mask, 0b11);
    let (_, arms, _) = act(step(&mut a, Scene::default()));
    let l = arms[0].unwrap();
    assert!(close(l.grasp_px, LEFT.x + OFFSET.x, LEFT.y + OFFSET.y));
    assert_eq!(l.angle_deg, LOKI_ANGLE);
    assert_eq!(a.cursor, Cursor::Termination);
}

#[test]
fn node_deletion_grasps_per_policy() {
    // H: pull grasped along the pull-hold direction, hold across it, pulled |n| away from hold.
    let mut a = after_node_deletions(H, 0);
    let (kind, arms, _) = act(step(&mut a, Scene::default()));
    assert_eq!(kind, PrimitiveKind::NodeDeletion);
    let [pull, hold] = arms.map(Option::unwrap);
    let along = (PULL.y - HOLD.y).atan2(PULL.x - HOLD.x).to_degrees();
    assert_eq!(pull.grasp_px, PULL);
    assert!((pull.angle_deg - along).abs() < 1e-4);
    assert!((hold.angle_deg - (along + 90.0)).abs() < 1e-4);
    assert_eq!(hold.move_px, [0.0, 0.0]);
    let n = pull.move_px[0].hypot(pull.move_px[1]);
    assert!((n - WS.pull_distance_px).abs() < 1e-3);
    // Away from the hold point.
    let dot = pull.move_px[0] * (PULL.x - HOLD.x) + pull.move_px[1] * (PULL.y - HOLD.y);
    assert!(dot > 0.0);
    assert_eq!(a.t_prime, 1);
    assert_eq!(a.node_deletions, 1);

    // H+L and H+L+S: LOKI's offsets and angles at pull and hold.
    for flags in [HL, HLS] {
        let mut a = after_node_deletions(flags, 0);
        let plan = a.query();
        assert!(plan.refine_mask & 0b1100 == 0b1100);
        let (_, arms, _) = act(step(&mut a, Scene::default()));
        let [pull, hold] = arms.map(Option::unwrap);
        assert!(close(pull.grasp_px, PULL.x + OFFSET.x, PULL.y + OFFSET.y));
        assert!(close(hold.grasp_px, HOLD.x + OFFSET.x, HOLD.y + OFFSET.y));
        assert_eq!((pull.angle_deg, hold.angle_deg), (LOKI_ANGLE, LOKI_ANGLE));
    }
}

#[test]
fn a_loki_offset_longer_than_the_limit_is_not_taken() {
    // Within WS.loki_max_offset_px (8 px): LOKI's point and angle, as above. Longer: the crop
    // took another strand, and the grasp is H's (HULK's point, the analytic angle).
    let along = (PULL.y - HOLD.y).atan2(PULL.x - HOLD.x).to_degrees();
    for (offset, taken) in [
        (PixelPoint::new(5.0, -6.0), true),
        (PixelPoint::new(6.0, -6.0), false),
        (PixelPoint::new(-13.0, 0.0), false),
    ] {
        let mut a = after_node_deletions(HL, 0);
        let mut r = answer(&a.query(), Scene::default());
        for refinement in r.refinements.as_mut_slice() {
            refinement.offset = offset;
        }
        let (kind, arms, _) = act(a.decide(&r).unwrap());
        assert_eq!(kind, PrimitiveKind::NodeDeletion);
        let [pull, hold] = arms.map(Option::unwrap);
        if taken {
            assert!(close(pull.grasp_px, PULL.x + offset.x, PULL.y + offset.y));
            assert!(close(hold.grasp_px, HOLD.x + offset.x, HOLD.y + offset.y));
            assert_eq!((pull.angle_deg, hold.angle_deg), (LOKI_ANGLE, LOKI_ANGLE));
        } else {
            assert_eq!((pull.grasp_px, hold.grasp_px), (PULL, HOLD), "{offset:?}");
            assert!((pull.angle_deg - along).abs() < 1e-4);
            assert!((hold.angle_deg - (along + 90.0)).abs() < 1e-4);
        }
    }
}

#[test]
fn loki_takes_its_offset_or_its_angle_alone_when_told() {
    // The other half is H's: HULK's point, or the analytic angle along / across pull-hold.
    let along = (PULL.y - HOLD.y).atan2(PULL.x - HOLD.x).to_degrees();
    for takes in [LokiTakes::Offset, LokiTakes::Angle] {
        let ws = Workspace {
            loki_takes: takes,
            ..WS
        };
        let mut a = after_node_deletions_in(ws, HL, 0);
        let (kind, arms, _) = act(step(&mut a, Scene::default()));
        assert_eq!(kind, PrimitiveKind::NodeDeletion);
        let [pull, hold] = arms.map(Option::unwrap);
        if takes == LokiTakes::Offset {
            assert!(close(pull.grasp_px, PULL.x + OFFSET.x, PULL.y + OFFSET.y));
            assert!(close(hold.grasp_px, HOLD.x + OFFSET.x, HOLD.y + OFFSET.y));
            assert!((pull.angle_deg - along).abs() < 1e-4);
            assert!((hold.angle_deg - (along + 90.0)).abs() < 1e-4);
        } else {
            assert_eq!((pull.grasp_px, hold.grasp_px), (PULL, HOLD));
            assert_eq!((pull.angle_deg, hold.angle_deg), (LOKI_ANGLE, LOKI_ANGLE));
        }
    }
}

#[test]
fn the_pull_follows_hulks_keypoints_when_told_not_the_refined_grasps() {
    // Offsets that turn the hold-to-pull line: pull moved one way, hold the other.
    let turning = |a: &mut Algorithm| {
        let mut r = answer(&a.query(), Scene::default());
        for refinement in r.refinements.as_mut_slice() {
            refinement.offset = if refinement.kind == KeypointKind::Pull.code() {
                PixelPoint::new(0.0, 6.0)
            } else {
                PixelPoint::new(0.0, -6.0)
            };
        }
        act(a.decide(&r).unwrap()).1.map(Option::unwrap)
    };
    let unit = |v: [f32; 2]| {
        let n = v[0].hypot(v[1]);
        [v[0] / n, v[1] / n]
    };
    let keypoints = unit([PULL.x - HOLD.x, PULL.y - HOLD.y]);
    let grasps = unit([PULL.x - HOLD.x, PULL.y - HOLD.y + 12.0]);
    for (pull_from, expected) in [(PullFrom::Grasps, grasps), (PullFrom::Keypoints, keypoints)] {
        let ws = Workspace { pull_from, ..WS };
        let mut a = after_node_deletions_in(ws, HL, 0);
        let [pull, hold] = turning(&mut a);
        // The grasps are LOKI's either way; only the pull's direction differs.
        assert!(close(pull.grasp_px, PULL.x, PULL.y + 6.0));
        assert!(close(hold.grasp_px, HOLD.x, HOLD.y - 6.0));
        let moved = unit(pull.move_px);
        assert!(
            (moved[0] - expected[0]).abs() < 1e-4 && (moved[1] - expected[1]).abs() < 1e-4,
            "{pull_from:?}: {moved:?}, expected {expected:?}"
        );
    }
}

#[test]
fn keyframes_are_stored_after_the_reidemeister_move_and_each_node_deletion() {
    let mut a = Algorithm::new(HS, WS);
    assert_eq!(a.query().store_keyframe, None);
    step(&mut a, Scene::default()); // Reidemeister
    assert_eq!(a.query().store_keyframe, Some(0));
    step(&mut a, Scene::default()); // Node Deletion 1
    assert_eq!(a.keyframe_scores.len(), 1);
    assert_eq!(a.query().store_keyframe, Some(1));
    step(&mut a, Scene::default());
    step(&mut a, Scene::default());
    assert_eq!(a.keyframe_scores.len(), 3);
    // After t' = 2, H+S asks for Eq. 3's comparisons; H does not.
    let plan = a.query();
    assert_eq!(plan.comparisons.len(), 3, "{:?}", plan.comparisons);
    let b = after_node_deletions(H, 3);
    assert_eq!(b.query().comparisons.len(), 1);
}

#[test]
fn eq4_ends_the_episode_when_untangled_or_without_progress() {
    // Untangled: d(I_ref, I_t') true -> done, whatever the policy.
    for flags in [H, HL, HS, HLS] {
        let mut a = after_node_deletions(flags, 2);
        let d = step(
            &mut a,
            Scene {
                untangled: true,
                ..Default::default()
            },
        );
        assert_eq!(
            d,
            Decision::Finish {
                reason: EndReason::Untangled
            }
        );
        assert!(a.is_finished());
    }
    // No progress is only checked from t' = 5 on.
    let mut a = after_node_deletions(H, 4);
    let plan = a.query();
    assert!(
        !plan
            .comparisons
            .iter()
            .any(|c| c.second.kind == ImageRefKind::Keyframe.code())
    );
    assert_eq!(
        act(step(
            &mut a,
            Scene {
                no_progress: true,
                ..Default::default()
            }
        ))
        .0,
        PrimitiveKind::NodeDeletion
    );
    let plan = a.query();
    assert!(
        plan.comparisons
            .iter()
            .any(|c| c.second.kind == ImageRefKind::Keyframe.code() && c.second.keyframe == 0)
    );
    let d = step(
        &mut a,
        Scene {
            no_progress: true,
            ..Default::default()
        },
    );
    assert_eq!(
        d,
        Decision::Finish {
            reason: EndReason::NoProgress
        }
    );
    // Eq. 4 false: the loop goes on.
    let mut a = after_node_deletions(H, 6);
    assert_eq!(
        act(step(&mut a, Scene::default())).0,
        PrimitiveKind::NodeDeletion
    );
}

#[test]
fn eq5_wedged_recovery_for_each_side_and_only_with_spiderman() {
    for (side, scene) in [
        (
            ArmSide::Left,
            Scene {
                wedged_left: true,
                ..Default::default()
            },
        ),
        (
            ArmSide::Right,
            Scene {
                wedged_right: true,
                ..Default::default()
            },
        ),
    ] {
        let mut a = after_node_deletions(HLS, 1);
        let (kind, arms, reason) = act(step(&mut a, scene));
        assert_eq!(kind, PrimitiveKind::WedgedRecoveryRelease);
        assert!(reason.contains("Eq. 5"), "{reason}");
        let (me, other, home) = match side {
            ArmSide::Left => (0, 1, WS.w_l),
            ArmSide::Right => (1, 0, WS.w_r),
        };
        let wedged = arms[me].unwrap();
        assert!(arms[other].is_none());
        assert_eq!(wedged.grasp_px, home);
        assert!(close(
            PixelPoint::new(home.x + wedged.move_px[0], home.y + wedged.move_px[1]),
            WS.w_c.x,
            WS.w_c.y
        ));
        assert_eq!(a.cursor, Cursor::WedgeRetreat(side));

        // Step 2: the other arm holds the far point on its side (LOKI-refined), the wedged arm
        // returns from w_c to its home without grasping.
        let plan = a.query();
        let far_bit = match side {
            ArmSide::Left => 1 << KeypointKind::FarRight.code(),
            ArmSide::Right => 1 << KeypointKind::FarLeft.code(),
        };
        assert_eq!(plan.refine_mask, far_bit);
        let (kind, arms, _) = act(step(&mut a, Scene::default()));
        assert_eq!(kind, PrimitiveKind::WedgedRecoveryRetreat);
        let hold = arms[other].unwrap();
        let far = if side == ArmSide::Left {
            FAR_RIGHT
        } else {
            FAR_LEFT
        };
        assert!(close(hold.grasp_px, far.x + OFFSET.x, far.y + OFFSET.y));
        assert_eq!(hold.move_px, [0.0, 0.0]);
        let retreat = arms[me].unwrap();
        assert!(!retreat.grasp);
        assert_eq!(retreat.grasp_px, WS.w_c);
        // The while loop: Eq. 5 is checked again on the next answer; false now -> Node Deletion.
        assert_eq!(a.cursor, Cursor::Wedge);
        assert_eq!(
            act(step(&mut a, Scene::default())).0,
            PrimitiveKind::NodeDeletion
        );
        assert_eq!(a.recoveries, 2);
    }
    // Without SPiDERMan a wedge is not looked for.
    let mut a = after_node_deletions(HL, 1);
    assert_eq!(
        act(step(
            &mut a,
            Scene {
                wedged_left: true,
                ..Default::default()
            }
        ))
        .0,
        PrimitiveKind::NodeDeletion
    );
}

#[test]
fn eq3_re_pose_rotation_needs_both_terms() {
    let both = Scene {
        denser_than_last: true,
        last_denser_than_before: true,
        ..Default::default()
    };
    let mut a = after_node_deletions(HS, 2);
    let (kind, arms, reason) = act(step(&mut a, both));
    assert_eq!(kind, PrimitiveKind::RePoseRotation);
    assert!(reason.contains("Eq. 3"));
    assert!(arms[0].is_none());
    let r = arms[1].unwrap();
    // H+S: p_c itself, analytic angle across the cable there, rotated 180 degrees to w_c.
    assert_eq!(r.grasp_px, CENTRE);
    assert_eq!(r.angle_deg, AXIS + 90.0);
    assert_eq!(r.rotate_deg, 180.0);
    assert!(close(
        PixelPoint::new(CENTRE.x + r.move_px[0], CENTRE.y + r.move_px[1]),
        WS.w_c.x,
        WS.w_c.y
    ));
    // Then Eq. 6 (false) and the Node Deletion, with no new density comparison.
    assert_eq!(a.cursor, Cursor::LeavingWorkspace);
    assert!(a.query().comparisons.is_empty());
    assert_eq!(
        act(step(&mut a, Scene::default())).0,
        PrimitiveKind::NodeDeletion
    );

    // One term alone is not two poor actions.
    for scene in [
        Scene {
            denser_than_last: true,
            ..Default::default()
        },
        Scene {
            last_denser_than_before: true,
            ..Default::default()
        },
    ] {
        let mut a = after_node_deletions(HS, 2);
        assert_eq!(act(step(&mut a, scene)).0, PrimitiveKind::NodeDeletion);
    }
    // Too early (t' < 2), and never without SPiDERMan.
    let mut a = after_node_deletions(HS, 1);
    assert_eq!(act(step(&mut a, both)).0, PrimitiveKind::NodeDeletion);
    let mut a = after_node_deletions(HL, 3);
    assert_eq!(act(step(&mut a, both)).0, PrimitiveKind::NodeDeletion);
}

#[test]
fn eq6_re_pose_translation_when_leaving_the_workspace() {
    let leaving = Scene {
        leaving: true,
        ..Default::default()
    };
    let mut a = after_node_deletions(HLS, 1);
    let (kind, arms, reason) = act(step(&mut a, leaving));
    assert_eq!(kind, PrimitiveKind::RePoseTranslation);
    assert!(reason.contains("Eq. 6"));
    let r = arms[1].unwrap();
    // H+L+S: LOKI at p_c; no rotation.
    assert!(close(r.grasp_px, CENTRE.x + OFFSET.x, CENTRE.y + OFFSET.y));
    assert_eq!(r.angle_deg, LOKI_ANGLE);
    assert_eq!(r.rotate_deg, 0.0);
    assert_eq!(a.cursor, Cursor::NodeDeletion);
    assert_eq!(
        act(step(&mut a, Scene::default())).0,
        PrimitiveKind::NodeDeletion
    );
    // Eq. 6 false, or no SPiDERMan: straight to the Node Deletion.
    let mut a = after_node_deletions(HLS, 1);
    assert_eq!(
        act(step(&mut a, Scene::default())).0,
        PrimitiveKind::NodeDeletion
    );
    let mut a = after_node_deletions(H, 1);
    assert_eq!(act(step(&mut a, leaving)).0, PrimitiveKind::NodeDeletion);
}

#[test]
fn action_cap_and_failed_primitives() {
    let ws = Workspace {
        max_actions: 3,
        ..WS
    };
    let mut a = Algorithm::new(H, ws);
    for _ in 0..3 {
        assert!(matches!(
            step(&mut a, Scene::default()),
            Decision::Act { .. }
        ));
    }
    assert_eq!(
        step(&mut a, Scene::default()),
        Decision::Finish {
            reason: EndReason::ActionCap
        }
    );

    // A faulted Node Deletion does not count as one: t' stays, the next answer starts at the top.
    let mut a = after_node_deletions(H, 1);
    let plan = a.query();
    assert_eq!(
        act(a.decide(&answer(&plan, Scene::default())).unwrap()).0,
        PrimitiveKind::NodeDeletion
    );
    a.completed(false);
    assert_eq!(a.t_prime, 1);
    assert_eq!(a.cursor, Cursor::Termination);
    assert_eq!(a.query().store_keyframe, None, "I_1 is already stored");
}

#[test]
fn a_primitive_the_faulted_arm_refused_untried_is_not_an_action() {
    let ws = Workspace {
        max_actions: 3,
        ..WS
    };
    let mut a = Algorithm::new(H, ws);
    // The Reidemeister move refused untried: decided again, from the start.
    let plan = a.query();
    let d = a.decide(&answer(&plan, Scene::default())).unwrap();
    assert_eq!(act(d).0, PrimitiveKind::Reidemeister);
    a.not_attempted();
    assert_eq!((a.actions, a.cursor), (0, Cursor::Reidemeister));
    step(&mut a, Scene::default());
    let (before, t_prime) = (a.actions, a.t_prime);
    // Refused untried, again and again (the arm held a fault): none of them counts, so the
    // action cap never ends an episode of refusals, and t' stays.
    for _ in 0..10 {
        let plan = a.query();
        let d = a.decide(&answer(&plan, Scene::default())).unwrap();
        assert_eq!(act(d).0, PrimitiveKind::NodeDeletion);
        a.not_attempted();
        assert_eq!(a.actions, before);
        assert_eq!(a.cursor, Cursor::Termination);
    }
    assert_eq!((a.t_prime, a.node_deletions), (t_prime, 0));
    // With nothing pending it changes nothing.
    a.not_attempted();
    assert_eq!(a.actions, before);
}

#[test]
fn bad_answers_are_errors_not_actions() {
    let mut a = Algorithm::new(H, WS);
    let mut r = answer(&a.query(), Scene::default());
    r.status = 3;
    assert!(a.decide(&r).is_err());
    let mut r = answer(&a.query(), Scene::default());
    r.keypoints[2].point.x = f32::NAN;
    assert!(a.decide(&r).is_err());
    // A comparison the decision needs but the answer lacks.
    let mut a = after_node_deletions(H, 1);
    let mut r = answer(&a.query(), Scene::default());
    r.density = FixedVec::new();
    assert!(a.decide(&r).is_err());
    let _: &[DensityComparison] = &a.query().comparisons;
}

#[test]
fn a_refused_reidemeister_move_still_files_i0_under_keyframe_0() {
    let mut a = Algorithm::new(HS, WS);
    let plan = a.query();
    assert_eq!(
        act(a.decide(&answer(&plan, Scene::default())).unwrap()).0,
        PrimitiveKind::Reidemeister
    );
    a.refused_outside();
    // The first query after the refusal (the re-pose's) stores I_0.
    let plan = a.query();
    assert_eq!(plan.store_keyframe, Some(0));
    let d = a.decide(&answer(&plan, Scene::default())).unwrap();
    assert_eq!(act(d).0, PrimitiveKind::RePoseTranslation);
    a.completed(true);
    assert_eq!(a.keyframe_scores.len(), 1);
    // The Node Deletion after the re-pose; its result is I_1, filed under 1.
    assert_eq!(a.query().store_keyframe, None, "I_0 is already stored");
    step(&mut a, Scene::default());
    assert_eq!(a.t_prime, 1);
    assert_eq!(a.query().store_keyframe, Some(1));
    step(&mut a, Scene::default());
    assert_eq!(a.keyframe_scores.len(), 2);
}

#[test]
fn a_grasp_outside_the_workspace_re_poses_once_then_ends() {
    // Without SPiDERMan there is no recovery: the episode ends (failure mode E).
    let mut a = after_node_deletions(HL, 1);
    let plan = a.query();
    a.decide(&answer(&plan, Scene::default())).unwrap();
    a.refused_outside();
    assert!(a.is_finished());
    assert_eq!(a.end, Some(EndReason::OutOfReach));

    // With SPiDERMan: a Re-Pose (Translation) first, whatever Eq. 6 says.
    let mut a = after_node_deletions(HS, 1);
    let plan = a.query();
    a.decide(&answer(&plan, Scene::default())).unwrap();
    a.refused_outside();
    let plan = a.query();
    let d = a.decide(&answer(&plan, Scene::default())).unwrap();
    assert_eq!(act(d).0, PrimitiveKind::RePoseTranslation);
    // The re-pose itself refused as well: give up.
    a.refused_outside();
    assert_eq!(a.end, Some(EndReason::OutOfReach));
}

#[test]
fn the_action_cap_holds_through_recoveries_and_refusals() {
    let ws = Workspace {
        max_actions: 6,
        ..WS
    };
    let mut a = Algorithm::new(HS, ws);
    step(&mut a, Scene::default());
    // Refused Node Deletion -> Re-Pose -> refused again ... must end by the cap or out of reach.
    let mut decisions = 0;
    while !a.is_finished() && decisions < 50 {
        let plan = a.query();
        match a.decide(&answer(&plan, Scene::default())).unwrap() {
            Decision::Act {
                primitive: PrimitiveKind::NodeDeletion,
                ..
            } => a.refused_outside(),
            Decision::Act { .. } => a.completed(true),
            Decision::Finish { .. } => break,
        }
        decisions += 1;
    }
    assert!(a.is_finished(), "still going after {decisions} decisions");
    assert!(a.actions <= 6);
    assert!(matches!(
        a.end,
        Some(EndReason::ActionCap | EndReason::OutOfReach)
    ));
}
