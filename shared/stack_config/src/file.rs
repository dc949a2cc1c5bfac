//! The file as written: one struct per TOML table, read by serde. Every key is required (no
//! field has a default) and `deny_unknown_fields` refuses a key nobody reads, so a typo cannot
//! pass as "use the default". Integers and numbers are read whole ([`Int`], [`Num`]): the ranges
//! of `lib.rs`, checked after reading, then name the configuration's own bounds rather than the
//! width of a Rust type. Arrays are read as lists and their length checked there too:
//! `serde_value` does not refuse extra elements after a fixed-size array's last.

use std::fmt;

use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};

use crate::{
    ArmBackend, CameraBackend, FrameCoding, HostsMode, LokiTakes, Mode, PngLevel, Policy, PullFrom,
};

/// An integer key. Its own visitor so a wrong type reads "expected an integer".
#[derive(Debug, Clone, Copy)]
pub struct Int(pub i64);

/// A numeric key: a float, or an integer taken as one.
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);

impl<'de> Deserialize<'de> for Int {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Int;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an integer")
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Int, E> {
                Ok(Int(v))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Int, E> {
                i64::try_from(v)
                    .map(Int)
                    .map_err(|_| E::invalid_value(de::Unexpected::Unsigned(v), &self))
            }
        }
        d.deserialize_i64(V)
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
        }
        d.deserialize_f64(V)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stack {
    pub mode: Mode,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ipc {
    pub namespace: String,
    pub subscriber_buffer: Int,
    pub max_subscribers: Int,
    pub frame_deadline_ms: Num,
    pub arm_state_deadline_ms: Num,
    pub max_frame_age_ms: Num,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    pub backend: CameraBackend,
    pub rate_hz: Num,
    pub replay_dir: String,
    pub replay_topic: String,
    pub replay_loop: bool,
    pub device_index: Int,
    pub sim_offset_m: Vec<Num>,
    pub sim_tilt_deg: Vec<Num>,
    pub sim_marker: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Perception {
    pub models_dir: String,
    pub threads: Int,
    pub device: crate::Device,
    pub budget_hulk_ms: Num,
    pub budget_loki_ms: Num,
    pub budget_density_ms: Num,
    pub budget_contour_ms: Num,
    pub crop_px: Int,
    pub binary_threshold: Int,
    pub min_contour_area_px: Num,
    pub max_bright_px: Int,
    pub min_end_confidence: Num,
    pub density_threshold: Num,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Planner {
    pub policy: Policy,
    pub max_actions: Int,
    pub wedge_threshold_px: Num,
    pub leaving_workspace_px: Num,
    pub progress_horizon: Int,
    pub pull_distance_px: Num,
    pub loki_max_offset_px: Num,
    pub loki_takes: LokiTakes,
    pub pull_from: PullFrom,
    pub no_cable_frames: Int,
    pub journal_dir: String,
    pub dry_run: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    pub backend: ArmBackend,
    pub rate_hz: Num,
    pub stream_period_ms: Num,
    pub measurement_timeout_ms: Num,
    pub command_timeout_ms: Num,
    /// "ip:port", parsed with the ranges so a bad address reads as out of range, not a type.
    pub left_listen: String,
    pub right_listen: String,
    /// "ip" or "ip:port": the one sender each listen address hears.
    pub left_streamer: String,
    pub right_streamer: String,
    pub listen_beyond_loopback: bool,
    pub realtime_priority: Int,
    pub cpu: Int,
    pub spin_us: Num,
    pub left_rcm_m: Vec<Num>,
    pub left_base_yaw_deg: Num,
    pub right_rcm_m: Vec<Num>,
    pub right_base_yaw_deg: Num,
    pub left_home_m: Vec<Num>,
    pub right_home_m: Vec<Num>,
    pub approach_tilt_deg: Num,
    pub approach_distance_m: Num,
    pub grasp_height_m: Num,
    pub lift_height_m: Num,
    pub jaw_open_deg: Num,
    pub jaw_closed_deg: Num,
    pub reidemeister_s: Num,
    pub node_deletion_s: Num,
    pub repose_s: Num,
    pub wedged_recovery_s: Num,
    pub home_s: Num,
    pub speed_scale: Num,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Crtk {
    pub domain: Int,
    pub arms: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    pub tier: Int,
    pub seed: Int,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hosts {
    pub mode: HostsMode,
    pub perception_listen: String,
    pub perception_address: String,
    pub frames: FrameCoding,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Record {
    pub enabled: bool,
    pub dir: String,
    pub image_rate_hz: Num,
    pub png_level: PngLevel,
    pub perceived_hold_frames: Int,
    pub flush_ms: Num,
    pub live: bool,
    pub live_address: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimRobot {
    pub period_ms: Num,
    pub lag_ms: Num,
    /// "ip:port" the simulated streamers bind (default: the arm's streamer addresses).
    #[serde(default)]
    pub left_bind: Option<String>,
    #[serde(default)]
    pub right_bind: Option<String>,
    /// "ip:port" the simulated streamers send to (default: the arm's listen addresses).
    #[serde(default)]
    pub left_stream_to: Option<String>,
    #[serde(default)]
    pub right_stream_to: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    pub w_l_px: Vec<Num>,
    pub w_c_px: Vec<Num>,
    pub w_r_px: Vec<Num>,
    pub table_x_min_m: Num,
    pub table_x_max_m: Num,
    pub table_y_min_m: Num,
    pub table_y_max_m: Num,
    pub wall_friction: Num,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    pub table_height_m: Num,
    pub max_rms_error_px: Num,
    pub pixel_points: Vec<Vec<Num>>,
    pub table_points: Vec<Vec<Num>>,
    pub file: String,
    pub focal_px: Num,
    pub principal_px: Vec<Num>,
}

/// The `[registration]` table of the file `calibration.file` names (written by `register`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Registration {
    pub poses: Int,
    pub rms_px: Num,
    pub focal_px: Num,
    pub principal_px: Vec<Num>,
    pub camera_in_table_m: Vec<Num>,
    pub camera_rotation_rad: Vec<Num>,
}
