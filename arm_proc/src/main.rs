//! arm_proc binary: configuration and the command service.

use std::process::ExitCode;
use std::time::Duration;

use shared::config::StackConfig;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match StackConfig::for_process(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("arm_proc: {e}");
            return ExitCode::from(2);
        }
    };
    eprintln!("arm_proc: serving commands (no motion backend in this build: it never moves)");
    match arm_proc::run_arm(&config, Duration::from_millis(10)) {
        Ok(exit) => {
            eprintln!("arm_proc: stopped ({exit:?})");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("arm_proc: {e}");
            ExitCode::FAILURE
        }
    }
}
