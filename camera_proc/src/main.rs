//! camera_proc binary: configuration, source selection, the camera loop.

use std::process::ExitCode;

use camera_proc::{open_source, run_camera};
use clap::Parser;
use stack_config::cli::ConfigArgs;

/// The frame source: publishes camera frames at `camera.rate_hz`.
#[derive(Parser)]
#[command(name = "camera_proc")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Stop after publishing N frames [default: run until SIGINT/SIGTERM]
    #[arg(long, value_name = "N")]
    frames: Option<u64>,
}

fn main() -> ExitCode {
    platform::log::init("camera_proc");
    let args: Args = match stack_config::cli::parse_or_exit("camera_proc") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    let max_frames = args.frames;
    let mut source = match open_source(&config) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("camera.backend {:?}: {e}", config.camera.backend);
            return ExitCode::from(2);
        }
    };
    tracing::info!(
        "{:?} source at {} Hz on namespace {}",
        config.camera.backend,
        config.camera.rate_hz,
        config.ipc.namespace
    );
    match run_camera(&config, source.as_mut(), max_frames) {
        Ok(stats) => {
            tracing::info!(
                "stopped after {} frames ({} skipped, {} waiting, {} overrun periods)",
                stats.published,
                stats.skipped,
                stats.waiting,
                stats.overruns
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}
