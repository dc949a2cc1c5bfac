//! The one TOML configuration of the whole stack, read and validated in one place.
//!
//! Every key is required and unknown keys are refused, so a typo cannot silently fall back to a
//! default. The shipped `config/stack.toml` is the default (embedded at build time): it runs the
//! simulated stack. Every error names the key, the value and the rule it broke.

use std::cell::RefCell;
use std::path::Path;

pub mod cli;

pub use bus::ipc::IpcConfig;

use bus::messages::{FRAME_HEIGHT, FRAME_WIDTH, PixelPoint, TableBounds};
use calibration::Calibration;

/// The shipped default configuration.
pub const DEFAULT_TOML: &str = include_str!("../../config/stack.toml");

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
    fn new(kind: ConfigErrorKind, key: &str, value: impl ToString, rule: impl ToString) -> Self {
        Self {
            kind,
            key: key.to_string(),
            value: value.to_string(),
            rule: rule.to_string(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Simulated world, simulated dVRK over UDP, simulated camera.
    Sim,
    /// A real dVRK and a real camera.
    Robot,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraBackend {
    Sim,
    Replay,
    OpenCv,
    Pattern,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmBackend {
    Socket,
    Sim,
}

/// The four policies of the paper's ablation (Sec. VI-A).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    H,
    HL,
    HS,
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
    pub replay_dir: String,
    pub replay_loop: bool,
    pub device_index: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionConfig {
    pub models_dir: String,
    pub threads: usize,
    pub budget_hulk_ms: f64,
    pub budget_loki_ms: f64,
    pub budget_density_ms: f64,
    pub budget_contour_ms: f64,
    pub crop_px: u32,
    pub binary_threshold: u32,
    pub min_contour_area_px: f64,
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
}

#[derive(Debug, Clone, PartialEq)]
pub struct WorkspaceConfig {
    pub w_l: PixelPoint,
    pub w_c: PixelPoint,
    pub w_r: PixelPoint,
    pub table: TableBounds,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    pub table_height_m: f64,
    pub max_rms_error_px: f64,
    pub pixel_points: Vec<[f64; 2]>,
    pub table_points: Vec<[f64; 2]>,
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
    pub workspace: WorkspaceConfig,
    pub calibration_points: CalibrationConfig,
    /// Fitted from `calibration_points` during validation.
    pub calibration: Calibration,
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

    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let root: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            ConfigError::new(ConfigErrorKind::Syntax, "(file)", "(not TOML)", e.message())
        })?;
        let doc = Section::root(&root);

        let stack = doc.section("stack")?;
        let mode = match stack.choice("mode", &["sim", "robot"])? {
            "sim" => Mode::Sim,
            _ => Mode::Robot,
        };
        stack.finish()?;

        let s = doc.section("ipc")?;
        let ipc = IpcConfig {
            namespace: s.identifier("namespace")?,
            subscriber_buffer: s.int("subscriber_buffer", 1, 64)? as usize,
            max_subscribers: s.int("max_subscribers", 1, 64)? as usize,
            frame_deadline_ms: s.float("frame_deadline_ms", 1.0, 60_000.0)?,
            arm_state_deadline_ms: s.float("arm_state_deadline_ms", 1.0, 60_000.0)?,
            max_frame_age_ms: s.float("max_frame_age_ms", 1.0, 60_000.0)?,
        };
        s.finish()?;

        let s = doc.section("camera")?;
        let camera = CameraConfig {
            backend: match s.choice("backend", &["sim", "replay", "opencv", "pattern"])? {
                "sim" => CameraBackend::Sim,
                "replay" => CameraBackend::Replay,
                "opencv" => CameraBackend::OpenCv,
                _ => CameraBackend::Pattern,
            },
            rate_hz: s.float("rate_hz", 0.1, 240.0)?,
            replay_dir: s.string("replay_dir")?,
            replay_loop: s.boolean("replay_loop")?,
            device_index: s.int("device_index", 0, 63)? as u32,
        };
        s.finish()?;

        let s = doc.section("perception")?;
        let perception = PerceptionConfig {
            models_dir: s.string("models_dir")?,
            threads: s.int("threads", 1, 64)? as usize,
            budget_hulk_ms: s.float("budget_hulk_ms", 0.01, 60_000.0)?,
            budget_loki_ms: s.float("budget_loki_ms", 0.01, 60_000.0)?,
            budget_density_ms: s.float("budget_density_ms", 0.01, 60_000.0)?,
            budget_contour_ms: s.float("budget_contour_ms", 0.01, 60_000.0)?,
            crop_px: s.int("crop_px", 8, 480)? as u32,
            binary_threshold: s.int("binary_threshold", 0, 255)? as u32,
            min_contour_area_px: s.float("min_contour_area_px", 0.0, 307_200.0)?,
            density_threshold: s.float("density_threshold", 0.0, 1.0)?,
        };
        s.finish()?;

        let s = doc.section("planner")?;
        let planner = PlannerConfig {
            policy: match s.choice("policy", &["H", "H+L", "H+S", "H+L+S"])? {
                "H" => Policy::H,
                "H+L" => Policy::HL,
                "H+S" => Policy::HS,
                _ => Policy::HLS,
            },
            max_actions: s.int("max_actions", 1, 1_000)? as u32,
            wedge_threshold_px: s.float("wedge_threshold_px", 0.0, 800.0)?,
            leaving_workspace_px: s.float("leaving_workspace_px", 0.0, 800.0)?,
            progress_horizon: s.int("progress_horizon", 1, 6)? as u32,
            pull_distance_px: s.float("pull_distance_px", 1.0, 640.0)?,
            journal_dir: s.string("journal_dir")?,
        };
        s.finish()?;

        let s = doc.section("arm")?;
        let arm = ArmConfig {
            backend: match s.choice("backend", &["socket", "sim"])? {
                "socket" => ArmBackend::Socket,
                _ => ArmBackend::Sim,
            },
            rate_hz: s.float("rate_hz", 10.0, 5_000.0)?,
            stream_period_ms: s.float("stream_period_ms", 0.5, 100.0)?,
            measurement_timeout_ms: s.float("measurement_timeout_ms", 1.0, 1_000.0)?,
            command_timeout_ms: s.float("command_timeout_ms", 1.0, 600_000.0)?,
            left_listen: s.socket_addr("left_listen")?,
            right_listen: s.socket_addr("right_listen")?,
            realtime_priority: s.int("realtime_priority", 1, 99)? as u32,
            cpu: s.int("cpu", 0, 1023)? as u32,
            spin_us: s.float("spin_us", 0.0, 1_000.0)?,
            rcm_m: [s.triple("left_rcm_m", 1.0)?, s.triple("right_rcm_m", 1.0)?],
            base_yaw_deg: [
                s.float("left_base_yaw_deg", -360.0, 360.0)?,
                s.float("right_base_yaw_deg", -360.0, 360.0)?,
            ],
            home_m: [
                s.triple("left_home_m", 1.0)?,
                s.triple("right_home_m", 1.0)?,
            ],
            approach_tilt_deg: s.float("approach_tilt_deg", 0.0, 60.0)?,
            approach_distance_m: s.float("approach_distance_m", 0.0, 0.1)?,
            grasp_height_m: s.float("grasp_height_m", -0.01, 0.05)?,
            lift_height_m: s.float("lift_height_m", 0.0, 0.1)?,
            jaw_open_deg: s.float("jaw_open_deg", -40.0, 80.0)?,
            jaw_closed_deg: s.float("jaw_closed_deg", -40.0, 80.0)?,
            reidemeister_s: s.float("reidemeister_s", 0.05, 600.0)?,
            node_deletion_s: s.float("node_deletion_s", 0.05, 600.0)?,
            repose_s: s.float("repose_s", 0.05, 600.0)?,
            wedged_recovery_s: s.float("wedged_recovery_s", 0.05, 600.0)?,
            home_s: s.float("home_s", 0.05, 600.0)?,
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
        s.finish()?;

        let s = doc.section("world")?;
        let world = WorldConfig {
            tier: s.int("tier", 1, 5)? as u32,
            seed: s.int("seed", 0, i64::MAX)? as u64,
        };
        s.finish()?;

        let s = doc.section("sim_robot")?;
        let sim_robot = SimRobotConfig {
            period_ms: s.float("period_ms", 0.1, 100.0)?,
            lag_ms: s.float("lag_ms", 0.1, 1_000.0)?,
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
        s.finish()?;

        let s = doc.section("workspace")?;
        let workspace = WorkspaceConfig {
            w_l: s.image_point("w_l_px")?,
            w_c: s.image_point("w_c_px")?,
            w_r: s.image_point("w_r_px")?,
            table: TableBounds {
                x_min: s.float("table_x_min_m", -1.0, 1.0)?,
                x_max: s.float("table_x_max_m", -1.0, 1.0)?,
                y_min: s.float("table_y_min_m", -1.0, 1.0)?,
                y_max: s.float("table_y_max_m", -1.0, 1.0)?,
            },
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
        s.finish()?;

        let s = doc.section("calibration")?;
        let calibration_points = CalibrationConfig {
            table_height_m: s.float("table_height_m", -2.0, 2.0)?,
            max_rms_error_px: s.float("max_rms_error_px", 0.0, 100.0)?,
            pixel_points: s.points("pixel_points")?,
            table_points: s.points("table_points")?,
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
        s.finish()?;
        doc.finish()?;

        // The recovery points must be reachable: each w_* maps inside the table workspace.
        for (key, p) in [
            ("workspace.w_l_px", workspace.w_l),
            ("workspace.w_c_px", workspace.w_c),
            ("workspace.w_r_px", workspace.w_r),
        ] {
            let on_table = calibration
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
            workspace,
            calibration_points,
            calibration,
        })
    }
}

fn fmt_point(p: PixelPoint) -> String {
    format!("[{}, {}]", p.x, p.y)
}

/// One table of the document; remembers which keys were read so leftovers can be refused.
struct Section<'a> {
    path: String,
    table: &'a toml::Table,
    read: RefCell<Vec<String>>,
}

impl<'a> Section<'a> {
    fn root(table: &'a toml::Table) -> Self {
        Self {
            path: String::new(),
            table,
            read: RefCell::new(vec![]),
        }
    }

    fn key(&self, name: &str) -> String {
        if self.path.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.path)
        }
    }

    fn get(&self, name: &str) -> Result<&'a toml::Value, ConfigError> {
        self.read.borrow_mut().push(name.to_string());
        self.table.get(name).ok_or_else(|| {
            ConfigError::new(
                ConfigErrorKind::Missing,
                &self.key(name),
                "(missing)",
                "required key",
            )
        })
    }

    fn wrong_type(&self, name: &str, v: &toml::Value, expected: &str) -> ConfigError {
        ConfigError::new(
            ConfigErrorKind::WrongType,
            &self.key(name),
            v,
            format!("expected {expected}, found {}", v.type_str()),
        )
    }

    fn inconsistent(&self, name: &str, value: impl ToString, rule: impl ToString) -> ConfigError {
        ConfigError::new(ConfigErrorKind::Inconsistent, &self.key(name), value, rule)
    }

    fn section(&self, name: &str) -> Result<Section<'a>, ConfigError> {
        let v = self.get(name)?;
        let table = v
            .as_table()
            .ok_or_else(|| self.wrong_type(name, v, "a table"))?;
        Ok(Section {
            path: self.key(name),
            table,
            read: RefCell::new(vec![]),
        })
    }

    /// Refuses keys nobody read: a misspelt key must not pass as "use the default".
    fn finish(&self) -> Result<(), ConfigError> {
        let read = self.read.borrow();
        match self.table.iter().find(|(k, _)| !read.contains(k)) {
            Some((k, v)) => Err(ConfigError::new(
                ConfigErrorKind::Unknown,
                &self.key(k),
                v,
                "unknown key",
            )),
            None => Ok(()),
        }
    }

    fn float(&self, name: &str, min: f64, max: f64) -> Result<f64, ConfigError> {
        let v = self.get(name)?;
        let x = match v {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            _ => return Err(self.wrong_type(name, v, "a number")),
        };
        if !x.is_finite() || x < min || x > max {
            return Err(ConfigError::new(
                ConfigErrorKind::OutOfRange,
                &self.key(name),
                v,
                format!("must be a finite number in [{min}, {max}]"),
            ));
        }
        Ok(x)
    }

    fn int(&self, name: &str, min: i64, max: i64) -> Result<i64, ConfigError> {
        let v = self.get(name)?;
        let i = v
            .as_integer()
            .ok_or_else(|| self.wrong_type(name, v, "an integer"))?;
        if i < min || i > max {
            return Err(ConfigError::new(
                ConfigErrorKind::OutOfRange,
                &self.key(name),
                v,
                format!("must be an integer in [{min}, {max}]"),
            ));
        }
        Ok(i)
    }

    fn boolean(&self, name: &str) -> Result<bool, ConfigError> {
        let v = self.get(name)?;
        v.as_bool()
            .ok_or_else(|| self.wrong_type(name, v, "true or false"))
    }

    fn string(&self, name: &str) -> Result<String, ConfigError> {
        let v = self.get(name)?;
        v.as_str()
            .map(str::to_string)
            .ok_or_else(|| self.wrong_type(name, v, "a string"))
    }

    /// A short name of lowercase letters, digits and underscores (safe in file names).
    fn identifier(&self, name: &str) -> Result<String, ConfigError> {
        let text = self.string(name)?;
        let ok = !text.is_empty()
            && text.len() <= 32
            && text
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_');
        if !ok {
            return Err(ConfigError::new(
                ConfigErrorKind::OutOfRange,
                &self.key(name),
                format!("{text:?}"),
                "must be 1 to 32 characters of a-z, 0-9 and _",
            ));
        }
        Ok(text)
    }

    fn choice(&self, name: &str, allowed: &[&'static str]) -> Result<&'static str, ConfigError> {
        let v = self.get(name)?;
        let s = v
            .as_str()
            .ok_or_else(|| self.wrong_type(name, v, "a string"))?;
        allowed.iter().copied().find(|a| *a == s).ok_or_else(|| {
            ConfigError::new(
                ConfigErrorKind::OutOfRange,
                &self.key(name),
                v,
                format!("must be one of {}", allowed.join(", ")),
            )
        })
    }

    fn socket_addr(&self, name: &str) -> Result<std::net::SocketAddr, ConfigError> {
        let v = self.get(name)?;
        let s = v
            .as_str()
            .ok_or_else(|| self.wrong_type(name, v, "a string \"ip:port\""))?;
        s.parse().map_err(|_| {
            ConfigError::new(
                ConfigErrorKind::OutOfRange,
                &self.key(name),
                v,
                "must be an address \"ip:port\"",
            )
        })
    }

    /// An array of exactly N finite numbers, each within [-limit, limit].
    fn numbers<const N: usize>(
        &self,
        name: &str,
        v: &toml::Value,
        limit: f64,
    ) -> Result<[f64; N], ConfigError> {
        let bad = || self.wrong_type(name, v, &format!("an array of {N} numbers"));
        let arr = v.as_array().filter(|a| a.len() == N).ok_or_else(bad)?;
        let mut out = [0.0; N];
        for (o, e) in out.iter_mut().zip(arr) {
            *o = match e {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                _ => return Err(bad()),
            };
            if !o.is_finite() || o.abs() > limit {
                return Err(ConfigError::new(
                    ConfigErrorKind::OutOfRange,
                    &self.key(name),
                    v,
                    format!("coordinates must be finite and within [-{limit}, {limit}]"),
                ));
            }
        }
        Ok(out)
    }

    fn pair(&self, name: &str, v: &toml::Value) -> Result<[f64; 2], ConfigError> {
        self.numbers(name, v, f64::MAX)
    }

    fn triple(&self, name: &str, limit: f64) -> Result<[f64; 3], ConfigError> {
        let v = self.get(name)?;
        self.numbers(name, v, limit)
    }

    /// A point inside the 640x480 image.
    fn image_point(&self, name: &str) -> Result<PixelPoint, ConfigError> {
        let v = self.get(name)?;
        let [x, y] = self.pair(name, v)?;
        if !(0.0..FRAME_WIDTH as f64).contains(&x) || !(0.0..FRAME_HEIGHT as f64).contains(&y) {
            return Err(ConfigError::new(
                ConfigErrorKind::OutOfRange,
                &self.key(name),
                v,
                format!("must lie inside the {FRAME_WIDTH}x{FRAME_HEIGHT} image"),
            ));
        }
        Ok(PixelPoint::new(x as f32, y as f32))
    }

    fn points(&self, name: &str) -> Result<Vec<[f64; 2]>, ConfigError> {
        let v = self.get(name)?;
        let arr = v
            .as_array()
            .ok_or_else(|| self.wrong_type(name, v, "an array of [x, y] pairs"))?;
        arr.iter().map(|p| self.pair(name, p)).collect()
    }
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
}
