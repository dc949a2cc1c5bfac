//! perception_proc binary: configuration, the models (loaded and checked before anything is
//! served), then the query service.

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use perception_proc::{Perception, resident_mib, run_service};
use stack_config::cli::ConfigArgs;

/// The perception service: HULK, LOKI, SPiDERMan and the contour analysis, queried by the
/// planner.
#[derive(Parser)]
#[command(name = "perception_proc")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// The models folder [default: perception.models_dir]
    #[arg(long, value_name = "DIR")]
    models: Option<String>,
}

fn main() -> ExitCode {
    platform::log::init("perception_proc");
    let args: Args = match stack_config::cli::parse_or_exit("perception_proc") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let mut config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    if let Some(dir) = args.models {
        config.perception.models_dir = dir;
    }
    let mut perception = match Perception::start(&config) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("cannot start: {e}");
            return ExitCode::FAILURE;
        }
    };
    tracing::info!(
        "models loaded from {} ({} threads), I_ref score {:.4}, resident {:.0} MiB",
        config.perception.models_dir,
        perception.threads(),
        perception.reference_score(),
        resident_mib().unwrap_or(f64::NAN)
    );
    match run_service(&config, &mut perception, Duration::from_secs(5)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}
