//! The episode over the real processes: perception queries on iceoryx2's request/response
//! service, primitives through arm_proc, frames for the report from the camera stream.

use std::path::{Path, PathBuf};
use std::time::Duration;

use bus::ipc::{IpcError, IpcNode, QueryClient, Subscriber};
use bus::messages::{
    ArmCommand, FRAME_BYTES, FRAME_HEIGHT, FRAME_WIDTH, Frame, PerceptionRequest,
    PerceptionResponse, RejectionKind,
};
use bus::services;
use platform::clock::monotonic_ns;

use crate::arm_link::{ArmLink, Outcome};
use crate::episode::{ArmResult, Executor, Perceiver, Refusal};

pub struct LivePerceiver {
    pub heartbeat: Option<crate::notify::Heartbeat>,
    client: QueryClient<PerceptionRequest, PerceptionResponse>,
    frames: Subscriber<Frame>,
    /// Newest frames seen, copied only when the report needs one: (seq, pixels).
    kept: Option<(u64, Box<[u8]>)>,
    /// How long to wait for an answer beyond the frame wait.
    answer_margin: Duration,
    writer: FrameWriter,
}

impl LivePerceiver {
    pub fn open(node: &IpcNode) -> Result<Self, IpcError> {
        Ok(Self {
            heartbeat: None,
            client: node.query_client(services::PERCEPTION_QUERY)?,
            frames: node.subscriber(services::CAMERA_FRAMES)?,
            kept: None,
            answer_margin: Duration::from_secs(3),
            writer: FrameWriter::default(),
        })
    }

    /// Keeps a copy of the frame with sequence number `seq` if it passes by (the camera keeps
    /// streaming while perception answers), else of the first one after it: the arm is still
    /// between motions, so that one shows the same cable.
    fn look_for(&mut self, seq: u64) {
        while let Ok(Some(sample)) = self.frames.receive() {
            if sample.validate_layout().is_err() || sample.seq < seq {
                continue;
            }
            let better = match &self.kept {
                Some((s, _)) => *s < seq || (*s != seq && sample.seq == seq),
                None => true,
            };
            if better {
                self.kept = Some((sample.seq, sample.pixels[..FRAME_BYTES].into()));
            }
        }
    }
}

/// How often a query in flight is checked for a server that still holds it.
const QUERY_CHECK: Duration = Duration::from_millis(100);

impl LivePerceiver {
    /// Sends `request` and waits up to `wait` for its answer. A request no server holds (the
    /// one that took it died, or none was up) is sent again, so perception's replacement
    /// answers it instead of the planner waiting out the timeout.
    fn ask(
        &self,
        request: &PerceptionRequest,
        wait: Duration,
    ) -> Result<Option<PerceptionResponse>, String> {
        let end = std::time::Instant::now() + wait;
        let mut pending = self.client.send(*request).map_err(|e| e.to_string())?;
        let mut unheld = 0;
        loop {
            let left = end.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            if let Some(answer) = self
                .client
                .await_response(&pending, left.min(QUERY_CHECK))
                .map_err(|e| e.to_string())?
            {
                return Ok(Some(answer));
            }
            // Twice in a row, so a request between two hands is not sent twice.
            unheld = if pending.is_connected() {
                0
            } else {
                unheld + 1
            };
            if unheld >= 2 {
                tracing::warn!(
                    "query {}: no perception server holds it (restarting?); asking again",
                    request.request_id
                );
                pending = self.client.send(*request).map_err(|e| e.to_string())?;
                unheld = 0;
            }
        }
    }
}

impl Perceiver for LivePerceiver {
    fn perceive(&mut self, request: &PerceptionRequest) -> Result<PerceptionResponse, String> {
        if let Some(h) = &self.heartbeat {
            h.beat();
        }
        let wait = Duration::from_millis(request.frame_wait_ms as u64) + self.answer_margin;
        let answer = self.ask(request, wait)?.ok_or_else(|| {
            format!(
                "no answer within {} ms (is perception_proc running?)",
                wait.as_millis()
            )
        })?;
        self.look_for(answer.frame_seq);
        Ok(answer)
    }

    /// Copies the frame and writes it in the background: the PNG is for the report, and its
    /// encoding must not sit between perception's answer and the command.
    fn save_frame(&mut self, seq: u64, path: &Path) -> bool {
        self.look_for(seq);
        match &self.kept {
            Some((s, pixels)) if *s >= seq => {
                self.writer.write(pixels.clone(), path.to_path_buf());
                true
            }
            _ => false,
        }
    }
}

/// Writes frames as PNGs on a thread of its own, one at a time: each write waits for the one
/// before it, and dropping the writer waits for the last, so every frame the journal names is on
/// disk before the planner exits.
#[derive(Default)]
struct FrameWriter {
    pending: Option<std::thread::JoinHandle<()>>,
}

impl FrameWriter {
    fn write(&mut self, pixels: Box<[u8]>, path: PathBuf) {
        self.finish();
        let job = move || {
            if let Err(e) = write_png(&pixels, &path) {
                tracing::warn!("frame for the report not written: {e}");
            }
        };
        // No thread to be had: written here, late rather than never.
        let (tx, rx) = std::sync::mpsc::channel::<Box<dyn FnOnce() + Send>>();
        match std::thread::Builder::new()
            .name("frame-writer".into())
            .spawn(move || {
                if let Ok(job) = rx.recv() {
                    job();
                }
            }) {
            Ok(handle) => {
                let _ = tx.send(Box::new(job));
                self.pending = Some(handle);
            }
            Err(e) => {
                tracing::warn!("no thread for the frame writer ({e}); writing in line");
                job();
            }
        }
    }

    /// Waits for the frame being written, if any.
    fn finish(&mut self) {
        if let Some(handle) = self.pending.take() {
            let _ = handle.join();
        }
    }
}

impl Drop for FrameWriter {
    fn drop(&mut self) {
        self.finish();
    }
}

/// Why a frame was not written as a PNG.
#[derive(Debug, thiserror::Error)]
pub enum FrameWriteError {
    #[error("{path}: {len} bytes is not one {FRAME_WIDTH}x{FRAME_HEIGHT} RGB frame")]
    Size { path: PathBuf, len: usize },
    #[error("{path}: PNG encoding failed: {source}")]
    Encode {
        path: PathBuf,
        source: png::EncodingError,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// An RGB 640 x 480 frame as an 8-bit RGB PNG: the pixels exactly as the camera delivered them
/// (the report reads them back with OpenCV, which turns the file's RGB into its BGR).
pub fn write_png(rgb: &[u8], path: &Path) -> Result<(), FrameWriteError> {
    if rgb.len() != FRAME_BYTES {
        return Err(FrameWriteError::Size {
            path: path.to_path_buf(),
            len: rgb.len(),
        });
    }
    let encode = |source| FrameWriteError::Encode {
        path: path.to_path_buf(),
        source,
    };
    // Encoded in memory, then written in one call: a file writer's flush error would be lost
    // when the encoder drops it.
    let mut bytes = Vec::with_capacity(FRAME_BYTES / 2);
    {
        let mut encoder = png::Encoder::new(&mut bytes, FRAME_WIDTH, FRAME_HEIGHT);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        // One frame per step, beside primitives that take seconds: the default level, for
        // small run folders.
        encoder.set_compression(png::Compression::Default);
        let mut writer = encoder.write_header().map_err(encode)?;
        writer.write_image_data(rgb).map_err(encode)?;
        writer.finish().map_err(encode)?;
    }
    std::fs::write(path, &bytes).map_err(|source| FrameWriteError::Io {
        path: path.to_path_buf(),
        source,
    })
}

pub struct LiveExecutor {
    pub heartbeat: Option<crate::notify::Heartbeat>,
    arm: ArmLink,
    /// Longest a primitive may take before the planner calls it a timeout.
    pub timeout: Duration,
}

impl LiveExecutor {
    pub fn new(arm: ArmLink, timeout: Duration) -> Self {
        Self {
            heartbeat: None,
            arm,
            timeout,
        }
    }

    fn result(outcome: Outcome) -> ArmResult {
        match outcome {
            Outcome::Done => ArmResult::Done,
            Outcome::Fault { reason, .. } => ArmResult::Fault(reason),
            Outcome::Rejected { kind, reason } => ArmResult::Rejected(match kind {
                Some(RejectionKind::Faulted) => Refusal::ArmFaulted(reason),
                Some(RejectionKind::OutsideWorkspace) => Refusal::OutsideWorkspace(reason),
                _ => Refusal::Arm(reason),
            }),
            Outcome::Timeout => ArmResult::Timeout,
            Outcome::ArmRestarted { after_ms } => ArmResult::Lost(format!(
                "arm_proc restarted {:.1} s after the command was issued and never heard of it: its outcome is lost",
                after_ms / 1e3
            )),
        }
    }
}

impl Executor for LiveExecutor {
    fn execute(&mut self, command: &ArmCommand) -> Result<ArmResult, String> {
        if let Some(h) = &self.heartbeat {
            h.beat();
        }
        self.arm.send_raw(*command).map_err(|e| e.to_string())?;
        let outcome = self
            .arm
            .await_issued(command.command_id, command.issued_ns, self.timeout)
            .map_err(|e| e.to_string())?;
        Ok(Self::result(outcome))
    }

    fn await_sent(&mut self, command_id: u64, issued_ns: u64) -> Result<ArmResult, String> {
        self.arm.set_next_id(command_id + 1);
        let outcome = self
            .arm
            .await_issued(command_id, issued_ns, self.timeout)
            .map_err(|e| e.to_string())?;
        Ok(Self::result(outcome))
    }

    /// A fault that comes back at once (a measurement gap that has not closed yet: the robot
    /// restarting) gets a second before the next try.
    fn pause_before_retry(&mut self) {
        std::thread::sleep(Duration::from_secs(1));
    }

    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_written_as_the_camera_delivered_them() {
        let dir = test_support::temp_dir("planner_frames");
        let path = dir.path().join("step_000.png");
        let rgb: Vec<u8> = (0..FRAME_BYTES).map(|i| (i * 7 % 251) as u8).collect();
        write_png(&rgb, &path).unwrap();

        let decoder = png::Decoder::new(std::fs::File::open(&path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut pixels = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height), (FRAME_WIDTH, FRAME_HEIGHT));
        assert_eq!(
            (info.color_type, info.bit_depth),
            (png::ColorType::Rgb, png::BitDepth::Eight)
        );
        assert!(pixels[..info.buffer_size()] == rgb[..], "pixels changed");

        let short = write_png(&rgb[..FRAME_BYTES - 1], &dir.path().join("short.png"));
        assert!(
            matches!(short, Err(FrameWriteError::Size { .. })),
            "{short:?}"
        );
        assert!(!dir.path().join("short.png").exists());
        let nowhere = write_png(&rgb, &dir.path().join("no_such_folder/step_001.png"));
        assert!(
            matches!(nowhere, Err(FrameWriteError::Io { .. })),
            "{nowhere:?}"
        );
    }
}
