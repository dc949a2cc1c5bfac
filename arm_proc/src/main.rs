//! arm_proc binary: configuration, then the arm service until SIGINT/SIGTERM.

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let config = match stack_config::cli::config_or_exit("arm_proc", &args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    eprintln!(
        "arm_proc: {:?} backend, loop at {} Hz",
        config.arm.backend, config.arm.rate_hz
    );
    match arm_proc::run_arm(&config) {
        Ok(exit) => {
            eprintln!("arm_proc: stopped ({exit:?}); the robot holds its last setpoint");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("arm_proc: {e}");
            ExitCode::FAILURE
        }
    }
}
