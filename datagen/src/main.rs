//! datagen: writes the training datasets from the simulator.
//!
//! cargo run --release -p datagen -- --out data [--preset full|smoke] [--train-seeds 1-30]
//!     [--threads N] [--config FILE] [--states DIR] [--kept-knots DIR]
//! cargo run --release -p datagen -- --states data/states --add-seeds 19-40
//!
//! With `--add-seeds` it simulates the episodes of those seeds that the store does not keep
//! yet and adds them (and renders a dataset too when `--out` is given). Without it, it renders
//! `--out` from every kept training episode, simulating the preset's seeds that are missing.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use datagen::{Generator, Preset};
use stack_config::StackConfig;

/// Writes the HULK, LOKI and SPiDERMan datasets (training/DATASETS.md) from the simulator.
#[derive(Debug, Parser)]
#[command(name = "datagen")]
struct Args {
    /// Output folder of the rendered dataset (not needed with --add-seeds alone).
    #[arg(long)]
    out: Option<PathBuf>,
    /// How much data: full (what the shipped models were trained on) or smoke (a few of
    /// everything, for the test suite).
    #[arg(long, default_value = "full", value_parser = parse_preset)]
    preset: Preset,
    /// Worker threads.
    #[arg(long, default_value_t = std::thread::available_parallelism().map_or(2, |n| n.get()))]
    threads: usize,
    /// The stack's configuration file (default: the built-in defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The store of kept cable states (`data/states` in the repository): kept episodes are
    /// read, not simulated again, and simulated ones are added; the train split renders every
    /// kept training episode, the DAgger rounds' among them (the states the learned policy
    /// visited, `cargo run -p evaluation --bin dagger -- --states DIR`, labelled by the
    /// oracle). A store made under other physics or configuration is refused.
    #[arg(long)]
    states: Option<PathBuf>,
    /// Simulate the episodes of these training seeds (first-last, every tier) that the store
    /// lacks, and keep them.
    #[arg(long, value_parser = datagen::preset::parse_train_seeds)]
    add_seeds: Option<std::ops::RangeInclusive<u64>>,
    /// Settled knots kept as files (`t{tier}-{seed}.knot`, as `cargo run -p test_support --bin
    /// regenerate_knots` writes them): read instead of generated where this generator made them.
    #[arg(long)]
    kept_knots: Option<PathBuf>,
    /// The train split's knot seeds, first-last, instead of the preset's (never a held-out
    /// seed): a smaller retrain that fits the time at hand.
    #[arg(long, value_parser = datagen::preset::parse_train_seeds)]
    train_seeds: Option<std::ops::RangeInclusive<u64>>,
    /// Take the store given by --states, made under this stamp (its manifest's `stamp`), as
    /// made under this generator's: every file rewritten with the same states. Only for a change
    /// checked to leave every kept state as it was (a key added at a default that reproduces the
    /// behaviour before it, say); a store of any other stamp is refused.
    #[arg(long, requires = "states")]
    restamp_from: Option<String>,
}

fn parse_preset(name: &str) -> Result<Preset, String> {
    Preset::named(name).ok_or(format!("unknown preset {name} (full or smoke)"))
}

fn main() -> ExitCode {
    platform::log::init("datagen");
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let config = match &args.config {
        Some(p) => StackConfig::load(p).map_err(|e| e.to_string())?,
        None => StackConfig::defaults().map_err(|e| e.to_string())?,
    };
    if let (Some(from), Some(dir)) = (&args.restamp_from, &args.states) {
        let to = datagen::store::stamp(&config);
        let n = datagen::store::restamp(dir, from, &to).map_err(|e| e.to_string())?;
        println!(
            "restamped {n} files of {}: {from:?} -> {to:?}",
            dir.display()
        );
    }
    let mut generator = Generator::new(config, args.threads)?;
    if let Some(dir) = &args.states {
        generator = generator.with_store(dir).map_err(|e| e.to_string())?;
    }
    generator.kept_knots = args.kept_knots.clone();
    let preset = match args.train_seeds.clone() {
        Some(seeds) => args.preset.clone().with_train_seeds(seeds),
        None => args.preset.clone(),
    };
    if let Some(seeds) = args.add_seeds.clone() {
        let run = generator.add_seeds(&preset.splits[0], seeds)?;
        println!(
            "added {} states from {} episodes in {:.0} s with {} threads: {:.1} states a minute",
            run.states, run.episodes, run.seconds, run.threads, run.states_per_minute
        );
    }
    let Some(out) = &args.out else {
        if args.add_seeds.is_none() && args.restamp_from.is_none() {
            return Err(
                "nothing to do: give --out (render a dataset), --add-seeds or --restamp-from"
                    .into(),
            );
        }
        return Ok(());
    };
    let counts = generator.run(&preset, out)?;
    // Not log lines: what was written (each split, then the folder) is the binary's result, on
    // stdout; its progress is logged.
    for (split, c) in counts {
        println!(
            "{split}: {} states ({} with the tools in view, {} the policy's), {} HULK frames ({} with a Node Deletion), {} LOKI crops, {} density frames",
            c.states,
            c.approach_states,
            c.policy_states,
            c.hulk_frames,
            c.hulk_with_node_deletion,
            c.loki_crops,
            c.density_frames
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}
