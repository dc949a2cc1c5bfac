//! From the planner's pixel actions to the arm's table-frame command (Eq. 2 in metres and
//! radians) through the stack's calibration, with every target checked against the table
//! workspace before anything is sent.

use bus::messages::{ArmAction, ArmCommand, ArmSide, PixelPoint, PrimitiveKind, TableBounds};
use calibration::Calibration;
use stack_config::StackConfig;

use crate::algorithm::PixelAction;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("{side:?} arm: grasp pixel ({x:.0}, {y:.0}) is outside the table workspace")]
    GraspOutside { side: ArmSide, x: f32, y: f32 },
    #[error("{side:?} arm: pixel ({x:.1}, {y:.1}) does not map to the table: {detail}")]
    Unmappable {
        side: ArmSide,
        x: f32,
        y: f32,
        detail: String,
    },
}

pub struct Commander {
    calibration: Calibration,
    bounds: TableBounds,
    /// The jaws' pixels at the arms' home poses (g_l, g_r of Eq. 5).
    pub gripper_px: [PixelPoint; 2],
}

impl Commander {
    pub fn new(config: &StackConfig) -> Self {
        let calibration = config.table_map.clone();
        let gripper_px = [0, 1].map(|i| {
            let h = config.arm.home_m[i];
            calibration
                .table_to_pixel(h[0], h[1])
                .map(|[u, v]| PixelPoint::new(u as f32, v as f32))
                .unwrap_or(PixelPoint::new(-1e4, -1e4))
        });
        Self {
            calibration,
            bounds: config.workspace.table,
            gripper_px,
        }
    }

    fn table(&self, side: ArmSide, p: PixelPoint) -> Result<[f64; 2], CommandError> {
        self.calibration
            .pixel_to_table(p.x as f64, p.y as f64)
            .map(|t| [t.x, t.y])
            .map_err(|e| CommandError::Unmappable {
                side,
                x: p.x,
                y: p.y,
                detail: e.to_string(),
            })
    }

    /// The table-frame direction of the image direction `deg` at pixel `at`, radians.
    fn table_angle(&self, side: ArmSide, at: PixelPoint, deg: f32) -> Result<f64, CommandError> {
        let a = (deg as f64).to_radians();
        let ahead = PixelPoint::new(
            at.x + (10.0 * a.cos()) as f32,
            at.y + (10.0 * a.sin()) as f32,
        );
        let (p, q) = (self.table(side, at)?, self.table(side, ahead)?);
        Ok((q[1] - p[1]).atan2(q[0] - p[0]))
    }

    /// One arm's action in table coordinates. A grasp outside the workspace is refused; a
    /// release point outside it is pulled back onto its edge (the arm would refuse it, and a
    /// shorter pull still loosens the cable).
    pub fn arm_action(&self, side: ArmSide, a: &PixelAction) -> Result<ArmAction, CommandError> {
        let [x, y] = self.table(side, a.grasp_px)?;
        if !self.bounds.contains(x, y) {
            return Err(CommandError::GraspOutside {
                side,
                x: a.grasp_px.x,
                y: a.grasp_px.y,
            });
        }
        let end_px = PixelPoint::new(a.grasp_px.x + a.move_px[0], a.grasp_px.y + a.move_px[1]);
        let [ex, ey] = if a.move_px == [0.0, 0.0] {
            [x, y]
        } else {
            self.table(side, end_px)?
        };
        let b = &self.bounds;
        let (ex, ey) = (ex.clamp(b.x_min, b.x_max), ey.clamp(b.y_min, b.y_max));
        let theta = self.table_angle(side, a.grasp_px, a.angle_deg)?;
        let dtheta = if a.rotate_deg == 0.0 {
            0.0
        } else {
            let turned = self.table_angle(side, a.grasp_px, a.angle_deg + a.rotate_deg)?;
            // The turn in the table frame, with the image's sense (a mirrored calibration
            // reverses it); 180 degrees stays 180.
            let mut d = turned - theta;
            while d <= -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            if (a.rotate_deg.abs() - 180.0).abs() < 1e-3 {
                std::f64::consts::PI
            } else {
                d
            }
        };
        Ok(ArmAction {
            active: 1,
            x_m: x,
            y_m: y,
            theta_rad: theta,
            dx_m: ex - x,
            dy_m: ey - y,
            dtheta_rad: dtheta,
            grasp: a.grasp as u32,
            z_m: 0.0,
        })
    }

    /// The command for a decided primitive.
    pub fn command(
        &self,
        command_id: u64,
        episode_id: u64,
        primitive: PrimitiveKind,
        arms: &[Option<PixelAction>; 2],
        based_on_frame_seq: u64,
        issued_ns: u64,
    ) -> Result<ArmCommand, CommandError> {
        let mut actions = [ArmAction::default(); 2];
        for side in ArmSide::ALL {
            if let Some(a) = &arms[side.code() as usize] {
                actions[side.code() as usize] = self.arm_action(*side, a)?;
            }
        }
        Ok(ArmCommand {
            command_id,
            episode_id,
            issued_ns,
            primitive: primitive.code(),
            based_on_frame_seq,
            actions,
        })
    }

    pub fn bounds(&self) -> &TableBounds {
        &self.bounds
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn commander() -> Commander {
        Commander::new(&StackConfig::defaults().unwrap())
    }

    fn action(x: f32, y: f32, angle: f32, mv: [f32; 2]) -> PixelAction {
        PixelAction {
            grasp_px: PixelPoint::new(x, y),
            angle_deg: angle,
            move_px: mv,
            rotate_deg: 0.0,
            grasp: true,
        }
    }

    #[test]
    fn the_jaws_pixels_are_the_homes_through_the_calibration_outside_the_image() {
        // g_l, g_r of Eq. 5: at home the tools are out of the camera's view, so their pixels
        // lie outside the 640x480 frame (the wedge check only measures distances to them).
        let config = StackConfig::defaults().unwrap();
        let c = commander();
        for (side, g) in c.gripper_px.iter().enumerate() {
            let h = config.arm.home_m[side];
            let [u, v] = config.calibration.table_to_pixel(h[0], h[1]).unwrap();
            assert!((g.x as f64 - u).abs() < 1e-3 && (g.y as f64 - v).abs() < 1e-3);
            assert!(
                !(0.0..640.0).contains(&g.x),
                "arm {side}: {g:?} in the image"
            );
        }
        assert!(c.gripper_px[0].x < 0.0 && c.gripper_px[1].x > 640.0);
    }

    #[test]
    fn pixels_become_table_metres_and_radians() {
        let c = commander();
        let config = StackConfig::defaults().unwrap();
        let a = c
            .arm_action(ArmSide::Left, &action(320.0, 240.0, 0.0, [60.0, 0.0]))
            .unwrap();
        let centre = config.calibration.pixel_to_table(320.0, 240.0).unwrap();
        assert!((a.x_m - centre.x).abs() < 1e-9 && (a.y_m - centre.y).abs() < 1e-9);
        // 60 px at about 2667 px/m is about 2.25 cm.
        let moved = a.dx_m.hypot(a.dy_m);
        assert!((moved - 60.0 / 2666.7).abs() < 2e-3, "{moved}");
        // The image x axis and the move have the same table direction.
        assert!((a.dy_m.atan2(a.dx_m) - a.theta_rad).abs() < 1e-6);
        // 90 degrees apart in the image stays 90 apart on the table.
        let b = c
            .arm_action(ArmSide::Left, &action(320.0, 240.0, 90.0, [0.0, 0.0]))
            .unwrap();
        let d = (b.theta_rad - a.theta_rad).rem_euclid(std::f64::consts::PI);
        assert!((d - std::f64::consts::FRAC_PI_2).abs() < 1e-3, "{d}");
        assert_eq!((b.dx_m, b.dy_m), (0.0, 0.0));
    }

    #[test]
    fn targets_are_checked_against_the_workspace() {
        let c = commander();
        let far = action(-5000.0, 240.0, 0.0, [0.0, 0.0]);
        assert!(matches!(
            c.arm_action(ArmSide::Right, &far),
            Err(CommandError::GraspOutside { .. })
        ));
        // A release far outside is pulled back to the edge: the command passes the arm's check.
        let a = c
            .arm_action(ArmSide::Left, &action(320.0, 240.0, 0.0, [5000.0, 0.0]))
            .unwrap();
        let cmd = ArmCommand {
            command_id: 1,
            primitive: PrimitiveKind::NodeDeletion.code(),
            actions: [a, ArmAction::default()],
            ..Default::default()
        };
        assert!(cmd.validate(c.bounds()).is_ok());
        let b = c.bounds();
        let (ex, ey) = (a.x_m + a.dx_m, a.y_m + a.dy_m);
        assert!(
            (ex - b.x_min).abs() < 1e-12
                || (ex - b.x_max).abs() < 1e-12
                || (ey - b.y_min).abs() < 1e-12
                || (ey - b.y_max).abs() < 1e-12
        );
    }

    #[test]
    fn half_turns_stay_half_turns() {
        let c = commander();
        let mut a = action(320.0, 240.0, 30.0, [10.0, 0.0]);
        a.rotate_deg = 180.0;
        let t = c.arm_action(ArmSide::Right, &a).unwrap();
        assert!((t.dtheta_rad - std::f64::consts::PI).abs() < 1e-9);
    }
}
