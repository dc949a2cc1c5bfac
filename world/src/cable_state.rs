//! The world's ground truth as the `CableState` message the simulated camera renders.

use bus::messages::{CABLE_MAX_NODES, CableNode, CableState, GripperPose};
use sim::grasp::ToolPose;
use sim::world::World;

/// Writes the world's state into `out` (a loaned sample): nodes, radius, seed, what each jaw
/// holds, and the tool tips. A cable longer than the message holds is cut at its capacity
/// (the knot generator never makes one).
pub fn write_cable_state(
    world: &World,
    seq: u64,
    episode_id: u64,
    published_ns: u64,
    out: &mut CableState,
) {
    out.seq = seq;
    out.sim_time_ns = (world.time_s() * 1e9) as u64;
    out.published_ns = published_ns;
    out.episode_id = episode_id;
    out.seed = world.seed();
    out.radius_m = world.cable().params().radius as f32;
    out.nodes.clear();
    for p in world.positions().iter().take(CABLE_MAX_NODES) {
        // Cannot fail: at most CABLE_MAX_NODES are pushed.
        let _ = out.nodes.push(CableNode {
            position: p.map(|c| c as f32),
        });
    }
    for (side, tool) in world.tools().into_iter().enumerate() {
        let jaw = world.jaw(side);
        out.held_by[side] = jaw.held_node().map_or(-1, |i| i as i32);
        out.wedged[side] = jaw.is_wedged() as u32;
        out.grippers[side] = tool.map(gripper_pose).unwrap_or_default();
    }
}

fn gripper_pose(t: ToolPose) -> GripperPose {
    let f = |v: [f64; 3]| v.map(|c| c as f32);
    GripperPose {
        tip: f(t.tip),
        approach: f(t.approach()),
        closing: f(t.closing()),
        jaw_angle_rad: t.jaw_angle.max(0.0) as f32,
    }
}
