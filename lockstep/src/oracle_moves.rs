//! The BRUCE oracle's next Node Deletion as the arm command arm_proc executes: the ground-truth
//! supervisor acting through the real primitives. Dataset generation uses it to walk knots along
//! untangling sequences; the Node Deletion test uses it to check the simulated grippers.

use bus::messages::{ArmAction, ArmCommand, PrimitiveKind};
use sim::Point;
use sim::oracle::bruce;

/// How far the pull arm draws the cable away from the hold point (the paper's fixed n), m.
pub const PULL_DISTANCE_M: f64 = 0.03;

/// Jaws closing across the cable at sphere `i`: the cable's direction there plus 90 degrees.
pub fn across(points: &[Point], i: usize) -> f64 {
    let (a, b) = (
        points[i.saturating_sub(2)],
        points[(i + 2).min(points.len() - 1)],
    );
    (b[1] - a[1]).atan2(b[0] - a[0]) + std::f64::consts::FRAC_PI_2
}

/// The oracle's Node Deletion on the cable `points` of sphere radius `radius`, or None when no
/// under-crossing is left (or there is no cable). Sec. IV-B: the left arm pulls, the right arm
/// holds.
pub fn node_deletion_command(points: &[Point], radius: f64, command_id: u64) -> Option<ArmCommand> {
    let nd = bruce(points, radius).ok()?.node_deletion?;
    let (pull, hold) = (nd.pull, nd.hold);
    let away = [pull[0] - hold[0], pull[1] - hold[1]];
    let len = away[0].hypot(away[1]).max(1e-9);
    let action = |p: Point, theta: f64, d: [f64; 2]| ArmAction {
        active: 1,
        x_m: p[0],
        y_m: p[1],
        theta_rad: theta,
        dx_m: d[0],
        dy_m: d[1],
        dtheta_rad: 0.0,
        grasp: 1,
        z_m: 0.0,
    };
    Some(ArmCommand {
        command_id,
        primitive: PrimitiveKind::NodeDeletion.code(),
        actions: [
            action(
                pull,
                across(points, nd.pull_index),
                [
                    away[0] / len * PULL_DISTANCE_M,
                    away[1] / len * PULL_DISTANCE_M,
                ],
            ),
            action(hold, across(points, nd.hold_index), [0.0, 0.0]),
        ],
        ..Default::default()
    })
}
