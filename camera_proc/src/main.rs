//! camera_proc binary: configuration, source selection, the camera loop.

use std::process::ExitCode;

use camera_proc::{PatternSource, run_camera};
use shared::config::CameraBackend;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match shared::cli::config_or_exit("camera_proc", &args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let max_frames = match shared::cli::flag_value::<u64>(&args, "--frames") {
        Ok(v) => v,
        Err(e) => {
            eprintln!("camera_proc: {e}");
            return ExitCode::from(2);
        }
    };
    let mut source = match config.camera.backend {
        CameraBackend::Pattern => PatternSource::new(),
        other => {
            eprintln!(
                "camera_proc: camera.backend {other:?} is not available in this build; \
                 the sim, replay and opencv sources come with the simulated world (step 3). \
                 Use camera.backend = \"pattern\"."
            );
            return ExitCode::from(2);
        }
    };
    eprintln!(
        "camera_proc: {:?} source at {} Hz on namespace {}",
        config.camera.backend, config.camera.rate_hz, config.ipc.namespace
    );
    match run_camera(&config, &mut source, max_frames) {
        Ok(stats) => {
            eprintln!(
                "camera_proc: stopped after {} frames ({} skipped, {} overrun periods)",
                stats.published, stats.skipped, stats.overruns
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("camera_proc: {e}");
            ExitCode::FAILURE
        }
    }
}
