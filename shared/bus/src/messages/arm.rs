//! Planner -> arm commands (the paper's Eq. 2, in table coordinates) and the arm's state.

use iceoryx2::prelude::*;

use super::wire_enum;
use crate::fixed::FixedStr;

wire_enum! {
    /// The primitives of the paper (Sec. IV-B, V-B) plus the two housekeeping moves.
    PrimitiveKind, "primitive" {
        /// Both arms to their home poses outside the camera's view.
        Home = 0,
        /// Stay where the arms are.
        Hold = 1,
        Reidemeister = 2,
        NodeDeletion = 3,
        RePoseRotation = 4,
        RePoseTranslation = 5,
        /// The wedged arm brings the stuck cable to w_c and releases it.
        WedgedRecoveryRelease = 6,
        /// The other arm holds the far point while the wedged arm returns home.
        WedgedRecoveryRetreat = 7,
        /// Clears a latched fault; the arm starts again from its measured joints.
        ResetFault = 8,
        /// Camera registration: each active arm's tool tip to (x, y) at z above the table,
        /// leaning as for a grasp there with the jaws open along theta, and held there so the
        /// camera sees the marker on it (dx, dy, dtheta and grasp unused).
        ShowMarker = 9,
    }
}

wire_enum! {
    /// Which PSM.
    ArmSide, "arm side" {
        Left = 0,
        Right = 1,
    }
}

/// One arm's action, Eq. 2: grasp at (x, y) with the jaw closing at angle theta about the table
/// normal, lift, move by (dx, dy), rotate by dtheta, lower, release. Table frame, metres and
/// radians. `grasp` = 0 moves between the points without grasping.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ArmAction {
    /// 1 when this arm takes part in the primitive; 0 leaves it at its home pose.
    pub active: u32,
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
    pub dx_m: f64,
    pub dy_m: f64,
    pub dtheta_rad: f64,
    pub grasp: u32,
    /// ShowMarker only: the tip's height above the table, metres, within
    /// [`SHOW_MARKER_HEIGHT_M`] (the other primitives grasp at `arm.grasp_height_m`).
    pub z_m: f64,
}

/// The heights a ShowMarker may hold a tool at, metres above the table: clear of the cable,
/// within the camera's view.
pub const SHOW_MARKER_HEIGHT_M: (f64, f64) = (0.01, 0.08);

impl ArmAction {
    pub fn is_finite(&self) -> bool {
        [
            self.x_m,
            self.y_m,
            self.theta_rad,
            self.dx_m,
            self.dy_m,
            self.dtheta_rad,
            self.z_m,
        ]
        .iter()
        .all(|v| v.is_finite())
    }

    /// Holding, as Eq. 2 defines it: no displacement.
    pub fn is_hold(&self) -> bool {
        self.dx_m == 0.0 && self.dy_m == 0.0
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ArmCommand {
    /// Unique per planner episode, increasing; the arm executes each id at most once.
    pub command_id: u64,
    pub episode_id: u64,
    pub issued_ns: u64,
    /// A [`PrimitiveKind`] code.
    pub primitive: u32,
    /// Sequence number of the frame the perception behind this command was computed on.
    pub based_on_frame_seq: u64,
    /// Indexed by [`ArmSide`] code.
    pub actions: [ArmAction; 2],
}

/// The reachable table area, metres, in the table frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableBounds {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
}

impl TableBounds {
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (self.x_min..=self.x_max).contains(&x) && (self.y_min..=self.y_max).contains(&y)
    }
}

/// Why a command is refused; the arm reports it in [`ArmState`] and does not move.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandRejection {
    #[error("command {command_id}: unknown primitive code {code}")]
    UnknownPrimitive { command_id: u64, code: u32 },
    #[error("command {command_id}: {side:?} action holds a NaN or infinite value")]
    NotFinite { command_id: u64, side: ArmSide },
    #[error("command {command_id}: {side:?} {flag} flag {value}, expected 0 or 1")]
    BadFlag {
        command_id: u64,
        side: ArmSide,
        flag: &'static str,
        value: u32,
    },
    #[error(
        "command {command_id}: {side:?} {what} ({x:.4}, {y:.4}) m is outside the table workspace"
    )]
    OutsideWorkspace {
        command_id: u64,
        side: ArmSide,
        what: &'static str,
        x: f64,
        y: f64,
    },
    #[error(
        "command {command_id}: {side:?} ShowMarker height {z_m:.4} m is outside [{}, {}] m",
        SHOW_MARKER_HEIGHT_M.0,
        SHOW_MARKER_HEIGHT_M.1
    )]
    BadHeight {
        command_id: u64,
        side: ArmSide,
        z_m: f64,
    },
}

impl ArmCommand {
    pub fn kind(&self) -> Result<PrimitiveKind, CommandRejection> {
        PrimitiveKind::try_from(self.primitive).map_err(|e| CommandRejection::UnknownPrimitive {
            command_id: self.command_id,
            code: e.code,
        })
    }

    /// Everything a command can be refused for without kinematics: codes, finiteness, flags,
    /// grasp and release points inside the table workspace.
    pub fn validate(&self, bounds: &TableBounds) -> Result<PrimitiveKind, CommandRejection> {
        let kind = self.kind()?;
        for side in ArmSide::ALL {
            let a = &self.actions[side.code() as usize];
            let command_id = self.command_id;
            for (flag, value) in [("active", a.active), ("grasp", a.grasp)] {
                if value > 1 {
                    return Err(CommandRejection::BadFlag {
                        command_id,
                        side: *side,
                        flag,
                        value,
                    });
                }
            }
            if a.active == 0 {
                continue;
            }
            if !a.is_finite() {
                return Err(CommandRejection::NotFinite {
                    command_id,
                    side: *side,
                });
            }
            if kind == PrimitiveKind::ShowMarker
                && !(SHOW_MARKER_HEIGHT_M.0..=SHOW_MARKER_HEIGHT_M.1).contains(&a.z_m)
            {
                return Err(CommandRejection::BadHeight {
                    command_id,
                    side: *side,
                    z_m: a.z_m,
                });
            }
            let points = [
                ("grasp point", a.x_m, a.y_m),
                ("release point", a.x_m + a.dx_m, a.y_m + a.dy_m),
            ];
            for (what, x, y) in points {
                if !bounds.contains(x, y) {
                    return Err(CommandRejection::OutsideWorkspace {
                        command_id,
                        side: *side,
                        what,
                        x,
                        y,
                    });
                }
            }
        }
        Ok(kind)
    }
}

wire_enum! {
    /// What the arm is doing.
    ArmStatus, "arm status" {
        Idle = 0,
        Busy = 1,
        /// `command_id` finished.
        Done = 2,
        /// Holding position until an explicit reset; `fault_kind` and `fault_reason` say why.
        Fault = 3,
    }
}

wire_enum! {
    /// Which safety rule latched the arm's fault, for a reader that acts on it (the reason's
    /// text is for people).
    FaultKind, "fault kind" {
        /// No fault latched.
        NoFault = 0,
        /// The robot's measurements stopped coming (a silent robot, or a stalled VM host): the
        /// one fault that may clear by itself, so a reset and a retry are worth it.
        MeasurementGap = 1,
        /// A joint strayed beyond the dVRK's tracking tolerance.
        TrackingError = 2,
        /// The trajectory gave a NaN or infinite setpoint.
        NonFiniteSetpoint = 3,
        /// Reported from outside the loop (the planner died during a primitive).
        External = 4,
        /// The robot link's measurements were refused, several in a row, as no robot could
        /// produce them (a jump beyond the velocity limits, a joint past its limits).
        ImplausibleMeasurement = 5,
    }
}

wire_enum! {
    /// Why the arm refused a command without moving, for a reader that acts on it (the
    /// reason's text is for people).
    RejectionKind, "rejection kind" {
        /// No command refused yet.
        NoRejection = 0,
        /// The command itself is invalid: an unknown primitive, a NaN, a bad flag.
        Invalid = 1,
        /// A grasp or release point outside the table workspace (or a ShowMarker's height
        /// outside its range).
        OutsideWorkspace = 2,
        /// Issued too long ago.
        Stale = 3,
        /// No measurement from the robot yet: nothing may be commanded.
        NoMeasurement = 4,
        /// The arm holds a latched fault: a ResetFault must come first.
        Faulted = 5,
        /// Busy with another command.
        Busy = 6,
        /// Its motion cannot be planned from where the arms are (reach, joint limits).
        Unplannable = 7,
        /// The loop's input queue is full.
        QueueFull = 8,
    }
}

impl CommandRejection {
    /// The kind of refusal this is.
    pub fn kind(&self) -> RejectionKind {
        match self {
            CommandRejection::OutsideWorkspace { .. } | CommandRejection::BadHeight { .. } => {
                RejectionKind::OutsideWorkspace
            }
            CommandRejection::UnknownPrimitive { .. }
            | CommandRejection::NotFinite { .. }
            | CommandRejection::BadFlag { .. } => RejectionKind::Invalid,
        }
    }
}

/// One PSM's measured and commanded state.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PsmState {
    /// 1 when a fresh measurement is behind these values.
    pub valid: u32,
    pub measured_ns: u64,
    /// Joints 1..6: radians, insertion (3) in metres.
    pub joints: [f64; 6],
    pub jaw_rad: f64,
    pub setpoint: [f64; 6],
    pub jaw_setpoint_rad: f64,
    /// Tool tip in the table frame: position (m) and rotation matrix, row major.
    pub tip_position_m: [f64; 3],
    pub tip_rotation: [f64; 9],
}

/// Lateness of the fixed-rate loop (wake-up time minus deadline).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct LoopTiming {
    pub ticks: u64,
    /// Ticks that woke a full period or more after their deadline.
    pub missed_deadlines: u64,
    pub max_lateness_ns: u64,
    /// Bucket i counts ticks late by [2^i, 2^(i+1)) microseconds; bucket 0 also holds < 1 us.
    pub lateness_histogram_us: [u64; 16],
}

impl LoopTiming {
    /// The smallest lateness bound, in microseconds, under which at least `fraction` of the
    /// ticks woke: the top of the histogram bucket that reaches it (log2 buckets, so the bound
    /// is within a factor of two). `None` before the first tick.
    pub fn lateness_bound_us(&self, fraction: f64) -> Option<u64> {
        let total: u64 = self.lateness_histogram_us.iter().sum();
        if total == 0 {
            return None;
        }
        let needed = (fraction.clamp(0.0, 1.0) * total as f64).ceil() as u64;
        let mut seen = 0;
        for (i, n) in self.lateness_histogram_us.iter().enumerate() {
            seen += n;
            if seen >= needed.max(1) {
                return Some(1u64 << (i + 1));
            }
        }
        Some(1u64 << self.lateness_histogram_us.len())
    }
}

/// What the robot link heard and refused since arm_proc started (summed over both PSMs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct LinkCounters {
    pub datagrams_received: u64,
    /// Datagrams from a sender other than the pinned streamer: refused unread.
    pub from_unknown: u64,
    /// Measurements refused as no robot could produce them.
    pub implausible: u64,
    pub malformed: u64,
    pub oversized: u64,
    pub unexpected: u64,
    pub commands_sent: u64,
    pub send_errors: u64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ArmState {
    pub seq: u64,
    pub time_ns: u64,
    /// When this arm_proc started (CLOCK_MONOTONIC, ns). A new value is a restarted arm_proc,
    /// which knows nothing of the commands sent to the one before it: their outcome is lost.
    pub boot_ns: u64,
    /// Indexed by [`ArmSide`] code.
    pub arms: [PsmState; 2],
    /// The command executing or last finished; 0 for none.
    pub command_id: u64,
    /// A [`PrimitiveKind`] code of that command.
    pub primitive: u32,
    /// Index of the waypoint being approached within the primitive.
    pub phase: u32,
    /// An [`ArmStatus`] code.
    pub status: u32,
    pub fault_reason: FixedStr<128>,
    /// A [`FaultKind`] code: which rule latched the fault (with `ArmStatus::Fault`).
    pub fault_kind: u32,
    /// The last command refused by validation, with the reason (the arm did not move for it).
    pub rejected_command_id: u64,
    pub rejection_reason: FixedStr<128>,
    /// A [`RejectionKind`] code: why `rejected_command_id` was refused.
    pub rejection_kind: u32,
    pub timing: LoopTiming,
    pub link: LinkCounters,
    /// 1: a dry run. Each command is reviewed and planned, then answered done at once; no goal
    /// goes to the robot (`StackConfig::dry_run`).
    pub dry_run: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lateness_bound_is_the_top_of_the_bucket_that_reaches_the_fraction() {
        let mut t = LoopTiming::default();
        assert_eq!(t.lateness_bound_us(0.99), None);
        t.lateness_histogram_us[3] = 98; // 8-16 us
        t.lateness_histogram_us[10] = 2; // 1-2 ms
        assert_eq!(t.lateness_bound_us(0.5), Some(16));
        assert_eq!(t.lateness_bound_us(0.98), Some(16));
        assert_eq!(t.lateness_bound_us(0.99), Some(2048));
        assert_eq!(t.lateness_bound_us(1.0), Some(2048));
    }

    const BOUNDS: TableBounds = TableBounds {
        x_min: -0.1,
        x_max: 0.1,
        y_min: -0.075,
        y_max: 0.075,
    };

    fn node_deletion() -> ArmCommand {
        let pull = ArmAction {
            active: 1,
            x_m: 0.01,
            y_m: 0.0,
            theta_rad: 0.3,
            dx_m: -0.03,
            dy_m: 0.0,
            dtheta_rad: 0.0,
            grasp: 1,
            z_m: 0.0,
        };
        let hold = ArmAction {
            x_m: 0.02,
            dx_m: 0.0,
            ..pull
        };
        ArmCommand {
            command_id: 4,
            primitive: PrimitiveKind::NodeDeletion.code(),
            actions: [pull, hold],
            ..Default::default()
        }
    }

    #[test]
    fn a_sound_command_validates() {
        assert_eq!(
            node_deletion().validate(&BOUNDS),
            Ok(PrimitiveKind::NodeDeletion)
        );
        assert!(node_deletion().actions[1].is_hold());
    }

    #[test]
    fn nan_unknown_codes_flags_and_out_of_workspace_are_refused() {
        let mut c = node_deletion();
        c.actions[1].theta_rad = f64::NAN;
        assert!(matches!(
            c.validate(&BOUNDS),
            Err(CommandRejection::NotFinite {
                side: ArmSide::Right,
                ..
            })
        ));
        let mut c = node_deletion();
        c.primitive = 77;
        assert!(matches!(
            c.validate(&BOUNDS),
            Err(CommandRejection::UnknownPrimitive { code: 77, .. })
        ));
        let mut c = node_deletion();
        c.actions[0].grasp = 2;
        assert!(matches!(
            c.validate(&BOUNDS),
            Err(CommandRejection::BadFlag { value: 2, .. })
        ));
        let mut c = node_deletion();
        c.actions[0].dx_m = -0.2;
        let e = c.validate(&BOUNDS).unwrap_err();
        assert!(e.to_string().contains("release point"), "{e}");
    }

    #[test]
    fn an_inactive_arm_is_not_checked_for_targets() {
        let mut c = node_deletion();
        c.actions[0] = ArmAction {
            x_m: 5.0,
            ..ArmAction::default()
        };
        assert!(c.validate(&BOUNDS).is_ok());
    }
}
