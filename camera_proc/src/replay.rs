//! Replays a folder of images (sorted by file name) as frames, once or looping. A file that
//! cannot be decoded or has the wrong size is reported by name and skipped; the stream goes on.

use std::path::{Path, PathBuf};

use bus::messages::{FRAME_BYTES, FrameOrigin};
use opencv::imgcodecs;
use platform::clock::monotonic_ns;

use crate::bgr::bgr_to_rgb;
use crate::source::{FrameSource, SourceError};

/// File name endings read as images (the formats OpenCV's imgcodecs decodes here).
const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "bmp", "tif", "tiff", "ppm", "pgm"];

#[derive(Debug)]
pub struct ReplaySource {
    files: Vec<PathBuf>,
    /// Files found bad once are not read again when looping.
    bad: Vec<bool>,
    next: usize,
    looping: bool,
}

impl ReplaySource {
    /// The image files of `dir`; an error (naming the folder) when it is missing, unreadable or
    /// holds no image file.
    pub fn open(dir: &Path, looping: bool) -> Result<Self, String> {
        let entries =
            std::fs::read_dir(dir).map_err(|e| format!("replay folder {}: {e}", dir.display()))?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && is_image_name(p))
            .collect();
        if files.is_empty() {
            return Err(format!(
                "replay folder {} holds no image file ({})",
                dir.display(),
                IMAGE_EXTENSIONS.join(", ")
            ));
        }
        files.sort();
        Ok(Self {
            bad: vec![false; files.len()],
            files,
            next: 0,
            looping,
        })
    }

    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// The next file to read, or None when the replay is over (or nothing readable is left).
    fn advance(&mut self) -> Option<usize> {
        for _ in 0..self.files.len() {
            if self.next >= self.files.len() {
                if !self.looping {
                    return None;
                }
                self.next = 0;
            }
            let i = self.next;
            self.next += 1;
            if !self.bad[i] {
                return Some(i);
            }
        }
        None
    }
}

fn is_image_name(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

impl FrameSource for ReplaySource {
    fn origin(&self) -> FrameOrigin {
        FrameOrigin::Replay
    }

    fn fill(&mut self, pixels: &mut [u8; FRAME_BYTES]) -> Result<u64, SourceError> {
        let Some(i) = self.advance() else {
            if self.bad.iter().all(|&b| b) {
                tracing::error!("replay: no readable image left");
            }
            return Err(SourceError::Ended);
        };
        let path = &self.files[i];
        let capture = monotonic_ns();
        let outcome = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR)
            .map_err(|e| e.to_string())
            .and_then(|image| bgr_to_rgb(&image, pixels));
        match outcome {
            Ok(()) => Ok(capture),
            Err(why) => {
                self.bad[i] = true;
                Err(SourceError::Skipped(format!(
                    "replay image {}: {why}; skipped",
                    path.display()
                )))
            }
        }
    }
}
