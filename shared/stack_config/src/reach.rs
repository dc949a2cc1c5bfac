//! The workcell rule across sections: every point of the box floor is reachable by both arms
//! with the approach tilt at every grasp angle, at grasp and lift heights. Checked here so that
//! a box the arms cannot cover is refused at start, not by a primitive mid-episode.

use bus::messages::TableBounds;
use dvrk::kinematics::{Workcell, WorkcellGeometry};

use crate::{ArmConfig, ConfigError, ConfigErrorKind};

/// Grid over the floor (corners and edges included) and grasp angles every 15 degrees.
const STEPS_X: usize = 10;
const STEPS_Y: usize = 6;
const ANGLES: usize = 12;

pub(crate) fn check_box(arm: &ArmConfig, t: &TableBounds) -> Result<(), ConfigError> {
    let cell = Workcell::new(&WorkcellGeometry {
        rcm_m: arm.rcm_m,
        base_yaw_deg: arm.base_yaw_deg,
        home_m: arm.home_m,
        approach_tilt_deg: arm.approach_tilt_deg,
    })
    .map_err(|e| {
        ConfigError::new(
            ConfigErrorKind::Inconsistent,
            "arm.left_home_m",
            format!("{:?} / {:?}", arm.home_m[0], arm.home_m[1]),
            format!("both home poses must be reachable: {e}"),
        )
    })?;
    let heights = [arm.grasp_height_m, arm.grasp_height_m + arm.lift_height_m];
    for side in 0..2 {
        for ix in 0..=STEPS_X {
            for iy in 0..=STEPS_Y {
                let x = t.x_min + (t.x_max - t.x_min) * ix as f64 / STEPS_X as f64;
                let y = t.y_min + (t.y_max - t.y_min) * iy as f64 / STEPS_Y as f64;
                for it in 0..ANGLES {
                    let theta = (it as f64 * 180.0 / ANGLES as f64).to_radians();
                    for &z in &heights {
                        let pose = cell.tool_pose(side, x, y, z, theta);
                        if let Err(e) = cell.solve(side, &pose, &cell.home_joints[side]) {
                            // Name the wall nearest the point: moving it in is the fix.
                            let (key, value) = nearest_wall(t, x, y);
                            return Err(ConfigError::new(
                                ConfigErrorKind::Inconsistent,
                                key,
                                value,
                                format!(
                                    "every point of the box floor must be reachable by both arms at every grasp angle: the {} arm cannot reach ({x:.3}, {y:.3}, {z:.3}) m at {:.0} degrees ({e})",
                                    ["left", "right"][side],
                                    theta.to_degrees()
                                ),
                            ));
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

fn nearest_wall(t: &TableBounds, x: f64, y: f64) -> (&'static str, f64) {
    [
        ("workspace.table_x_min_m", t.x_min, (x - t.x_min).abs()),
        ("workspace.table_x_max_m", t.x_max, (x - t.x_max).abs()),
        ("workspace.table_y_min_m", t.y_min, (y - t.y_min).abs()),
        ("workspace.table_y_max_m", t.y_max, (y - t.y_max).abs()),
    ]
    .into_iter()
    .min_by(|a, b| a.2.total_cmp(&b.2))
    .map(|(k, v, _)| (k, v))
    .unwrap_or(("workspace.table_x_min_m", t.x_min))
}
