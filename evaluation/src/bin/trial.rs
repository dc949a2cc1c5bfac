//! One lock-step trial with a line per action:
//! `cargo run --release -p evaluation --bin trial -- TIER SEED POLICY [RUN_DIR]`
//! (POLICY: H, H+L, H+S, H+L+S, or O for the simulator's ground truth as perception).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use evaluation::cli::{parse_policy, parse_tier};
use evaluation::{KnotCache, TrialPolicy, TrialSpec, run_trial};
use perception_proc::Perception;
use sim::knots::Tier;
use stack_config::StackConfig;

/// One lock-step trial, printed action by action; with RUN_DIR, journaled there with its
/// frames, as the live planner writes them.
#[derive(Debug, Parser)]
#[command(name = "trial")]
struct Args {
    /// Knot tier, 1 to 5.
    #[arg(value_parser = parse_tier)]
    tier: Tier,
    /// Knot seed.
    seed: u64,
    /// H, H+L, H+S, H+L+S or O (ground-truth perception).
    #[arg(value_parser = parse_policy)]
    policy: TrialPolicy,
    /// Folder for the journal and frames.
    run_dir: Option<PathBuf>,
}

fn main() -> ExitCode {
    platform::log::init("trial");
    let args = Args::parse();
    let config = match StackConfig::defaults() {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(2);
        }
    };
    // O (with or without grasp noise) perceives from the simulator: no models to load.
    let mut perception = match args.policy {
        TrialPolicy::Oracle | TrialPolicy::NoisyOracle(_) => None,
        TrialPolicy::Learned(_) => match Perception::start(&config) {
            Ok(p) => Some(p),
            Err(e) => {
                tracing::error!("cannot start perception: {e}");
                return ExitCode::FAILURE;
            }
        },
    };
    let spec = TrialSpec {
        tier: args.tier,
        seed: args.seed,
        policy: args.policy,
    };
    match run_trial(
        &config,
        perception.as_mut(),
        &KnotCache::default(),
        spec,
        args.run_dir,
        true,
    ) {
        Ok(r) => {
            // Not a log line: the trial's result is the binary's output, on stdout, after the
            // planner's per-action lines.
            println!("{r:?}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}
