//! robot_gateway: the robot PC's gateway of a stack on two PCs (see the crate's documentation).

use std::process::ExitCode;

use clap::Parser;
use stack_config::cli::ConfigArgs;

#[derive(Parser)]
#[command(name = "robot_gateway")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    platform::log::init("robot_gateway");
    let args: Args = match stack_config::cli::parse_or_exit("robot_gateway") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    match net_gateway::robot::run(&config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}
