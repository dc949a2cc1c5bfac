//! The frame source `camera.backend` selects, opened once at start.

use stack_config::{CameraBackend, StackConfig};

use std::path::Path;

use crate::mcap_replay::{McapReplaySource, is_recording};
use crate::source::FrameSource;
use crate::{OpenCvSource, PatternSource, ReplaySource};

/// Why the configured source could not be opened.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OpenError {
    /// `camera.backend = "sim"` in a build without the simulator (a robot build): said at
    /// start rather than found out when the first frame is due.
    #[error(
        "this camera_proc was built without the cargo feature `sim`, which the sim backend needs (build it with `--features sim`, or choose another backend)"
    )]
    SimNotBuilt,
    /// The source itself refused to open (no such folder, no such device, no IPC).
    #[error("{0}")]
    Source(String),
}

/// Opens the source `config.camera` selects.
pub fn open_source(config: &StackConfig) -> Result<Box<dyn FrameSource>, OpenError> {
    let camera = &config.camera;
    Ok(match camera.backend {
        CameraBackend::Pattern => Box::new(PatternSource::new()),
        CameraBackend::Sim => open_sim(config)?,
        CameraBackend::Replay if is_recording(Path::new(&camera.replay_dir)) => Box::new(
            McapReplaySource::open(
                Path::new(&camera.replay_dir),
                &camera.replay_topic,
                camera.replay_loop,
            )
            .map_err(OpenError::Source)?,
        ),
        CameraBackend::Replay => Box::new(
            ReplaySource::open(Path::new(&camera.replay_dir), camera.replay_loop)
                .map_err(OpenError::Source)?,
        ),
        CameraBackend::OpenCv => {
            Box::new(OpenCvSource::open(camera.device_index).map_err(OpenError::Source)?)
        }
    })
}

#[cfg(feature = "sim")]
fn open_sim(config: &StackConfig) -> Result<Box<dyn FrameSource>, OpenError> {
    Ok(Box::new(
        crate::SimSource::new(config).map_err(OpenError::Source)?,
    ))
}

#[cfg(not(feature = "sim"))]
fn open_sim(_: &StackConfig) -> Result<Box<dyn FrameSource>, OpenError> {
    Err(OpenError::SimNotBuilt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(not(feature = "sim"))]
    #[test]
    fn the_sim_backend_without_the_sim_feature_is_refused_naming_the_feature() {
        let mut config = StackConfig::defaults().unwrap();
        config.camera.backend = CameraBackend::Sim;
        let err = open_source(&config).err().expect("refused");
        assert_eq!(err, OpenError::SimNotBuilt);
        assert!(err.to_string().contains("cargo feature `sim`"), "{err}");
    }

    #[test]
    fn the_pattern_backend_opens_in_every_build() {
        let mut config = StackConfig::defaults().unwrap();
        config.camera.backend = CameraBackend::Pattern;
        assert!(open_source(&config).is_ok());
    }
}
