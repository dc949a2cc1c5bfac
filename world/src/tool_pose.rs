//! Where a simulated tool is: the PSM kinematics from joints to the pose the simulated world
//! takes, shared by the world process and the lock-step simulation.

use dvrk::kinematics::{Joints, PsmMount};
use sim::grasp::ToolPose;

/// The tool pose of an arm in the table frame from its joints and jaw opening.
pub fn tool_pose(mount: &PsmMount, q: &Joints, jaw: f64) -> ToolPose {
    let pose = mount.forward(q);
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let col = |c: usize| [m[(0, c)], m[(1, c)], m[(2, c)]];
    let t = pose.translation.vector;
    ToolPose {
        tip: [t.x, t.y, t.z],
        rot: [col(0), col(1), col(2)],
        jaw_angle: jaw,
    }
}
