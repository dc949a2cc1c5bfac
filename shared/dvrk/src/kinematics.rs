//! dVRK PSM kinematics (Classic PSM, `share/kinematic/PSM.json`, modified DH): forward kinematics,
//! closed-form inverse kinematics (surgical_robotics_challenge's construction, with angles taken
//! by atan2 for accuracy), joint limits, the 45 mm RCM rule, and the two PSMs of the workcell
//! expressed in one table frame.
//!
//! Frames: each PSM's own frame has its origin at the remote centre of motion (RCM); at q = 0 the
//! tool points along -z. The table frame has its origin at the workspace centre on the table,
//! z up. Joint 3 (insertion) is in metres, the others in radians.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

pub type Joints = [f64; 6];

/// Distance from the RCM to the wrist pitch axis at q3 = 0 is L_TOOL - L_RCC (negative: the
/// wrist is above the RCM until the tool is inserted).
pub const L_RCC: f64 = 0.4318;
pub const L_TOOL: f64 = 0.4162;
/// Wrist pitch to wrist yaw.
pub const L_P2Y: f64 = 0.0091;

/// Joint limits (lower, upper), from the dVRK's PSM configuration.
pub const JOINT_LIMITS: [(f64, f64); 6] = [
    (-1.588, 1.588),
    (-0.925025, 0.925025),
    (0.0, 0.24),
    (-4.53786, 4.53786),
    (-1.39626, 1.39626),
    (-1.39626, 1.39626),
];
pub const JAW_LIMITS: (f64, f64) = (-0.698, 1.396);

/// The shaft end (wrist pitch axis) must be at least this far from the RCM (the dVRK refuses
/// Cartesian control closer: 45 mm, here without the dVRK's 2 mm tolerance).
pub const MIN_SHAFT_DEPTH: f64 = 0.045;

/// Velocity and acceleration limits (the dVRK's move_jp defaults, 1.5708 = pi/2): yaw, pitch
/// rad/s; insertion m/s; roll and wrist rad/s. The jaw shares the wrist's.
pub const VELOCITY_LIMITS: Joints = [FRAC_PI_2, FRAC_PI_2, 0.2, 18.85, 18.85, 18.85];
pub const ACCELERATION_LIMITS: Joints = [FRAC_PI_2, FRAC_PI_2, 0.2, 12.57, 12.57, 12.57];
pub const JAW_VELOCITY_LIMIT: f64 = 18.85;
pub const JAW_ACCELERATION_LIMIT: f64 = 12.57;

/// Tracking error beyond which the dVRK faults: yaw/pitch 0.5 rad, insertion 0.05 m, wrist 0.6 rad.
pub const TRACKING_TOLERANCE: Joints = [0.5, 0.5, 0.05, 0.6, 0.6, 0.6];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    #[error("pose holds a NaN or infinite value")]
    NotFinite,
    #[error(
        "the wrist would be {depth_mm:.1} mm from the RCM, closer than the {min_mm:.0} mm allowed"
    )]
    TooCloseToRcm { depth_mm: f64, min_mm: f64 },
    #[error("joint {joint} would be {value:.4}, outside [{lower:.4}, {upper:.4}]")]
    OutOfLimits {
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("degenerate pose: {0}")]
    Degenerate(&'static str),
}

/// One modified-DH link: Rx(alpha) Tx(a) Rz(theta) Tz(d).
fn link(alpha: f64, a: f64, theta: f64, d: f64) -> Isometry3<f64> {
    let rx = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    );
    let tx = Isometry3::translation(a, 0.0, 0.0);
    let rz = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    );
    let tz = Isometry3::translation(0.0, 0.0, d);
    rx * tx * rz * tz
}

/// The transform of link i (1-based) at joint value q.
fn link_transform(i: usize, q: f64) -> Isometry3<f64> {
    match i {
        1 => link(FRAC_PI_2, 0.0, q + FRAC_PI_2, 0.0),
        2 => link(-FRAC_PI_2, 0.0, q - FRAC_PI_2, 0.0),
        3 => link(FRAC_PI_2, 0.0, 0.0, q - L_RCC),
        4 => link(0.0, 0.0, q, L_TOOL),
        5 => link(-FRAC_PI_2, 0.0, q - FRAC_PI_2, 0.0),
        6 => link(-FRAC_PI_2, L_P2Y, q - FRAC_PI_2, 0.0),
        _ => Isometry3::identity(),
    }
}

fn tool_tip() -> Isometry3<f64> {
    let r = Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0);
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
    )
}

/// Forward kinematics of the first `n` joints (no tool tip transform).
fn fk_partial(q: &Joints, n: usize) -> Isometry3<f64> {
    (1..=n).fold(Isometry3::identity(), |t, i| {
        t * link_transform(i, q[i - 1])
    })
}

/// Tool-tip pose in the PSM's RCM frame.
pub fn forward(q: &Joints) -> Isometry3<f64> {
    fk_partial(q, 6) * tool_tip()
}

/// Signed angle from a to b about `up` (a, b perpendicular to `up`), by atan2: accurate near 0 and pi.
fn signed_angle(a: &Vector3<f64>, b: &Vector3<f64>, up: &Vector3<f64>) -> f64 {
    let cross = a.cross(b);
    let sin = cross.dot(&up.normalize());
    sin.atan2(a.dot(b))
}

/// Checks joints against the limits.
pub fn check_limits(q: &Joints) -> Result<(), KinematicsError> {
    for (joint, (&value, &(lower, upper))) in q.iter().zip(JOINT_LIMITS.iter()).enumerate() {
        if !value.is_finite() {
            return Err(KinematicsError::NotFinite);
        }
        if value < lower - 1e-12 || value > upper + 1e-12 {
            return Err(KinematicsError::OutOfLimits {
                joint: joint + 1,
                value,
                lower,
                upper,
            });
        }
    }
    Ok(())
}

/// Closed-form inverse kinematics of a tip pose in the RCM frame. The roll (joint 4) is unwrapped
/// to the solution nearest `seed[3]`. Refuses poses whose wrist is too close to the RCM and
/// solutions outside the joint limits.
pub fn inverse(pose: &Isometry3<f64>, seed: &Joints) -> Result<Joints, KinematicsError> {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    if !t.iter().chain(r.matrix().iter()).all(|v| v.is_finite()) {
        return Err(KinematicsError::NotFinite);
    }
    // 1. The RCM seen from the tip, without its component along the wrist-yaw axis (tip x).
    let mut d = -(r.transpose() * t);
    d.x = 0.0;
    let norm = d.norm();
    if norm < 1e-9 {
        return Err(KinematicsError::Degenerate(
            "the shaft would lie along the wrist-yaw axis",
        ));
    }
    let n = d / norm;
    // 2. Wrist point (wrist pitch axis) in the RCM frame.
    let w = t + L_P2Y * (r * n);
    let depth = w.norm();
    if depth < MIN_SHAFT_DEPTH {
        return Err(KinematicsError::TooCloseToRcm {
            depth_mm: depth * 1e3,
            min_mm: MIN_SHAFT_DEPTH * 1e3,
        });
    }
    // 3. The first three joints place the wrist.
    let q1 = w.x.atan2(-w.z);
    let q2 = -w.y.atan2((w.x * w.x + w.z * w.z).sqrt());
    let q3 = depth + L_RCC - L_TOOL;
    let mut q = [q1, q2, q3, 0.0, 0.0, 0.0];
    // 4. Roll: brings joint 5's axis perpendicular to both the shaft and the tip-wrist line.
    let t3 = fk_partial(&q, 3);
    let x_tip = r.matrix().column(0).into_owned();
    let tip_from_wrist = t - w;
    let r3 = t3.rotation.to_rotation_matrix();
    let (y3, z3) = (
        r3.matrix().column(1).into_owned(),
        r3.matrix().column(2).into_owned(),
    );
    let c = x_tip.cross(&tip_from_wrist);
    if c.norm() < 1e-12 {
        return Err(KinematicsError::Degenerate("wrist pitch undetermined"));
    }
    q[3] = signed_angle(&c, &y3, &(-z3));
    // 5. Wrist pitch.
    let t4 = t3 * link_transform(4, q[3]);
    let r4 = t4.rotation.to_rotation_matrix();
    let (y4, z4) = (
        r4.matrix().column(1).into_owned(),
        r4.matrix().column(2).into_owned(),
    );
    q[4] = signed_angle(&tip_from_wrist, &z4, &(-y4));
    // 6. Wrist yaw.
    let t5 = t4 * link_transform(5, q[4]);
    let r5 = t5.rotation.to_rotation_matrix();
    let (x5, y5) = (
        r5.matrix().column(0).into_owned(),
        r5.matrix().column(1).into_owned(),
    );
    let z_tip = r.matrix().column(2).into_owned();
    q[5] = signed_angle(&z_tip, &x5, &(-y5));
    q[3] = unwrap_near(q[3], seed[3], JOINT_LIMITS[3]);
    check_limits(&q)?;
    Ok(q)
}

/// The angle equal to `angle` modulo 2 pi that lies nearest `near`, preferring values inside
/// `limits` (the roll range spans more than a full turn).
fn unwrap_near(angle: f64, near: f64, limits: (f64, f64)) -> f64 {
    use std::f64::consts::TAU;
    let base = angle + TAU * ((near - angle) / TAU).round();
    [base, base - TAU, base + TAU]
        .into_iter()
        .filter(|v| *v >= limits.0 && *v <= limits.1)
        .min_by(|a, b| (a - near).abs().total_cmp(&(b - near).abs()))
        .unwrap_or(base)
}

/// Where one PSM stands: its RCM frame expressed in the table frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PsmMount {
    pub rcm_in_table: Isometry3<f64>,
}

impl PsmMount {
    /// A mount whose RCM sits at `rcm` (table frame, metres), its frame turned by `yaw` about the
    /// table normal; the tool points down the table normal at q = 0.
    pub fn new(rcm: [f64; 3], yaw: f64) -> Self {
        Self {
            rcm_in_table: Isometry3::from_parts(
                Translation3::new(rcm[0], rcm[1], rcm[2]),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            ),
        }
    }

    /// Tip pose in the table frame.
    pub fn forward(&self, q: &Joints) -> Isometry3<f64> {
        self.rcm_in_table * forward(q)
    }

    /// Joints for a tip pose given in the table frame.
    pub fn inverse(
        &self,
        tip_in_table: &Isometry3<f64>,
        seed: &Joints,
    ) -> Result<Joints, KinematicsError> {
        inverse(&(self.rcm_in_table.inverse() * tip_in_table), seed)
    }

    /// The RCM's position in the table frame.
    pub fn rcm(&self) -> Vector3<f64> {
        self.rcm_in_table.translation.vector
    }
}

/// A tip orientation for grasping on the table: the tool's z axis (pointing out of the jaws)
/// tilted `tilt` from the downward table normal, leaning towards azimuth `lean` (radians about
/// the table normal), with the jaws closing along the table direction `theta`.
pub fn grasp_orientation(theta: f64, tilt: f64, lean: f64) -> UnitQuaternion<f64> {
    let z = Vector3::new(
        tilt.sin() * lean.cos(),
        tilt.sin() * lean.sin(),
        -tilt.cos(),
    );
    let closing = Vector3::new(theta.cos(), theta.sin(), 0.0);
    // The jaws close along the tip's y axis: perpendicular to z, and seen from above (projected
    // on the table) exactly along theta. Lift `closing` out of the table plane until it is
    // perpendicular to z (z is never horizontal: the tilt stays well under 90 degrees).
    let y = (closing - Vector3::z() * (closing.dot(&z) / z.z)).normalize();
    let x = y.cross(&z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic uniform samples (xorshift), no extra dependency.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
        }
    }

    fn random_joints(rng: &mut Rng) -> Joints {
        let mut q = [0.0; 6];
        for (j, v) in q.iter_mut().enumerate() {
            let (lo, hi) = JOINT_LIMITS[j];
            *v = rng.uniform(lo, hi);
        }
        // Keep the wrist past the RCM rule.
        q[2] = q[2].max(MIN_SHAFT_DEPTH + L_RCC - L_TOOL + 1e-3);
        q
    }

    fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        let dp = (a.translation.vector - b.translation.vector).norm();
        let dr = a.rotation.angle_to(&b.rotation);
        dp.max(dr)
    }

    #[test]
    fn tip_at_zero_sits_above_the_rcm_and_insertion_moves_it_down() {
        let p0 = forward(&[0.0; 6]).translation.vector;
        assert!(p0.x.abs() < 1e-12 && p0.y.abs() < 1e-12);
        assert!((p0.z - (L_RCC - L_TOOL - L_P2Y)).abs() < 1e-12, "{p0}");
        let p1 = forward(&[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]).translation.vector;
        assert!((p1.z - (p0.z - 0.1)).abs() < 1e-12);
    }

    #[test]
    fn fk_ik_round_trip_over_random_configurations() {
        let mut rng = Rng(0x2545f4914f6cdd1d);
        let mut worst_joint: f64 = 0.0;
        let mut worst_pose: f64 = 0.0;
        for _ in 0..20_000 {
            let q = random_joints(&mut rng);
            let pose = forward(&q);
            // A seed within half a turn of the true roll.
            let mut seed = q;
            seed[3] += rng.uniform(-3.0, 3.0);
            let back = inverse(&pose, &seed).unwrap_or_else(|e| panic!("{q:?}: {e}"));
            worst_pose = worst_pose.max(pose_error(&forward(&back), &pose));
            for j in 0..6 {
                worst_joint = worst_joint.max((back[j] - q[j]).abs());
            }
        }
        assert!(worst_pose < 1e-9, "pose error {worst_pose}");
        assert!(worst_joint < 1e-9, "joint error {worst_joint}");
    }

    #[test]
    fn roll_is_unwrapped_to_the_nearest_turn() {
        let q = [0.1, -0.2, 0.12, -2.5, 0.3, -0.2];
        let pose = forward(&q);
        let mut seed = q;
        seed[3] = -2.5 + std::f64::consts::TAU; // = 3.78, inside the roll limits
        let back = inverse(&pose, &seed).unwrap();
        assert!((back[3] - seed[3]).abs() < 1e-9, "{}", back[3]);
        assert!(pose_error(&forward(&back), &pose) < 1e-9);
    }

    #[test]
    fn rcm_rule_limits_and_degenerate_poses_are_refused() {
        // Insertion too shallow: the wrist is under 45 mm from the RCM.
        let shallow = forward(&[0.0, 0.0, 0.05, 0.0, 0.0, 0.0]);
        assert!(matches!(
            inverse(&shallow, &[0.0; 6]),
            Err(KinematicsError::TooCloseToRcm { .. })
        ));
        // Far beyond the insertion range.
        let far = Isometry3::translation(0.0, 0.0, -0.5) * forward(&[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]);
        assert!(matches!(
            inverse(&far, &[0.0; 6]),
            Err(KinematicsError::OutOfLimits { joint: 3, .. })
        ));
        // A tip orientation the wrist cannot take (tool pointing back up the shaft).
        let up = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, -0.12),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.0),
        );
        assert!(inverse(&up, &[0.0; 6]).is_err());
        let nan = Isometry3::translation(f64::NAN, 0.0, -0.1);
        assert_eq!(inverse(&nan, &[0.0; 6]), Err(KinematicsError::NotFinite));
        assert!(matches!(
            check_limits(&[2.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
            Err(KinematicsError::OutOfLimits { joint: 1, .. })
        ));
    }

    #[test]
    fn grasp_orientation_points_down_tilted_with_jaws_across_theta() {
        let q = grasp_orientation(0.7, 30f64.to_radians(), 0.0);
        let r = q.to_rotation_matrix();
        let z = r.matrix().column(2).into_owned();
        assert!((z.dot(&-Vector3::z()) - 30f64.to_radians().cos()).abs() < 1e-12);
        let y = r.matrix().column(1).into_owned();
        let azimuth = y.y.atan2(y.x);
        assert!((azimuth - 0.7).abs() < 1e-9, "{azimuth}");
    }
}

/// The two PSMs of the workcell in the table frame, with their home poses.
#[derive(Debug, Clone, PartialEq)]
pub struct Workcell {
    /// Indexed by arm side: left, right.
    pub mounts: [PsmMount; 2],
    pub home_poses: [Isometry3<f64>; 2],
    pub home_joints: [Joints; 2],
    pub approach_tilt: f64,
}

/// Where the two PSMs stand and rest, as the `[arm]` configuration gives it (indexed by arm
/// side: left, right). A plain description, so this crate needs no configuration parser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkcellGeometry {
    /// Each RCM's position in the table frame.
    pub rcm_m: [[f64; 3]; 2],
    /// Each base's yaw about the table's z axis.
    pub base_yaw_deg: [f64; 2],
    /// Each tool tip's home position in the table frame.
    pub home_m: [[f64; 3]; 2],
    /// The approach tilt of every grasp (the paper's 30 degrees).
    pub approach_tilt_deg: f64,
}

impl Workcell {
    /// Builds the workcell; fails when a home pose is unreachable.
    pub fn new(arm: &WorkcellGeometry) -> Result<Self, KinematicsError> {
        let mounts = [0, 1].map(|i| PsmMount::new(arm.rcm_m[i], arm.base_yaw_deg[i].to_radians()));
        let approach_tilt = arm.approach_tilt_deg.to_radians();
        let mut cell = Self {
            mounts,
            home_poses: [Isometry3::identity(); 2],
            home_joints: [[0.0; 6]; 2],
            approach_tilt,
        };
        for side in 0..2 {
            let [x, y, z] = arm.home_m[side];
            // At home the tool points straight down with the jaws closing along the table's y
            // axis: seen from the camera above, a vertical tool grows only outwards with height,
            // so a home just outside the view keeps the whole tool out of it (a tilted tool's
            // shaft would lean back into the view).
            let pose = Isometry3::from_parts(
                Translation3::new(x, y, z),
                grasp_orientation(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
            );
            cell.home_joints[side] = cell.solve(side, &pose, &[0.0, 0.0, 0.1, 0.0, 0.0, 0.0])?;
            cell.home_poses[side] = pose;
        }
        Ok(cell)
    }

    /// The tool pose for a tip at (x, y, z) in the table frame with the jaws closing along
    /// `theta`, tilted by the approach tilt and leaning away from the arm's RCM (the tool comes
    /// in from its own side, the least wrist bend).
    pub fn tool_pose(&self, side: usize, x: f64, y: f64, z: f64, theta: f64) -> Isometry3<f64> {
        let rcm = self.mounts[side].rcm();
        let (dx, dy) = (x - rcm.x, y - rcm.y);
        let lean = if dx.hypot(dy) > 1e-6 {
            dy.atan2(dx)
        } else {
            self.mounts[side].rcm_in_table.rotation.euler_angles().2
        };
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            grasp_orientation(theta, self.approach_tilt, lean),
        )
    }

    /// Joints for a tip pose of arm `side`. The jaws are symmetric, so the pose turned half a
    /// turn about the tool axis grasps the same way: the solution nearer `seed` is taken.
    pub fn solve(
        &self,
        side: usize,
        pose: &Isometry3<f64>,
        seed: &Joints,
    ) -> Result<Joints, KinematicsError> {
        let flipped =
            pose * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        let mount = &self.mounts[side];
        let candidates = [mount.inverse(pose, seed), mount.inverse(&flipped, seed)];
        let distance = |q: &Joints| -> f64 {
            q.iter()
                .zip(seed.iter())
                .enumerate()
                .map(|(j, (a, b))| ((a - b) / VELOCITY_LIMITS[j]).powi(2))
                .sum()
        };
        match candidates {
            [Ok(a), Ok(b)] => Ok(if distance(&a) <= distance(&b) { a } else { b }),
            [Ok(a), Err(_)] | [Err(_), Ok(a)] => Ok(a),
            [Err(e), Err(_)] => Err(e),
        }
    }
}

#[cfg(test)]
mod workcell_tests {
    use super::*;
    use stack_config::StackConfig;

    #[test]
    /// The paper assumes the whole cable within reach: every point of the box's floor (the
    /// workspace's table area, walls included) is reached by both arms with the 30 degree
    /// approach at every grasp angle in 15 degree steps, at grasp and at lift height.
    fn default_workcell_reaches_the_whole_box_with_the_tilted_tool() {
        let config = StackConfig::defaults().unwrap();
        let a = &config.arm;
        let cell = Workcell::new(&WorkcellGeometry {
            rcm_m: a.rcm_m,
            base_yaw_deg: a.base_yaw_deg,
            home_m: a.home_m,
            approach_tilt_deg: a.approach_tilt_deg,
        })
        .unwrap();
        let t = config.workspace.table;
        let heights = [
            config.arm.grasp_height_m,
            config.arm.grasp_height_m + config.arm.lift_height_m,
        ];
        let mut checked = 0;
        for side in 0..2 {
            for ix in 0..=20 {
                for iy in 0..=12 {
                    for it in 0..12 {
                        for &z in &heights {
                            let x = t.x_min + (t.x_max - t.x_min) * ix as f64 / 20.0;
                            let y = t.y_min + (t.y_max - t.y_min) * iy as f64 / 12.0;
                            let theta = (it as f64 * 15.0).to_radians();
                            let pose = cell.tool_pose(side, x, y, z, theta);
                            let q = cell
                                .solve(side, &pose, &cell.home_joints[side])
                                .unwrap_or_else(|e| {
                                    panic!(
                                        "arm {side} ({x:.3}, {y:.3}, {z:.3}) theta {theta:.2}: {e}"
                                    )
                                });
                            let back = cell.mounts[side].forward(&q);
                            assert!(
                                (back.translation.vector - pose.translation.vector).norm() < 1e-9
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert_eq!(checked, 2 * 21 * 13 * 12 * 2);
        // Home tips lie outside the camera's view (0.24 x 0.18 m at the table); that no pixel
        // of the tools shows there is world/tests/homes.rs, through the renderer.
        for home in &cell.home_poses {
            assert!(home.translation.x.abs() > 0.12);
        }
    }
}
