//! The recording: one Foxglove context whose channels carry the bus streams, with an MCAP file
//! as its sink and, when asked, the live WebSocket server as a second one. Fed one bus sample
//! at a time by the service loop; has no IPC of its own, so it is tested with plain messages.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bus::messages::{ArmCommand, ArmState, CableState, Frame, PerceptionAnswer, PerceptionStatus};
use calibration::Calibration;
use foxglove::messages::{CompressedImage, FrameTransforms, ImageAnnotations, Log, SceneUpdate};
use foxglove::{
    Channel, Context, McapWriteOptions, McapWriterHandle, PartialMetadata, RawChannel, Schema,
    WebSocketServerHandle,
};
use serde_json::{Value, json};
use stack_config::RecordConfig;

use crate::counts::StreamCount;
use crate::encode::{self, schemas};
use crate::hold::FrameHold;

/// The recording's topics (the layout in deploy/foxglove names the same).
pub mod topics {
    pub const IMAGE: &str = "/camera/image";
    pub const PERCEIVED: &str = "/camera/perceived";
    pub const PERCEPTION_ANNOTATIONS: &str = "/perception/annotations";
    pub const PERCEPTION: &str = "/perception/answers";
    pub const COMMAND_ANNOTATIONS: &str = "/planner/annotations";
    pub const DECISIONS: &str = "/planner/decisions";
    pub const COMMANDS: &str = "/arm/commands";
    pub const ARM_STATE: &str = "/arm/state";
    pub const TF: &str = "/tf";
    pub const CABLE: &str = "/world/cable";
    pub const STATS: &str = "/record/stats";
}

/// The cable is drawn at most this often: 256 spheres at the world's 60 Hz would be most of
/// the file for little more to see.
const CABLE_PERIOD_NS: u64 = 100_000_000;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("recording {path}: {why}")]
    Open { path: PathBuf, why: String },
    #[error("live view on {address}: {why}")]
    Live { address: String, why: String },
    #[error("recording: {0}")]
    Write(String),
}

/// CLOCK_MONOTONIC (the bus's stamps) to unix time (Foxglove's), measured once at start:
/// every stamp of a recording is shifted by the same offset, so their spacing is the bus's.
#[derive(Debug, Clone, Copy)]
pub struct UnixClock {
    offset_ns: i128,
}

impl UnixClock {
    pub fn now() -> Self {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as i128)
            .unwrap_or(0);
        Self {
            offset_ns: unix - platform::clock::monotonic_ns() as i128,
        }
    }

    pub fn with_offset(offset_ns: i128) -> Self {
        Self { offset_ns }
    }

    pub fn unix_ns(&self, monotonic_ns: u64) -> u64 {
        (monotonic_ns as i128 + self.offset_ns).clamp(0, u64::MAX as i128) as u64
    }
}

/// Log times never go back on a channel: a stamp earlier than the channel's last is written
/// at the last (a reader may assume each channel is in time order).
#[derive(Debug, Default)]
struct Stamps(BTreeMap<&'static str, u64>);

impl Stamps {
    fn next(&mut self, topic: &'static str, unix_ns: u64) -> u64 {
        let last = self.0.entry(topic).or_insert(0);
        *last = (*last).max(unix_ns);
        *last
    }
}

/// What the recorder counted, per stream, and what it could not do.
#[derive(Debug, Default, Clone)]
pub struct RecordStats {
    pub frames: StreamCount,
    pub answers: StreamCount,
    pub commands: StreamCount,
    pub states: StreamCount,
    pub cable: StreamCount,
    /// Frames perception answered about that had left the hold before the answer came.
    pub perceived_frames_missed: u64,
    /// Frames written to /camera/perceived.
    pub perceived_written: u64,
    /// Frames that could not be encoded (a bad header): said and skipped.
    pub encode_errors: u64,
    /// The file's size once closed.
    pub bytes: u64,
}

impl RecordStats {
    pub fn to_json(&self) -> Value {
        json!({
            "streams": {
                "frames": self.frames.to_json(),
                "perception_answers": self.answers.to_json(),
                "arm_commands": self.commands.to_json(),
                "arm_state": self.states.to_json(),
                "world_cable": self.cable.to_json(),
            },
            "perceived_written": self.perceived_written,
            "perceived_frames_missed": self.perceived_frames_missed,
            "encode_errors": self.encode_errors,
        })
    }
}

struct Channels {
    image: Channel<CompressedImage>,
    perceived: Channel<CompressedImage>,
    perception_annotations: Channel<ImageAnnotations>,
    command_annotations: Channel<ImageAnnotations>,
    decisions: Channel<Log>,
    tf: Channel<FrameTransforms>,
    cable: Channel<SceneUpdate>,
    perception: Arc<RawChannel>,
    commands: Arc<RawChannel>,
    arm_state: Arc<RawChannel>,
    stats: Arc<RawChannel>,
}

fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: &'static str,
) -> Result<Arc<RawChannel>, RecordError> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(schema_name, "jsonschema", schema.as_bytes()))
        .build_raw()
        .map_err(|e| RecordError::Write(format!("channel {topic}: {e}")))
}

impl Channels {
    fn open(ctx: &Arc<Context>) -> Result<Self, RecordError> {
        Ok(Self {
            image: ctx.channel_builder(topics::IMAGE).build(),
            perceived: ctx.channel_builder(topics::PERCEIVED).build(),
            perception_annotations: ctx.channel_builder(topics::PERCEPTION_ANNOTATIONS).build(),
            command_annotations: ctx.channel_builder(topics::COMMAND_ANNOTATIONS).build(),
            decisions: ctx.channel_builder(topics::DECISIONS).build(),
            tf: ctx.channel_builder(topics::TF).build(),
            cable: ctx.channel_builder(topics::CABLE).build(),
            perception: json_channel(
                ctx,
                topics::PERCEPTION,
                "untangle.PerceptionAnswer",
                schemas::PERCEPTION,
            )?,
            commands: json_channel(
                ctx,
                topics::COMMANDS,
                "untangle.ArmCommand",
                schemas::ARM_COMMAND,
            )?,
            arm_state: json_channel(
                ctx,
                topics::ARM_STATE,
                "untangle.ArmState",
                schemas::ARM_STATE,
            )?,
            stats: json_channel(
                ctx,
                topics::STATS,
                "untangle.RecordStats",
                schemas::RECORD_STATS,
            )?,
        })
    }
}

/// Logs `value` on the JSON channel `raw` (topic `topic`), at `unix_ns` or the channel's last
/// time if that is later.
fn log_json(
    raw: &RawChannel,
    stamps: &mut Stamps,
    topic: &'static str,
    value: &Value,
    unix_ns: u64,
) {
    let t = stamps.next(topic, unix_ns);
    raw.log_with_meta(
        value.to_string().as_bytes(),
        PartialMetadata { log_time: Some(t) },
    );
}

/// The first path of `wanted`, `stem-1.ext`, `stem-2.ext`, ... that does not exist: a
/// restarted recorder never writes over the file its predecessor left.
pub fn free_path(wanted: &Path) -> PathBuf {
    if !wanted.exists() {
        return wanted.to_path_buf();
    }
    let stem = wanted
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording".to_string());
    let ext = wanted
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    (1..)
        .map(|i| wanted.with_file_name(format!("{stem}-{i}{ext}")))
        .find(|p| !p.exists())
        .expect("some numbered name is free")
}

pub struct Recorder {
    config: RecordConfig,
    calibration: Calibration,
    clock: UnixClock,
    path: PathBuf,
    // Kept for its sink's lifetime: the channels log through it.
    _ctx: Arc<Context>,
    mcap: Option<McapWriterHandle<BufWriter<File>>>,
    live: Option<WebSocketServerHandle>,
    channels: Channels,
    stamps: Stamps,
    hold: FrameHold,
    last_image_ns: Option<u64>,
    last_cable_ns: Option<u64>,
    last_perceived: Option<(u64, u64)>,
    last_flush_ns: u64,
    pub stats: RecordStats,
}

impl Recorder {
    /// Opens `path` (or the first free name beside it) for writing, every channel declared,
    /// and the live server when the configuration asks for it.
    pub fn open(
        path: &Path,
        config: &RecordConfig,
        calibration: &Calibration,
        clock: UnixClock,
    ) -> Result<Self, RecordError> {
        let path = free_path(path);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| RecordError::Open {
                path: path.clone(),
                why: e.to_string(),
            })?;
        }
        let ctx = Context::new();
        // No chunk compression: the frames are PNG already, and the rest is small.
        let options = McapWriteOptions::new()
            .compression(None)
            .chunk_size(Some(1 << 20));
        let mcap = ctx
            .mcap_writer_with_options(options)
            .create_new_buffered_file(&path)
            .map_err(|e| RecordError::Open {
                path: path.clone(),
                why: e.to_string(),
            })?;
        let live = if config.live {
            let address = config.live_address;
            let handle = ctx
                .websocket_server()
                .name("untangle")
                .bind(address.ip().to_string(), address.port())
                .start_blocking()
                .map_err(|e| RecordError::Live {
                    address: address.to_string(),
                    why: e.to_string(),
                })?;
            Some(handle)
        } else {
            None
        };
        let channels = Channels::open(&ctx)?;
        Ok(Self {
            config: config.clone(),
            calibration: calibration.clone(),
            clock,
            path,
            _ctx: ctx,
            mcap: Some(mcap),
            live,
            channels,
            stamps: Stamps::default(),
            hold: FrameHold::new(config.perceived_hold_frames),
            last_image_ns: None,
            last_cable_ns: None,
            last_perceived: None,
            last_flush_ns: 0,
            stats: RecordStats::default(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The live server's port (the configured one, or the one the kernel gave for port 0).
    pub fn live_port(&self) -> Option<u16> {
        self.live.as_ref().map(|h| h.port())
    }

    /// A frame: held for perception's answers, and written to /camera/image at the
    /// configured rate.
    pub fn frame(&mut self, frame: &Frame) {
        self.stats.frames.received_seq(frame.seq);
        if let Err(e) = frame.validate_layout() {
            self.stats.encode_errors += 1;
            tracing::warn!("not recorded: {e}");
            return;
        }
        self.hold.keep(frame);
        let due = match (self.last_image_ns, self.config.image_rate_hz) {
            (_, r) if r <= 0.0 => false,
            (None, _) => true,
            (Some(last), r) => {
                frame.capture_time_ns.saturating_sub(last) as f64 >= 1e9 / r
                    || frame.capture_time_ns < last
            }
        };
        if !due {
            self.stats.frames.thinned += 1;
            return;
        }
        match encode::png_of(frame, self.config.png_level) {
            Ok(png) => {
                let t = self.clock.unix_ns(frame.capture_time_ns);
                let t = self.stamps.next(topics::IMAGE, t);
                self.channels
                    .image
                    .log_with_time(&encode::compressed_image(png, t), t);
                self.stats.frames.written += 1;
                self.last_image_ns = Some(frame.capture_time_ns);
            }
            Err(e) => {
                self.stats.encode_errors += 1;
                tracing::warn!("not recorded: {e}");
            }
        }
    }

    /// Perception's answer: in numbers, drawn on its frame, and that frame itself on
    /// /camera/perceived (once per frame, however many queries named it).
    pub fn answer(&mut self, answer: &PerceptionAnswer) {
        self.stats.answers.received_unnumbered();
        let r = &answer.response;
        let frame_t = if r.status == PerceptionStatus::Ok.code() {
            self.clock.unix_ns(r.frame_capture_ns)
        } else {
            self.clock.unix_ns(answer.answered_ns)
        };
        log_json(
            &self.channels.perception,
            &mut self.stamps,
            topics::PERCEPTION,
            &encode::perception_json(answer),
            frame_t,
        );
        let t = self.stamps.next(topics::PERCEPTION_ANNOTATIONS, frame_t);
        self.channels
            .perception_annotations
            .log_with_time(&encode::perception_annotations(answer, t), t);
        self.stats.answers.written += 1;
        if r.status != PerceptionStatus::Ok.code() {
            return;
        }
        let key = (r.frame_seq, r.frame_capture_ns);
        if self.last_perceived == Some(key) {
            return;
        }
        self.last_perceived = Some(key);
        let Some(held) = self.hold.find(r.frame_seq, r.frame_capture_ns) else {
            self.stats.perceived_frames_missed += 1;
            return;
        };
        match encode::png_of_pixels(held.seq, &held.pixels, self.config.png_level) {
            Ok(png) => {
                let t = self.stamps.next(topics::PERCEIVED, frame_t);
                self.channels
                    .perceived
                    .log_with_time(&encode::compressed_image(png, t), t);
                self.stats.perceived_written += 1;
            }
            Err(e) => {
                self.stats.encode_errors += 1;
                tracing::warn!("not recorded: {e}");
            }
        }
    }

    /// The planner's command: in numbers, as a line of the decisions log, and drawn on the
    /// frame it was based on (when that frame is still held; else at the command's time).
    pub fn command(&mut self, command: &ArmCommand) {
        self.stats.commands.received_unnumbered();
        let issued = self.clock.unix_ns(command.issued_ns);
        log_json(
            &self.channels.commands,
            &mut self.stamps,
            topics::COMMANDS,
            &encode::arm_command_json(command),
            issued,
        );
        let t = self.stamps.next(topics::DECISIONS, issued);
        self.channels
            .decisions
            .log_with_time(&encode::decision_log(command, t), t);
        let frame_t = self
            .hold
            .capture_time_of(command.based_on_frame_seq)
            .map(|ns| self.clock.unix_ns(ns))
            .unwrap_or(issued);
        let t = self.stamps.next(topics::COMMAND_ANNOTATIONS, frame_t);
        self.channels.command_annotations.log_with_time(
            &encode::command_annotations(command, &self.calibration, t),
            t,
        );
        self.stats.commands.written += 1;
    }

    /// The arm's state (100 Hz): joints and loop timing, and the tool poses.
    pub fn state(&mut self, state: &ArmState) {
        self.stats.states.received_seq(state.seq);
        let t = self.clock.unix_ns(state.time_ns);
        log_json(
            &self.channels.arm_state,
            &mut self.stamps,
            topics::ARM_STATE,
            &encode::arm_state_json(state),
            t,
        );
        let t = self.stamps.next(topics::TF, t);
        self.channels
            .tf
            .log_with_time(&encode::tool_transforms(state, t), t);
        self.stats.states.written += 1;
    }

    /// The simulated cable, at most every 100 ms.
    pub fn cable(&mut self, cable: &CableState) {
        self.stats.cable.received_seq(cable.seq);
        let due = self.last_cable_ns.is_none_or(|last| {
            cable.published_ns < last || cable.published_ns - last >= CABLE_PERIOD_NS
        });
        if !due {
            self.stats.cable.thinned += 1;
            return;
        }
        self.last_cable_ns = Some(cable.published_ns);
        let t = self
            .stamps
            .next(topics::CABLE, self.clock.unix_ns(cable.published_ns));
        self.channels
            .cable
            .log_with_time(&encode::cable_scene(cable, t), t);
        self.stats.cable.written += 1;
    }

    /// Finishes the open chunk and writes it out, with the counts so far on /record/stats,
    /// once `flush_ms` has passed since the last time: a SIGKILL loses at most that much.
    pub fn flush_if_due(&mut self, now_monotonic_ns: u64) -> Result<(), RecordError> {
        let period = (self.config.flush_ms * 1e6) as u64;
        if now_monotonic_ns.saturating_sub(self.last_flush_ns) < period {
            return Ok(());
        }
        self.last_flush_ns = now_monotonic_ns;
        let stats = self.stats.to_json();
        log_json(
            &self.channels.stats,
            &mut self.stamps,
            topics::STATS,
            &stats,
            self.clock.unix_ns(now_monotonic_ns),
        );
        if let Some(mcap) = &self.mcap {
            mcap.flush()
                .map_err(|e| RecordError::Write(e.to_string()))?;
        }
        Ok(())
    }

    /// Writes the counts as the file's `record_stats` metadata and closes it (its summary and
    /// footer written); stops the live server.
    pub fn close(mut self) -> Result<RecordStats, RecordError> {
        let stats = self.stats.clone();
        if let Some(mcap) = self.mcap.take() {
            let mut meta = BTreeMap::new();
            meta.insert("counts".to_string(), stats.to_json().to_string());
            meta.insert("path".to_string(), file_name(&self.path));
            mcap.write_metadata("record_stats", meta)
                .map_err(|e| RecordError::Write(e.to_string()))?;
            mcap.close()
                .map_err(|e| RecordError::Write(e.to_string()))?;
        }
        let mut stats = stats;
        stats.bytes = std::fs::metadata(&self.path).map_or(0, |m| m.len());
        if let Some(live) = self.live.take() {
            live.stop().wait_blocking();
        }
        Ok(stats)
    }
}

/// Only the file's name: shipped metadata names no machine path.
fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}
