//! camera_proc binary: configuration, source selection, the camera loop.

use std::process::ExitCode;

use camera_proc::{open_source, run_camera};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match stack_config::cli::config_or_exit("camera_proc", &args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let max_frames = match stack_config::cli::flag_value::<u64>(&args, "--frames") {
        Ok(v) => v,
        Err(e) => {
            eprintln!("camera_proc: {e}");
            return ExitCode::from(2);
        }
    };
    let mut source = match open_source(&config) {
        Ok(s) => s,
        Err(e) => {
            eprintln!(
                "camera_proc: camera.backend {:?}: {e}",
                config.camera.backend
            );
            return ExitCode::from(2);
        }
    };
    eprintln!(
        "camera_proc: {:?} source at {} Hz on namespace {}",
        config.camera.backend, config.camera.rate_hz, config.ipc.namespace
    );
    match run_camera(&config, source.as_mut(), max_frames) {
        Ok(stats) => {
            eprintln!(
                "camera_proc: stopped after {} frames ({} skipped, {} waiting, {} overrun periods)",
                stats.published, stats.skipped, stats.waiting, stats.overruns
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("camera_proc: {e}");
            ExitCode::FAILURE
        }
    }
}
