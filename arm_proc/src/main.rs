//! arm_proc binary: configuration and the command service.

use std::process::ExitCode;
use std::time::Duration;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match shared::cli::config_or_exit("arm_proc", &args) {
        Ok(c) => c,
        Err(code) => return code,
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
