//! One lock-step trial with a line per action:
//! `cargo run --release -p evaluation --bin trial -- TIER SEED POLICY [RUN_DIR]`.

use std::process::ExitCode;

use evaluation::{TrialSpec, run_trial};
use perception_proc::Perception;
use sim::knots::Tier;
use stack_config::{Policy, StackConfig};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let usage = || {
        eprintln!("usage: trial TIER SEED H|H+L|H+S|H+L+S [RUN_DIR]");
        ExitCode::from(2)
    };
    let (Some(tier), Some(seed), Some(policy)) = (
        args.get(1)
            .and_then(|t| t.parse().ok())
            .and_then(Tier::from_number),
        args.get(2).and_then(|s| s.parse::<u64>().ok()),
        args.get(3).and_then(|p| parse_policy(p)),
    ) else {
        return usage();
    };
    let config = match StackConfig::defaults() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("trial: {e}");
            return ExitCode::from(2);
        }
    };
    let mut perception = match Perception::start(&config) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("trial: cannot start perception: {e}");
            return ExitCode::FAILURE;
        }
    };
    let spec = TrialSpec { tier, seed, policy };
    match run_trial(
        &config,
        &mut perception,
        spec,
        args.get(4).map(Into::into),
        true,
    ) {
        Ok(r) => {
            println!("{r:?}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("trial: {e}");
            ExitCode::FAILURE
        }
    }
}

fn parse_policy(p: &str) -> Option<Policy> {
    Some(match p {
        "H" => Policy::H,
        "H+L" => Policy::HL,
        "H+S" => Policy::HS,
        "H+L+S" => Policy::HLS,
        _ => return None,
    })
}
