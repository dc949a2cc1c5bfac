//! Replays a recording's frames (record_proc's MCAP: `foxglove.CompressedImage`, PNG) at their
//! recorded times: the first frame at once, each next one as long after it as it was recorded.
//! A recording cut short by a SIGKILL is read up to its last complete chunk.

use std::path::{Path, PathBuf};

use bus::messages::{FRAME_BYTES, FRAME_HEIGHT, FRAME_WIDTH, FrameOrigin};
use foxglove::Decode;
use foxglove::messages::CompressedImage;
use mcap::read::Options;
use platform::clock::monotonic_ns;

use crate::source::{FrameSource, SourceError};

/// The schema record_proc writes its frames with.
const IMAGE_SCHEMA: &str = "foxglove.CompressedImage";

struct Recorded {
    log_time_ns: u64,
    png: Vec<u8>,
}

pub struct McapReplaySource {
    path: PathBuf,
    frames: Vec<Recorded>,
    next: usize,
    looping: bool,
    /// (monotonic time the current pass began, log time of its first frame).
    pass_start: Option<(u64, u64)>,
}

impl std::fmt::Debug for McapReplaySource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapReplaySource")
            .field("path", &self.path)
            .field("frames", &self.frames.len())
            .field("next", &self.next)
            .finish_non_exhaustive()
    }
}

/// Is `path` a recording (by its name) rather than a folder of images?
pub fn is_recording(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

impl McapReplaySource {
    /// The frames on `topic` of the recording `path`, in the order recorded; an error naming
    /// the file when it cannot be read or holds no frame there (with the topics it has).
    pub fn open(path: &Path, topic: &str, looping: bool) -> Result<Self, String> {
        let bytes =
            std::fs::read(path).map_err(|e| format!("recording {}: {e}", path.display()))?;
        let stream = mcap::MessageStream::new_with_options(&bytes, Options::IgnoreEndMagic.into())
            .map_err(|e| format!("recording {}: {e}", path.display()))?;
        let mut frames = vec![];
        let mut topics = std::collections::BTreeSet::new();
        for message in stream {
            let Ok(message) = message else {
                // A chunk cut short (the recorder was killed): what came before it stands.
                tracing::warn!(
                    "recording {}: read up to its last complete chunk",
                    path.display()
                );
                break;
            };
            topics.insert(message.channel.topic.clone());
            let is_image = message
                .channel
                .schema
                .as_ref()
                .is_some_and(|s| s.name == IMAGE_SCHEMA);
            if message.channel.topic != topic || !is_image {
                continue;
            }
            match CompressedImage::decode(&message.data[..]) {
                Ok(image) if image.format == "png" => frames.push(Recorded {
                    log_time_ns: message.log_time,
                    png: image.data.to_vec(),
                }),
                Ok(image) => tracing::warn!(
                    "recording {}: a {} frame on {topic}, not PNG: skipped",
                    path.display(),
                    image.format
                ),
                Err(e) => tracing::warn!("recording {}: {e}: skipped", path.display()),
            }
        }
        if frames.is_empty() {
            return Err(format!(
                "recording {} holds no {IMAGE_SCHEMA} frame on {topic} (its topics: {})",
                path.display(),
                topics.into_iter().collect::<Vec<_>>().join(", ")
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            frames,
            next: 0,
            looping,
            pass_start: None,
        })
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// When (monotonic ns) the next frame is due, the pass started at the first call.
    fn due_ns(&mut self, now_ns: u64) -> u64 {
        let first = self.frames[0].log_time_ns;
        let (start, first) = *self.pass_start.get_or_insert((now_ns, first));
        start + self.frames[self.next].log_time_ns.saturating_sub(first)
    }
}

/// PNG bytes into 640x480 RGB8 `pixels`; anything else is refused with what it was.
fn decode_png(png: &[u8], pixels: &mut [u8; FRAME_BYTES]) -> Result<(), String> {
    let decoder = png::Decoder::new(std::io::Cursor::new(png));
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    let info = reader.info();
    let (w, h, color, depth) = (info.width, info.height, info.color_type, info.bit_depth);
    if (w, h, color, depth)
        != (
            FRAME_WIDTH,
            FRAME_HEIGHT,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
        )
    {
        return Err(format!(
            "{w}x{h} {color:?} {depth:?}, expected {FRAME_WIDTH}x{FRAME_HEIGHT} 8-bit RGB"
        ));
    }
    reader.next_frame(pixels).map_err(|e| e.to_string())?;
    Ok(())
}

impl FrameSource for McapReplaySource {
    fn origin(&self) -> FrameOrigin {
        FrameOrigin::Replay
    }

    fn fill(&mut self, pixels: &mut [u8; FRAME_BYTES]) -> Result<u64, SourceError> {
        if self.next >= self.frames.len() {
            if !self.looping {
                return Err(SourceError::Ended);
            }
            self.next = 0;
            self.pass_start = None;
        }
        let now = monotonic_ns();
        if now < self.due_ns(now) {
            return Err(SourceError::NotYet);
        }
        let i = self.next;
        self.next += 1;
        decode_png(&self.frames[i].png, pixels).map_err(|why| {
            SourceError::Skipped(format!(
                "recording {} frame {i}: {why}",
                self.path.display()
            ))
        })?;
        Ok(now)
    }
}
