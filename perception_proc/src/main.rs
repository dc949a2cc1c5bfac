//! perception_proc binary: configuration, the models (loaded and checked before anything is
//! served), then the query service.

use std::process::ExitCode;
use std::time::Duration;

use perception_proc::{Perception, resident_mib, run_service};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let mut config = match stack_config::cli::config_or_exit("perception_proc", &args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match stack_config::cli::flag_value::<String>(&args, "--models") {
        Ok(Some(dir)) => config.perception.models_dir = dir,
        Ok(None) => {}
        Err(e) => {
            eprintln!("perception_proc: {e}");
            return ExitCode::from(2);
        }
    }
    let mut perception = match Perception::start(&config) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("perception_proc: cannot start: {e}");
            return ExitCode::FAILURE;
        }
    };
    eprintln!(
        "perception_proc: models loaded from {} ({} threads), I_ref score {:.4}, resident {:.0} MiB",
        config.perception.models_dir,
        perception.threads(),
        perception.reference_score(),
        resident_mib().unwrap_or(f64::NAN)
    );
    match run_service(&config, &mut perception, Duration::from_secs(5)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("perception_proc: {e}");
            ExitCode::FAILURE
        }
    }
}
