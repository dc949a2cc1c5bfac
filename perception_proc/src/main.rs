//! perception_proc binary: configuration and the frame intake loop.

use std::process::ExitCode;
use std::time::Duration;

use perception_proc::run_intake;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match shared::cli::config_or_exit("perception_proc", &args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let max_frames = match shared::cli::flag_value::<u64>(&args, "--frames") {
        Ok(v) => v,
        Err(e) => {
            eprintln!("perception_proc: {e}");
            return ExitCode::from(2);
        }
    };
    match run_intake(&config, Duration::from_secs(1), max_frames) {
        Ok(stats) => {
            eprintln!("perception_proc: stopped: {stats:?}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("perception_proc: {e}");
            ExitCode::FAILURE
        }
    }
}
