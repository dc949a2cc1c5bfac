//! arm_proc binary: configuration, then the arm service until SIGINT/SIGTERM.

use std::process::ExitCode;

use clap::Parser;
use stack_config::cli::ConfigArgs;

/// The arm service: fixed-rate dVRK joint streaming and primitive execution.
#[derive(Parser)]
#[command(name = "arm_proc")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    platform::log::init("arm_proc");
    let args: Args = match stack_config::cli::parse_or_exit("arm_proc") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    tracing::info!(
        "{:?} backend, loop at {} Hz",
        config.arm.backend,
        config.arm.rate_hz
    );
    match arm_proc::run_arm(&config) {
        Ok(exit) => {
            tracing::info!("stopped ({exit:?}); the robot holds its last setpoint");
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}
