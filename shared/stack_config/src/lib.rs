//! The one TOML configuration of the whole stack, read and validated in one place.
//!
//! Every key is required and unknown keys are refused, so a typo cannot silently fall back to a
//! default. The shipped `config/stack.toml` is the default (embedded at build time): it runs the
//! simulated stack. Every error names the key, the value and the rule it broke.
//!
//! Each table is read by serde into its struct of `file.rs` (`read.rs` turns what serde reports
//! into a [`ConfigError`]), then checked by the rules of `rules.rs` (ranges, formats) and the
//! rules across keys below.

use std::path::Path;

use serde::Deserialize;

pub mod cli;
mod file;
mod reach;
mod read;
pub mod registration;
mod rules;

pub use bus::ipc::IpcConfig;

use bus::messages::{FRAME_HEIGHT, FRAME_WIDTH, PixelPoint, TableBounds};
use calibration::Calibration;
use read::Document;

/// The shipped default configuration.
pub const DEFAULT_TOML: &str = include_str!("../../../config/stack.toml");

/// A configuration value that cannot be used: which key, what it held, which rule it broke.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("config key `{key}` = {value}: {rule}")]
pub struct ConfigError {
    pub kind: ConfigErrorKind,
    /// Dotted path, e.g. `arm.rate_hz`; `(file)` for errors of the whole file.
    pub key: String,
    pub value: String,
    pub rule: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigErrorKind {
    Io,
    Syntax,
    Missing,
    Unknown,
    WrongType,
    OutOfRange,
    Inconsistent,
}

impl ConfigError {
    pub(crate) fn new(
        kind: ConfigErrorKind,
        key: &str,
        value: impl ToString,
        rule: impl ToString,
    ) -> Self {
        Self {
            kind,
            key: key.to_string(),
            value: value.to_string(),
            rule: rule.to_string(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Simulated world, simulated dVRK over UDP, simulated camera.
    Sim,
    /// A real dVRK and a real camera.
    Robot,
}

/// Where perception runs its models: the CPU, or ONNX Runtime's CUDA execution provider (on a
/// GPU host; without a GPU, or with the CPU build of the library, perception says so once and
/// runs on the CPU).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Device {
    Cpu,
    Cuda,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraBackend {
    Sim,
    Replay,
    OpenCv,
    Pattern,
}

/// Where the processes run (`[hosts]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HostsMode {
    /// Every process on this PC.
    One,
    /// perception_proc on a second PC, through a net_gateway on each (Zenoh).
    Two,
}

/// How a queried frame crosses between the hosts: LZ4 (lossless, a dark table compresses well)
/// or the raw pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameCoding {
    Lz4,
    Raw,
}

/// The hosts the stack spans and the link between them (`[hosts]`).
#[derive(Debug, Clone, PartialEq)]
pub struct HostsConfig {
    pub mode: HostsMode,
    /// The perception PC's gateway listens here.
    pub perception_listen: std::net::SocketAddr,
    /// The robot PC's gateway connects here.
    pub perception_address: std::net::SocketAddr,
    pub frames: FrameCoding,
}

/// PNG compression of the recorded frames: fast costs the recorder least CPU, best the
/// fewest bytes. Lossless either way, so a replay feeds perception the frames it saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PngLevel {
    Fast,
    Default,
    Best,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ArmBackend {
    Socket,
    Sim,
    /// The dVRK's ROS 2 CRTK topics over DDS ([`CrtkConfig`]).
    Crtk,
}

/// `arm.backend = "crtk"`: the dVRK's ROS 2 CRTK topics over DDS. A table of its own, not keys
/// of `[arm]`: nothing here can move the simulated cable (the kept states' stamp digests
/// `ArmConfig`).
#[derive(Debug, Clone, PartialEq)]
pub struct CrtkConfig {
    /// The DDS domain (ROS_DOMAIN_ID) the dVRK's ROS bridge publishes on.
    pub domain: u16,
    /// The arms' ROS namespaces, left then right (`/PSM1/measured_js`, ...).
    pub arms: [String; 2],
}

/// What a grasp takes of LOKI's refinement (`planner.loki_takes`): its offset and its angle (the
/// paper's LOKI), or one of them with the other as under H (HULK's point, the analytic angle).
/// The two halves are switched apart to measure which of them costs or gains closed-loop
/// successes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LokiTakes {
    Both,
    Offset,
    Angle,
}

/// Where the Node Deletion's pull vector points (`planner.pull_from`): from the hold grasp to the
/// pull grasp as taken (LOKI's refined points under H+L), or from HULK's hold keypoint to its
/// pull keypoint whatever LOKI did to the grasps. The two agree under H.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PullFrom {
    Grasps,
    Keypoints,
}

/// The four policies of the paper's ablation (Sec. VI-A).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Policy {
    H,
    #[serde(rename = "H+L")]
    HL,
    #[serde(rename = "H+S")]
    HS,
    #[serde(rename = "H+L+S")]
    HLS,
}

impl Policy {
    pub fn uses_loki(self) -> bool {
        matches!(self, Policy::HL | Policy::HLS)
    }

    pub fn uses_spiderman(self) -> bool {
        matches!(self, Policy::HS | Policy::HLS)
    }

    pub fn name(self) -> &'static str {
        match self {
            Policy::H => "H",
            Policy::HL => "H+L",
            Policy::HS => "H+S",
            Policy::HLS => "H+L+S",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    pub backend: CameraBackend,
    pub rate_hz: f64,
    /// A folder of images, or an MCAP recording (a `.mcap` file) whose `replay_topic` frames
    /// are published at their recorded times.
    pub replay_dir: String,
    pub replay_topic: String,
    pub replay_loop: bool,
    pub device_index: u32,
    /// Simulation only: where the simulated camera stands against the one `calibration`'s
    /// pairs describe (metres, table frame) and how it is turned (a rotation vector in the
    /// camera's own frame, degrees): the truth a registration must find. The stack's map stays the pairs' unless a
    /// registration is included.
    pub sim_offset_m: [f64; 3],
    pub sim_tilt_deg: [f64; 3],
    /// Simulation only: the registration marker drawn on PSM1's tool.
    pub sim_marker: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionConfig {
    pub models_dir: String,
    pub threads: usize,
    pub device: Device,
    pub budget_hulk_ms: f64,
    pub budget_loki_ms: f64,
    pub budget_density_ms: f64,
    pub budget_contour_ms: f64,
    pub crop_px: u32,
    pub binary_threshold: u32,
    pub min_contour_area_px: f64,
    /// More thresholded pixels than this in a frame: not a cable on a dark table.
    pub max_bright_px: u32,
    /// Neither endpoint heatmap holds this much mass at its peak: HULK sees no cable end.
    pub min_end_confidence: f64,
    pub density_threshold: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    pub policy: Policy,
    pub max_actions: u32,
    pub wedge_threshold_px: f64,
    pub leaving_workspace_px: f64,
    pub progress_horizon: u32,
    pub pull_distance_px: f64,
    /// A LOKI refinement that moves a grasp point further than this is not taken (the grasp
    /// stays at HULK's point, at the analytic angle): its crop may have shown another strand
    /// nearer than the one HULK meant. 60 (the default) takes every one.
    pub loki_max_offset_px: f64,
    /// Which of a taken LOKI refinement's two outputs the grasp uses ("both", the default).
    pub loki_takes: LokiTakes,
    /// The Node Deletion's pull direction: between the grasps ("grasps", the default) or
    /// HULK's keypoints.
    pub pull_from: PullFrom,
    /// Frames in a row without a cable in view before the episode ends (none moves the arm).
    pub no_cable_frames: u32,
    pub journal_dir: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ArmConfig {
    pub backend: ArmBackend,
    pub rate_hz: f64,
    pub stream_period_ms: f64,
    pub measurement_timeout_ms: f64,
    pub command_timeout_ms: f64,
    pub left_listen: std::net::SocketAddr,
    pub right_listen: std::net::SocketAddr,
    /// The streamer each listen address hears (left, right); nothing else is heard.
    pub streamers: [dvrk::link::StreamerAddr; 2],
    /// In robot mode, whether a wildcard or non-loopback listen address is meant.
    pub listen_beyond_loopback: bool,
    pub realtime_priority: u32,
    pub cpu: u32,
    pub spin_us: f64,
    /// Indexed by arm side (left, right).
    pub rcm_m: [[f64; 3]; 2],
    pub base_yaw_deg: [f64; 2],
    pub home_m: [[f64; 3]; 2],
    pub approach_tilt_deg: f64,
    pub approach_distance_m: f64,
    pub grasp_height_m: f64,
    pub lift_height_m: f64,
    pub jaw_open_deg: f64,
    pub jaw_closed_deg: f64,
    pub reidemeister_s: f64,
    pub node_deletion_s: f64,
    pub repose_s: f64,
    pub wedged_recovery_s: f64,
    pub home_s: f64,
    /// Every primitive at this fraction of the dVRK's velocity limits (and this fraction
    /// squared of its acceleration limits): its trajectory lasts 1/speed_scale as long. At most
    /// 1: the limits themselves.
    pub speed_scale: f64,
}

/// record_proc: the MCAP recording of the bus, and its live Foxglove view.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordConfig {
    /// The launcher starts record_proc (its `--record` does so whatever this says).
    pub enabled: bool,
    /// Where a recording goes when no path is given (`UNTANGLE_RECORDING`):
    /// `<dir>/episode-<UTC time>.mcap`.
    pub dir: String,
    /// Camera frames on `/camera/image` per second (the frames perception answered about are
    /// recorded on `/camera/perceived` besides, whatever this rate).
    pub image_rate_hz: f64,
    pub png_level: PngLevel,
    /// Frames held for perception's answers to name (an answer comes after its frame).
    pub perceived_hold_frames: usize,
    /// The open chunk is finished and written at least this often: a SIGKILL loses at most
    /// this much.
    pub flush_ms: f64,
    /// Serve the recording live over the Foxglove WebSocket protocol.
    pub live: bool,
    pub live_address: std::net::SocketAddr,
}

/// The simulated world (simulation only): which knot the episode starts from.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// Knot tier of the paper, 1 to 5.
    pub tier: u32,
    /// Seed of the episode: knot, placement, appearance.
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SimRobotConfig {
    pub period_ms: f64,
    pub lag_ms: f64,
    /// Where each simulated PSM's streamer binds. By default the arm's streamer addresses, so
    /// arm_proc hears the simulated dVRK directly; something between them (the fault
    /// campaign's datagram proxy) sets these and the two below.
    pub bind: [std::net::SocketAddr; 2],
    /// Where each simulated streamer sends its measurements; by default the arm's listen
    /// addresses.
    pub stream_to: [std::net::SocketAddr; 2],
}

#[derive(Debug, Clone, PartialEq)]
pub struct WorkspaceConfig {
    pub w_l: PixelPoint,
    pub w_c: PixelPoint,
    pub w_r: PixelPoint,
    /// The box the cable lies in: its walls' inner faces, its floor the reachable table area.
    pub table: TableBounds,
    /// Coulomb friction of the box's padded walls.
    pub wall_friction: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    pub table_height_m: f64,
    pub max_rms_error_px: f64,
    pub pixel_points: Vec<[f64; 2]>,
    pub table_points: Vec<[f64; 2]>,
    /// The registration `register` wrote, included (a path from the working directory, as
    /// `perception.models_dir`); empty: none, the pairs give the map.
    pub file: String,
    /// The camera's intrinsics (its own calibration): what `register` takes as known.
    pub focal_px: f64,
    pub principal_px: [f64; 2],
}

/// A camera registration as `register` wrote it (`calibration.file`).
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    pub poses: u32,
    pub rms_px: f64,
    pub camera: calibration::Pinhole,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StackConfig {
    pub mode: Mode,
    pub ipc: IpcConfig,
    pub camera: CameraConfig,
    pub perception: PerceptionConfig,
    pub planner: PlannerConfig,
    pub arm: ArmConfig,
    pub sim_robot: SimRobotConfig,
    pub world: WorldConfig,
    pub record: RecordConfig,
    pub workspace: WorkspaceConfig,
    pub calibration_points: CalibrationConfig,
    /// Fitted from `calibration_points` during validation: the simulated camera's model, and
    /// the stack's map when no registration is included.
    pub calibration: Calibration,
    /// The registration `calibration.file` names, when it names one.
    pub registration: Option<Registration>,
    /// The pixel <-> table map the stack plans with: the registration's, else `calibration`.
    pub table_map: Calibration,
    /// `planner.dry_run` (or `--dry-run`): the stack perceives and plans on the live camera and
    /// the robot's measurements, journals every command it would send, and arm_proc answers
    /// each without streaming a goal. Kept out of [`PlannerConfig`]: it moves no simulated
    /// cable, and the kept cable states' stamp digests that struct whole.
    pub dry_run: bool,
    pub crtk: CrtkConfig,
    pub hosts: HostsConfig,
}

/// `check!(s.rule(f.key, args..))` is `s.rule("key", f.key, args..)?`: a rule of the table `s`
/// applied to the key `key` that serde read into `f`, so the key an error names is the one read.
macro_rules! check {
    ($s:ident . $rule:ident ( $f:ident . $key:ident $(, $arg:expr)* )) => {
        $s.$rule(stringify!($key), $f.$key $(, $arg)*)?
    };
}

impl StackConfig {
    /// The shipped defaults (the simulated stack).
    pub fn defaults() -> Result<Self, ConfigError> {
        Self::from_toml_str(DEFAULT_TOML)
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::new(ConfigErrorKind::Io, "(file)", path.display(), e))?;
        Self::from_toml_str(&text)
    }

    /// The configuration a process runs with: the file after `--config` on its command line, or
    /// the file named by `UNTANGLE_CONFIG`, or the shipped defaults.
    pub fn for_process(args: &[String]) -> Result<Self, ConfigError> {
        if let Some(i) = args.iter().position(|a| a == "--config") {
            let path = args.get(i + 1).ok_or_else(|| {
                ConfigError::new(
                    ConfigErrorKind::Io,
                    "(file)",
                    "(none)",
                    "--config needs a path",
                )
            })?;
            return Self::load(Path::new(path));
        }
        match std::env::var("UNTANGLE_CONFIG") {
            Ok(path) if !path.is_empty() => Self::load(Path::new(&path)),
            _ => Self::defaults(),
        }
    }

    /// Reads and checks the document table by table, in the order below: the first error found
    /// is the one returned.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let mut doc = Document::parse(text)?;

        let stack: file::Stack = doc.section("stack")?;
        let mode = stack.mode;

        let f: file::Ipc = doc.section("ipc")?;
        let s = doc.rules("ipc");
        let ipc = IpcConfig {
            namespace: check!(s.identifier(f.namespace)),
            subscriber_buffer: check!(s.int(f.subscriber_buffer, 1, 64)),
            max_subscribers: check!(s.int(f.max_subscribers, 1, 64)),
            frame_deadline_ms: check!(s.float(f.frame_deadline_ms, 1.0, 60_000.0)),
            arm_state_deadline_ms: check!(s.float(f.arm_state_deadline_ms, 1.0, 60_000.0)),
            max_frame_age_ms: check!(s.float(f.max_frame_age_ms, 1.0, 60_000.0)),
        };

        let f: file::Camera = doc.section("camera")?;
        let s = doc.rules("camera");
        let camera = CameraConfig {
            backend: f.backend,
            rate_hz: check!(s.float(f.rate_hz, 0.1, 240.0)),
            replay_dir: f.replay_dir,
            replay_topic: f.replay_topic,
            replay_loop: f.replay_loop,
            device_index: check!(s.int(f.device_index, 0, 63)),
            sim_offset_m: check!(s.coords(f.sim_offset_m, 0.2)),
            sim_tilt_deg: check!(s.coords(f.sim_tilt_deg, 30.0)),
            sim_marker: f.sim_marker,
        };

        let f: file::Perception = doc.section("perception")?;
        let s = doc.rules("perception");
        let perception = PerceptionConfig {
            models_dir: f.models_dir,
            threads: check!(s.int(f.threads, 1, 64)),
            device: f.device,
            budget_hulk_ms: check!(s.float(f.budget_hulk_ms, 0.01, 60_000.0)),
            budget_loki_ms: check!(s.float(f.budget_loki_ms, 0.01, 60_000.0)),
            budget_density_ms: check!(s.float(f.budget_density_ms, 0.01, 60_000.0)),
            budget_contour_ms: check!(s.float(f.budget_contour_ms, 0.01, 60_000.0)),
            crop_px: check!(s.int(f.crop_px, 8, 480)),
            binary_threshold: check!(s.int(f.binary_threshold, 0, 255)),
            min_contour_area_px: check!(s.float(f.min_contour_area_px, 0.0, 307_200.0)),
            max_bright_px: check!(s.int(f.max_bright_px, 1, 307_200)),
            min_end_confidence: check!(s.float(f.min_end_confidence, 0.0, 1.0)),
            density_threshold: check!(s.float(f.density_threshold, 0.0, 1.0)),
        };

        let f: file::Planner = doc.section("planner")?;
        let s = doc.rules("planner");
        let dry_run = f.dry_run;
        let planner = PlannerConfig {
            policy: f.policy,
            max_actions: check!(s.int(f.max_actions, 1, 1_000)),
            wedge_threshold_px: check!(s.float(f.wedge_threshold_px, 0.0, 800.0)),
            leaving_workspace_px: check!(s.float(f.leaving_workspace_px, 0.0, 800.0)),
            progress_horizon: check!(s.int(f.progress_horizon, 1, 6)),
            pull_distance_px: check!(s.float(f.pull_distance_px, 1.0, 640.0)),
            loki_max_offset_px: check!(s.float(f.loki_max_offset_px, 0.0, 60.0)),
            loki_takes: f.loki_takes,
            pull_from: f.pull_from,
            no_cable_frames: check!(s.int(f.no_cable_frames, 1, 10_000)),
            journal_dir: f.journal_dir,
        };

        let f: file::Arm = doc.section("arm")?;
        let s = doc.rules("arm");
        let arm = ArmConfig {
            backend: f.backend,
            rate_hz: check!(s.float(f.rate_hz, 10.0, 5_000.0)),
            stream_period_ms: check!(s.float(f.stream_period_ms, 0.5, 100.0)),
            measurement_timeout_ms: check!(s.float(f.measurement_timeout_ms, 1.0, 1_000.0)),
            command_timeout_ms: check!(s.float(f.command_timeout_ms, 1.0, 600_000.0)),
            left_listen: check!(s.socket_addr(f.left_listen)),
            right_listen: check!(s.socket_addr(f.right_listen)),
            streamers: [
                check!(s.streamer_addr(f.left_streamer)),
                check!(s.streamer_addr(f.right_streamer)),
            ],
            listen_beyond_loopback: f.listen_beyond_loopback,
            realtime_priority: check!(s.int(f.realtime_priority, 1, 99)),
            cpu: check!(s.int(f.cpu, 0, 1023)),
            spin_us: check!(s.float(f.spin_us, 0.0, 1_000.0)),
            rcm_m: [
                check!(s.coords(f.left_rcm_m, 1.0)),
                check!(s.coords(f.right_rcm_m, 1.0)),
            ],
            base_yaw_deg: [
                check!(s.float(f.left_base_yaw_deg, -360.0, 360.0)),
                check!(s.float(f.right_base_yaw_deg, -360.0, 360.0)),
            ],
            home_m: [
                check!(s.coords(f.left_home_m, 1.0)),
                check!(s.coords(f.right_home_m, 1.0)),
            ],
            approach_tilt_deg: check!(s.float(f.approach_tilt_deg, 0.0, 60.0)),
            approach_distance_m: check!(s.float(f.approach_distance_m, 0.0, 0.1)),
            grasp_height_m: check!(s.float(f.grasp_height_m, -0.01, 0.05)),
            lift_height_m: check!(s.float(f.lift_height_m, 0.0, 0.1)),
            jaw_open_deg: check!(s.float(f.jaw_open_deg, -40.0, 80.0)),
            jaw_closed_deg: check!(s.float(f.jaw_closed_deg, -40.0, 80.0)),
            reidemeister_s: check!(s.float(f.reidemeister_s, 0.05, 600.0)),
            node_deletion_s: check!(s.float(f.node_deletion_s, 0.05, 600.0)),
            repose_s: check!(s.float(f.repose_s, 0.05, 600.0)),
            wedged_recovery_s: check!(s.float(f.wedged_recovery_s, 0.05, 600.0)),
            home_s: check!(s.float(f.home_s, 0.05, 600.0)),
            speed_scale: check!(s.float(f.speed_scale, 0.05, 1.0)),
        };
        if arm.spin_us * 1e-3 >= 1_000.0 / arm.rate_hz {
            return Err(s.inconsistent(
                "spin_us",
                arm.spin_us,
                "must be shorter than the loop period (arm.rate_hz)",
            ));
        }
        if arm.jaw_closed_deg >= arm.jaw_open_deg {
            return Err(s.inconsistent(
                "jaw_closed_deg",
                arm.jaw_closed_deg,
                format!("must be below arm.jaw_open_deg ({})", arm.jaw_open_deg),
            ));
        }
        if arm.stream_period_ms > arm.measurement_timeout_ms {
            return Err(s.inconsistent(
                "stream_period_ms",
                arm.stream_period_ms,
                format!(
                    "must not exceed arm.measurement_timeout_ms ({})",
                    arm.measurement_timeout_ms
                ),
            ));
        }
        if 1_000.0 / arm.rate_hz > arm.stream_period_ms {
            return Err(s.inconsistent(
                "rate_hz",
                arm.rate_hz,
                format!(
                    "the loop period must not exceed arm.stream_period_ms ({})",
                    arm.stream_period_ms
                ),
            ));
        }
        if arm.left_listen == arm.right_listen {
            return Err(s.inconsistent(
                "right_listen",
                arm.right_listen,
                "must differ from arm.left_listen",
            ));
        }
        check_robot_link(&arm, mode, &s)?;

        let f: file::World = doc.section("world")?;
        let s = doc.rules("world");
        let world = WorldConfig {
            tier: check!(s.int(f.tier, 1, 5)),
            seed: check!(s.int(f.seed, 0, i64::MAX)),
        };

        let f: file::Crtk = doc.section("crtk")?;
        let s = doc.rules("crtk");
        let crtk = CrtkConfig {
            // ROS 2's domain ids: 0-101 and 215-232 are the ones its port mapping leaves free.
            domain: check!(s.int(f.domain, 0, 232)),
            arms: check!(s.ros_names(f.arms)),
        };

        let f: file::Hosts = doc.section("hosts")?;
        let s = doc.rules("hosts");
        let hosts = HostsConfig {
            mode: f.mode,
            perception_listen: check!(s.socket_addr(f.perception_listen)),
            perception_address: check!(s.socket_addr(f.perception_address)),
            frames: f.frames,
        };
        if hosts.perception_address.ip().is_unspecified() {
            return Err(s.inconsistent(
                "perception_address",
                hosts.perception_address,
                "the robot PC's gateway connects here: the perception PC's address, not a \
                 wildcard",
            ));
        }

        let f: file::Record = doc.section("record")?;
        let s = doc.rules("record");
        let record = RecordConfig {
            enabled: f.enabled,
            dir: f.dir,
            image_rate_hz: check!(s.float(f.image_rate_hz, 0.0, 240.0)),
            png_level: f.png_level,
            perceived_hold_frames: check!(s.int(f.perceived_hold_frames, 1, 256)),
            flush_ms: check!(s.float(f.flush_ms, 10.0, 60_000.0)),
            live: f.live,
            live_address: check!(s.socket_addr(f.live_address)),
        };

        let f: file::SimRobot = doc.section("sim_robot")?;
        let s = doc.rules("sim_robot");
        let or = |key: &str, text: Option<String>, default: std::net::SocketAddr| match text {
            Some(t) => s.socket_addr(key, t),
            None => Ok(default),
        };
        let sim_robot = SimRobotConfig {
            period_ms: check!(s.float(f.period_ms, 0.1, 100.0)),
            lag_ms: check!(s.float(f.lag_ms, 0.1, 1_000.0)),
            bind: [
                or("left_bind", f.left_bind, arm.streamers[0].bind_address())?,
                or("right_bind", f.right_bind, arm.streamers[1].bind_address())?,
            ],
            stream_to: [
                or("left_stream_to", f.left_stream_to, arm.left_listen)?,
                or("right_stream_to", f.right_stream_to, arm.right_listen)?,
            ],
        };
        if sim_robot.period_ms >= arm.measurement_timeout_ms {
            return Err(s.inconsistent(
                "period_ms",
                sim_robot.period_ms,
                format!(
                    "must be below arm.measurement_timeout_ms ({}), or the arm faults between measurements",
                    arm.measurement_timeout_ms
                ),
            ));
        }

        let f: file::Workspace = doc.section("workspace")?;
        let s = doc.rules("workspace");
        let workspace = WorkspaceConfig {
            w_l: check!(s.image_point(f.w_l_px)),
            w_c: check!(s.image_point(f.w_c_px)),
            w_r: check!(s.image_point(f.w_r_px)),
            table: TableBounds {
                x_min: check!(s.float(f.table_x_min_m, -1.0, 1.0)),
                x_max: check!(s.float(f.table_x_max_m, -1.0, 1.0)),
                y_min: check!(s.float(f.table_y_min_m, -1.0, 1.0)),
                y_max: check!(s.float(f.table_y_max_m, -1.0, 1.0)),
            },
            wall_friction: check!(s.float(f.wall_friction, 0.0, 2.0)),
        };
        if !(workspace.w_l.x < workspace.w_c.x && workspace.w_c.x < workspace.w_r.x) {
            return Err(s.inconsistent(
                "w_c_px",
                format!("[{}, {}]", workspace.w_c.x, workspace.w_c.y),
                format!(
                    "w_l, w_c, w_r must run left to right (x {} < {} < {})",
                    workspace.w_l.x, workspace.w_c.x, workspace.w_r.x
                ),
            ));
        }
        let t = workspace.table;
        if t.x_min >= t.x_max {
            return Err(s.inconsistent(
                "table_x_min_m",
                t.x_min,
                "must be below workspace.table_x_max_m",
            ));
        }
        if t.y_min >= t.y_max {
            return Err(s.inconsistent(
                "table_y_min_m",
                t.y_min,
                "must be below workspace.table_y_max_m",
            ));
        }

        let f: file::Calibration = doc.section("calibration")?;
        let s = doc.rules("calibration");
        let calibration_points = CalibrationConfig {
            table_height_m: check!(s.float(f.table_height_m, -2.0, 2.0)),
            max_rms_error_px: check!(s.float(f.max_rms_error_px, 0.0, 100.0)),
            pixel_points: check!(s.points(f.pixel_points)),
            table_points: check!(s.points(f.table_points)),
            file: f.file,
            focal_px: check!(s.float(f.focal_px, 1.0, 1e6)),
            principal_px: check!(s.coords(f.principal_px, 1e5)),
        };
        let c = &calibration_points;
        let calibration = Calibration::fit(&c.pixel_points, &c.table_points, c.table_height_m)
            .map_err(|e| {
                s.inconsistent(
                    "pixel_points",
                    format!("{} points", c.pixel_points.len()),
                    e,
                )
            })?;
        if calibration.rms_error_px > c.max_rms_error_px {
            return Err(s.inconsistent(
                "pixel_points",
                format!("{} points", c.pixel_points.len()),
                format!(
                    "the pairs disagree: reprojection error {:.2} px exceeds calibration.max_rms_error_px {}",
                    calibration.rms_error_px, c.max_rms_error_px
                ),
            ));
        }
        doc.finish()?;

        let registration = match calibration_points.file.as_str() {
            "" => None,
            path => Some(registration::load(
                path,
                calibration_points.max_rms_error_px,
            )?),
        };
        let table_map = match &registration {
            None => calibration.clone(),
            Some(r) => Calibration::from_pinhole(
                &r.camera,
                &calibration_points.table_points,
                calibration_points.table_height_m,
            )
            .map_err(|e| {
                ConfigError::new(
                    ConfigErrorKind::Inconsistent,
                    "calibration.file",
                    &calibration_points.file,
                    e,
                )
            })?,
        };

        // The box must lie in the camera's view: the planner sees the whole cable only then.
        let corners = [
            ("workspace.table_x_min_m", t.x_min, t.y_min),
            ("workspace.table_x_min_m", t.x_min, t.y_max),
            ("workspace.table_x_max_m", t.x_max, t.y_min),
            ("workspace.table_x_max_m", t.x_max, t.y_max),
        ];
        for (key, x, y) in corners {
            let in_view = table_map.table_to_pixel(x, y).is_some_and(|[u, v]| {
                (0.0..=FRAME_WIDTH as f64).contains(&u) && (0.0..=FRAME_HEIGHT as f64).contains(&v)
            });
            if !in_view {
                return Err(ConfigError::new(
                    ConfigErrorKind::Inconsistent,
                    key,
                    if key.ends_with("min_m") {
                        t.x_min
                    } else {
                        t.x_max
                    },
                    format!(
                        "the box corner ({x}, {y}) m must lie in the camera's {FRAME_WIDTH}x{FRAME_HEIGHT} view through the calibration"
                    ),
                ));
            }
        }
        // Every point of the box floor must be reachable by both arms at every grasp angle.
        reach::check_box(&arm, &t)?;

        // The recovery points must be reachable: each w_* maps inside the table workspace.
        for (key, p) in [
            ("workspace.w_l_px", workspace.w_l),
            ("workspace.w_c_px", workspace.w_c),
            ("workspace.w_r_px", workspace.w_r),
        ] {
            let on_table = table_map
                .pixel_to_table(p.x as f64, p.y as f64)
                .map_err(|e| {
                    ConfigError::new(ConfigErrorKind::Inconsistent, key, fmt_point(p), e)
                })?;
            if !workspace.table.contains(on_table.x, on_table.y) {
                return Err(ConfigError::new(
                    ConfigErrorKind::Inconsistent,
                    key,
                    fmt_point(p),
                    format!(
                        "maps to table ({:.4}, {:.4}) m, outside the workspace table bounds",
                        on_table.x, on_table.y
                    ),
                ));
            }
        }

        Ok(Self {
            mode,
            ipc,
            camera,
            perception,
            planner,
            arm,
            sim_robot,
            world,
            record,
            workspace,
            calibration_points,
            calibration,
            registration,
            table_map,
            dry_run,
            crtk,
            hosts,
        })
    }
}

/// The robot link's addresses agree: a loopback listen address hears only this host, and in
/// robot mode a listen address other hosts can reach is an explicit choice.
fn check_robot_link(arm: &ArmConfig, mode: Mode, s: &rules::Rules<'_>) -> Result<(), ConfigError> {
    let keys = [
        ("left_listen", "left_streamer"),
        ("right_listen", "right_streamer"),
    ];
    let listens = [arm.left_listen, arm.right_listen];
    for ((listen_key, streamer_key), (listen, streamer)) in
        keys.into_iter().zip(listens.into_iter().zip(arm.streamers))
    {
        let loopback = listen.ip().is_loopback();
        if mode == Mode::Robot && !loopback && !arm.listen_beyond_loopback {
            return Err(s.inconsistent(
                listen_key,
                listen,
                "in robot mode a wildcard or non-loopback listen address lets other hosts reach \
                 the arm: set arm.listen_beyond_loopback = true to mean it, and firewall the \
                 port to the streamer's host (deploy/dvrk/README.md)",
            ));
        }
        if loopback && !streamer.ip.is_loopback() {
            return Err(s.inconsistent(
                streamer_key,
                streamer,
                format!("a streamer on another host cannot reach the loopback address {listen}"),
            ));
        }
    }
    Ok(())
}

fn fmt_point(p: PixelPoint) -> String {
    format!("[{}, {}]", p.x, p.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default text with one line replaced (or removed when `with` is None).
    fn edit(line_start: &str, with: Option<&str>) -> String {
        let mut found = false;
        let out: Vec<String> = DEFAULT_TOML
            .lines()
            .filter_map(|l| {
                if l.trim_start().starts_with(line_start) {
                    found = true;
                    with.map(str::to_string)
                } else {
                    Some(l.to_string())
                }
            })
            .collect();
        assert!(found, "no line starts with {line_start}");
        out.join("\n")
    }

    fn error_of(text: &str) -> ConfigError {
        StackConfig::from_toml_str(text).expect_err("config should be refused")
    }

    #[test]
    fn defaults_validate_and_run_the_simulated_stack() {
        let c = StackConfig::defaults().unwrap();
        assert_eq!(c.mode, Mode::Sim);
        assert_eq!(c.camera.backend, CameraBackend::Sim);
        assert_eq!(c.arm.backend, ArmBackend::Socket);
        assert_eq!(c.planner.policy, Policy::HLS);
        assert_eq!(c.perception.budget_hulk_ms, 314.0);
        assert_eq!(c.planner.wedge_threshold_px, 20.0);
        assert_eq!(c.planner.leaving_workspace_px, 200.0);
        let centre = c.calibration.pixel_to_table(320.0, 240.0).unwrap();
        assert!(centre.x.abs() < 1e-9 && centre.y.abs() < 1e-9);
    }

    #[test]
    fn missing_key_is_named() {
        let e = error_of(&edit("rate_hz = 1000.0", None));
        assert_eq!(e.kind, ConfigErrorKind::Missing);
        assert_eq!(e.key, "arm.rate_hz");
        let e = error_of(&DEFAULT_TOML.replace("[planner]", "[planer]"));
        assert_eq!(e.key, "planner");
        assert_eq!(e.kind, ConfigErrorKind::Missing);
    }

    #[test]
    fn wrong_type_is_named_with_value_and_expectation() {
        let e = error_of(&edit("threads = 2", Some("threads = \"two\"")));
        assert_eq!(e.kind, ConfigErrorKind::WrongType);
        assert_eq!(e.key, "perception.threads");
        assert!(e.to_string().contains("\"two\""), "{e}");
        assert!(e.rule.contains("expected an integer"), "{e}");
        let e = error_of(&edit("replay_loop", Some("replay_loop = 1")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::WrongType, "camera.replay_loop")
        );
        let e = error_of(&edit("w_l_px", Some("w_l_px = [1.0]")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::WrongType, "workspace.w_l_px")
        );
    }

    #[test]
    fn the_crtk_table_names_a_domain_and_two_arms() {
        let c = StackConfig::defaults().unwrap();
        assert_eq!(c.crtk.domain, 0);
        assert_eq!(c.crtk.arms, ["PSM1".to_string(), "PSM2".to_string()]);
        for bad in [
            "arms = [\"PSM1\"]",
            "arms = [\"PSM1\", \"PSM1\"]",
            "arms = [\"PSM1\", \"/PSM2\"]",
            "arms = [\"1PSM\", \"PSM2\"]",
        ] {
            let e = error_of(&edit("arms = ", Some(bad)));
            assert_eq!(
                (e.kind, e.key.as_str()),
                (ConfigErrorKind::OutOfRange, "crtk.arms"),
                "{bad}"
            );
        }
        let e = error_of(&edit("domain = 0", Some("domain = 233")));
        assert_eq!(e.key, "crtk.domain");
        let crtk =
            StackConfig::from_toml_str(&edit("backend = \"socket\"", Some("backend = \"crtk\"")));
        assert_eq!(crtk.unwrap().arm.backend, ArmBackend::Crtk);
    }

    /// The speed scale slows the arm down; it can never speed it past the dVRK's limits.
    #[test]
    fn the_speed_scale_is_at_most_the_limits() {
        assert_eq!(StackConfig::defaults().unwrap().arm.speed_scale, 1.0);
        let slow =
            StackConfig::from_toml_str(&edit("speed_scale = 1.0", Some("speed_scale = 0.25")));
        assert_eq!(slow.unwrap().arm.speed_scale, 0.25);
        for bad in [
            "speed_scale = 1.5",
            "speed_scale = 0.0",
            "speed_scale = nan",
        ] {
            let e = error_of(&edit("speed_scale = 1.0", Some(bad)));
            assert_eq!(
                (e.kind, e.key.as_str()),
                (ConfigErrorKind::OutOfRange, "arm.speed_scale"),
                "{bad}"
            );
        }
    }

    #[test]
    fn a_dry_run_is_asked_for_by_a_required_key() {
        assert!(!StackConfig::defaults().unwrap().dry_run);
        let on = StackConfig::from_toml_str(&edit("dry_run = false", Some("dry_run = true")));
        assert!(on.unwrap().dry_run);
        let e = error_of(&edit("dry_run = false", None));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Missing, "planner.dry_run")
        );
        let e = error_of(&edit("dry_run = false", Some("dry_run = 1")));
        assert_eq!(e.key, "planner.dry_run", "{e}");
    }

    #[test]
    fn loki_takes_both_and_pulls_between_the_grasps_unless_told() {
        let c = StackConfig::defaults().unwrap();
        assert_eq!(c.planner.loki_takes, LokiTakes::Both);
        assert_eq!(c.planner.pull_from, PullFrom::Grasps);
        let e = error_of(&edit("loki_takes", Some("loki_takes = \"half\"")));
        assert_eq!(e.key, "planner.loki_takes", "{e}");
        let e = error_of(&edit("pull_from", None));
        assert_eq!(e.key, "planner.pull_from", "{e}");
        let c = StackConfig::from_toml_str(&edit("loki_takes", Some("loki_takes = \"angle\"")));
        assert_eq!(c.unwrap().planner.loki_takes, LokiTakes::Angle);
        let c = StackConfig::from_toml_str(&edit("pull_from", Some("pull_from = \"keypoints\"")));
        assert_eq!(c.unwrap().planner.pull_from, PullFrom::Keypoints);
    }

    #[test]
    fn out_of_range_is_named_with_the_rule() {
        let e = error_of(&edit("rate_hz = 1000.0", Some("rate_hz = 0.0")));
        assert_eq!(e.kind, ConfigErrorKind::OutOfRange);
        assert_eq!(e.key, "arm.rate_hz");
        assert!(e.to_string().contains("= 0.0"), "{e}");
        assert!(e.rule.contains("[10, 5000]"), "{e}");
        let e = error_of(&edit("policy", Some("policy = \"H+X\"")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "planner.policy")
        );
        assert!(e.rule.contains("H+L+S"));
        let e = error_of(&edit("w_r_px", Some("w_r_px = [700.0, 240.0]")));
        assert_eq!(e.key, "workspace.w_r_px");
        let e = error_of(&edit("left_listen", Some("left_listen = \"localhost\"")));
        assert_eq!(e.key, "arm.left_listen");
        let e = error_of(&edit("namespace", Some("namespace = \"../x\"")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "ipc.namespace")
        );
        let e = error_of(&edit("budget_loki_ms", Some("budget_loki_ms = nan")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "perception.budget_loki_ms")
        );
    }

    #[test]
    fn the_hosts_keys_are_checked_like_the_others() {
        let c = StackConfig::defaults().unwrap();
        assert_eq!(c.hosts.mode, HostsMode::One);
        assert_eq!(c.hosts.frames, FrameCoding::Raw);
        assert_eq!(c.hosts.perception_listen.port(), 7447);
        let e = error_of(&edit("mode = \"one\"", Some("mode = \"three\"")));
        assert_eq!(e.key, "hosts.mode", "{e}");
        let e = error_of(&edit("frames", Some("frames = \"jpeg\"")));
        assert_eq!(e.key, "hosts.frames", "{e}");
        let e = error_of(&edit(
            "perception_address",
            Some("perception_address = \"0.0.0.0:7447\""),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "hosts.perception_address")
        );
        let e = error_of(&edit(
            "perception_listen",
            Some("perception_listen = \"gpu-pc\""),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "hosts.perception_listen")
        );
    }

    #[test]
    fn the_record_keys_are_checked_like_the_others() {
        let c = StackConfig::defaults().unwrap();
        assert!(!c.record.enabled && !c.record.live);
        assert_eq!(c.record.live_address.port(), 8765);
        assert_eq!(c.record.png_level, PngLevel::Fast);
        assert_eq!(c.camera.replay_topic, "/camera/perceived");
        let e = error_of(&edit("image_rate_hz", None));
        assert_eq!(e.key, "record.image_rate_hz", "{e}");
        let e = error_of(&edit("live_address", Some("live_address = \"8765\"")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "record.live_address")
        );
        let e = error_of(&edit("png_level", Some("png_level = \"lossy\"")));
        assert_eq!(e.key, "record.png_level", "{e}");
        let e = error_of(&edit("flush_ms", Some("flush_ms = 0.0")));
        assert_eq!(e.key, "record.flush_ms", "{e}");
        let e = error_of(&edit(
            "perceived_hold_frames",
            Some("perceived_hold_frames = 0"),
        ));
        assert_eq!(e.key, "record.perceived_hold_frames", "{e}");
        let e = error_of(&edit("replay_topic", None));
        assert_eq!(e.key, "camera.replay_topic", "{e}");
    }

    #[test]
    fn inconsistent_points_are_named() {
        // w_c left of w_l.
        let e = error_of(&edit("w_c_px", Some("w_c_px = [100.0, 240.0]")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "workspace.w_c_px")
        );
        // Collinear calibration points.
        let e = error_of(&edit(
            "pixel_points",
            Some(
                "pixel_points = [[0.0, 0.0], [10.0, 10.0], [20.0, 20.0], [30.0, 30.0], [40.0, 40.0], [50.0, 50.0]]",
            ),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "calibration.pixel_points")
        );
        assert!(e.rule.contains("degenerate"), "{e}");
        // One pair moved far off: the pairs disagree.
        let e = error_of(&edit(
            "table_points",
            Some(
                "table_points = [[-0.12, 0.09], [0.12, 0.09], [0.12, -0.09], [-0.12, -0.09], [0.0, 0.0], [0.06, 0.045]]",
            ),
        ));
        assert_eq!(e.key, "calibration.pixel_points");
        assert!(e.rule.contains("reprojection error"), "{e}");
        // Count mismatch.
        let e = error_of(&edit("table_points", Some("table_points = [[0.0, 0.0]]")));
        assert!(e.rule.contains("must pair up"), "{e}");
        // A recovery point that maps outside the reachable table area.
        let e = error_of(&edit("table_x_max_m", Some("table_x_max_m = 0.05")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "workspace.w_r_px")
        );
        // Same port for both arms.
        let e = error_of(&edit(
            "right_listen",
            Some("right_listen = \"127.0.0.1:48051\""),
        ));
        assert_eq!(e.key, "arm.right_listen");
    }

    #[test]
    fn the_robot_link_keys_are_checked() {
        let e = error_of(&edit("left_streamer", None));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Missing, "arm.left_streamer")
        );
        let e = error_of(&edit(
            "right_streamer",
            Some("right_streamer = \"robot-pc\""),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "arm.right_streamer")
        );
        assert!(e.rule.contains("\"ip:port\""), "{e}");
        let e = error_of(&edit("left_streamer", Some("left_streamer = \"0.0.0.0\"")));
        assert_eq!(e.key, "arm.left_streamer");
        assert!(e.rule.contains("wildcard"), "{e}");
        let e = error_of(&edit(
            "listen_beyond_loopback",
            Some("listen_beyond_loopback = 1"),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::WrongType, "arm.listen_beyond_loopback")
        );
        // A streamer on another host can never reach a loopback listen address.
        let e = error_of(&edit(
            "left_streamer",
            Some("left_streamer = \"10.0.0.5:48061\""),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "arm.left_streamer")
        );
        let c = StackConfig::from_toml_str(&edit(
            "right_streamer",
            Some("right_streamer = \"127.0.0.1:48062\""),
        ))
        .unwrap();
        assert_eq!(c.arm.streamers[1].port, Some(48062));
        assert_eq!(c.arm.streamers[0].port, None);
    }

    #[test]
    fn robot_mode_listens_on_loopback_unless_told_otherwise() {
        let robot = DEFAULT_TOML.replace("mode = \"sim\"", "mode = \"robot\"");
        assert_eq!(
            StackConfig::from_toml_str(&robot).unwrap().mode,
            Mode::Robot
        );
        for listen in ["0.0.0.0:48052", "10.0.0.2:48052", "[::]:48052"] {
            let wide = robot.replace("127.0.0.1:48052", listen);
            let e = error_of(&wide);
            assert_eq!(
                (e.kind, e.key.as_str()),
                (ConfigErrorKind::Inconsistent, "arm.right_listen"),
                "{listen}"
            );
            assert!(e.rule.contains("arm.listen_beyond_loopback = true"), "{e}");
            let meant = wide.replace(
                "listen_beyond_loopback = false",
                "listen_beyond_loopback = true",
            );
            StackConfig::from_toml_str(&meant).unwrap();
        }
        // The simulated stack may listen where its tests like.
        let sim = DEFAULT_TOML.replace("127.0.0.1:48052", "0.0.0.0:48052");
        assert!(
            !StackConfig::from_toml_str(&sim)
                .unwrap()
                .arm
                .listen_beyond_loopback
        );
    }

    #[test]
    fn unknown_keys_and_bad_syntax_are_refused() {
        let e = error_of(&edit("jaw_closed_deg", Some("jaw_closed_deg = 70.0")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "arm.jaw_closed_deg")
        );
        let e = error_of(&edit("left_rcm_m", Some("left_rcm_m = [0.0, 0.0]")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::WrongType, "arm.left_rcm_m")
        );
        let e = error_of(&edit("cpu = 1", Some("cpu = 1\ncpus = 2")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Unknown, "arm.cpus")
        );
        let e = error_of("[stack\nmode = ");
        assert_eq!(e.kind, ConfigErrorKind::Syntax);
        let e = StackConfig::load(Path::new("/nonexistent/stack.toml")).unwrap_err();
        assert_eq!(e.kind, ConfigErrorKind::Io);
        assert!(e.to_string().contains("/nonexistent/stack.toml"));
    }

    #[test]
    fn what_serde_alone_would_let_through_is_refused() {
        // serde_value reads a fixed-size array without refusing extra elements.
        let e = error_of(&edit(
            "left_rcm_m",
            Some("left_rcm_m = [0.0, 0.0, 0.1, 5.0]"),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::WrongType, "arm.left_rcm_m")
        );
        // A derived struct would take an array by position.
        let e = error_of(&edit("mode", None).replace("[stack]", "stack = [\"robot\"]"));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::WrongType, "stack")
        );
        // The range, not the width of the stack's unsigned type, is the rule a negative breaks.
        let e = error_of(&edit("device_index", Some("device_index = -1")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "camera.device_index")
        );
        assert!(e.rule.contains("[0, 63]"), "{e}");
        // Inside a table a misspelt key is refused by its own name.
        let e = error_of(&edit("rate_hz = 1000.0", Some("rate_hx = 1000.0")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Unknown, "arm.rate_hx")
        );
    }

    #[test]
    fn the_box_must_be_in_view_and_reachable() {
        // Past the camera's 0.12 m half-width: the planner would not see the whole cable.
        let e = error_of(&edit("table_x_max_m", Some("table_x_max_m = 0.125")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "workspace.table_x_max_m")
        );
        assert!(e.to_string().contains("= 0.125"), "{e}");
        assert!(e.rule.contains("view"), "{e}");
        // In view, but the left arm's far corner is past its 24 cm insertion.
        // The error names the wall nearest the first point out of reach (here the box's corner
        // region, so x_max or y_min).
        let e = error_of(&edit("table_x_max_m", Some("table_x_max_m = 0.11")));
        assert_eq!(e.kind, ConfigErrorKind::Inconsistent);
        assert!(
            ["workspace.table_x_max_m", "workspace.table_y_min_m"].contains(&e.key.as_str()),
            "{e}"
        );
        assert!(e.rule.contains("left arm cannot reach"), "{e}");
        assert!(e.rule.contains("joint 3"), "{e}");
        // Arms moved away from the box: its near wall is out of reach now.
        let e = error_of(
            &edit("left_rcm_m", Some("left_rcm_m = [-0.15, 0.0, 0.10]"))
                .replace("left_home_m = [-0.13,", "left_home_m = [-0.17,"),
        );
        assert_eq!(e.kind, ConfigErrorKind::Inconsistent);
        assert!(e.key.starts_with("workspace.table_"), "{e}");
        // A home the arm cannot reach.
        let e = error_of(&edit(
            "left_home_m",
            Some("left_home_m = [-0.5, 0.0, 0.04]"),
        ));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::Inconsistent, "arm.left_home_m")
        );
        assert!(e.rule.contains("home"), "{e}");
        // The walls' friction is a key like any other.
        let e = error_of(&edit("wall_friction", Some("wall_friction = -0.1")));
        assert_eq!(
            (e.kind, e.key.as_str()),
            (ConfigErrorKind::OutOfRange, "workspace.wall_friction")
        );
    }
}
