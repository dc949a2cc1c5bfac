//! A DAgger round's states: the learned policy (H+L+S by default, with the models in
//! `perception.models_dir`) runs lock-step trials on training seeds, and the cable as it stood
//! at each of its queries is written out, one file per tier and seed. `datagen --policy-states
//! DIR` then renders those states and labels them with the oracle, so the policy's own mistakes
//! become training data.
//!
//! `cargo run --release -p evaluation --bin dagger -- --out DIR [--seeds 1-30]
//!  [--tiers 1,2,3,4,5] [--threads 2] [--policy H+L+S]`
//!
//! A (tier, seed) whose file exists is skipped: a stopped run resumes.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use clap::Parser;
use datagen::episodes::{CableSample, Source};
use datagen::states::write_states;
use evaluation::cli::{parse_policy, parse_tier};
use evaluation::{KnotCache, KnotCacheError, TrialPolicy, TrialSpec, run_trial_looking};
use perception_proc::Perception;
use sim::knots::Tier;
use stack_config::StackConfig;

#[derive(Debug, Parser)]
#[command(name = "dagger")]
struct Args {
    /// Folder for the states, one `t<tier>_s<seed>.jsonl` per trial.
    #[arg(long)]
    out: PathBuf,
    /// Training seeds, first-last (never the held-out 1001-1006 or 2001-2012).
    #[arg(long, default_value = "1-30", value_parser = datagen::preset::parse_train_seeds)]
    seeds: std::ops::RangeInclusive<u64>,
    #[arg(long, value_delimiter = ',', value_parser = parse_tier, default_value = "1,2,3,4,5")]
    tiers: Vec<Tier>,
    /// Worker threads, each with its own perception.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// The learned policy whose states are collected.
    #[arg(long, value_parser = parse_policy, default_value = "H+L+S")]
    policy: TrialPolicy,
}

fn main() -> ExitCode {
    platform::log::init("dagger");
    let args = Args::parse();
    if !matches!(args.policy, TrialPolicy::Learned(_)) {
        tracing::error!("the oracle's states come from datagen itself; name a learned policy");
        return ExitCode::from(2);
    }
    let config = match StackConfig::defaults() {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        tracing::error!("{}: {e}", args.out.display());
        return ExitCode::FAILURE;
    }
    let mut todo = Vec::new();
    for &tier in &args.tiers {
        for seed in args.seeds.clone() {
            let path = args.out.join(format!("t{}_s{seed}.jsonl", tier.number()));
            if !path.is_file() {
                todo.push((tier, seed, path));
            }
        }
    }
    let total = todo.len();
    tracing::info!(
        "{total} trials of {} to run ({} done before)",
        args.policy.name(),
        args.tiers.len() as u64 * (args.seeds.end() - args.seeds.start() + 1) - total as u64
    );
    todo.reverse();
    let queue = Arc::new(Mutex::new(todo));
    let knots = Arc::new(KnotCache::default());
    let started = Instant::now();
    let failed = Arc::new(Mutex::new(0usize));
    let states_written = Arc::new(Mutex::new(0usize));
    let workers: Vec<_> = (0..args.threads.max(1))
        .map(|_| {
            let (queue, knots, config) = (queue.clone(), knots.clone(), config.clone());
            let (failed, states_written) = (failed.clone(), states_written.clone());
            let policy = args.policy;
            std::thread::spawn(move || {
                let mut perception = match Perception::start(&config) {
                    Ok(p) => p,
                    Err(e) => {
                        tracing::error!("cannot start perception: {e}");
                        *failed.lock().unwrap_or_else(|p| p.into_inner()) += 1;
                        return;
                    }
                };
                while let Some((tier, seed, path)) = queue.lock().ok().and_then(|mut q| q.pop()) {
                    // A seed whose knot cannot be tied gives no states (and is not tried again).
                    if let Err(e @ KnotCacheError::Untieable { .. }) = knots.world(tier, seed) {
                        tracing::warn!("no states from {e}");
                        if let Err(e) = write_states(&path, &[]) {
                            tracing::error!("{e}");
                            *failed.lock().unwrap_or_else(|p| p.into_inner()) += 1;
                        }
                        continue;
                    }
                    let spec = TrialSpec { tier, seed, policy };
                    let r = run_trial_looking(
                        &config,
                        Some(&mut perception),
                        &knots,
                        spec,
                        None,
                        false,
                    );
                    let written = r.and_then(|(result, looked_at)| {
                        let states: Vec<CableSample> = looked_at
                            .into_iter()
                            .enumerate()
                            .map(|(k, points)| {
                                CableSample::at_rest(
                                    tier.number(),
                                    seed,
                                    k as u32,
                                    Source::Policy,
                                    points,
                                )
                            })
                            .collect();
                        write_states(&path, &states)?;
                        Ok((result, states.len()))
                    });
                    match written {
                        Ok((result, n)) => {
                            *states_written.lock().unwrap_or_else(|p| p.into_inner()) += n;
                            tracing::info!(
                                "tier {} seed {seed}: {n} states, {} after {} actions ({:.0} s)",
                                tier.number(),
                                result.end,
                                result.actions,
                                result.wall_s
                            );
                        }
                        Err(e) => {
                            tracing::error!("tier {} seed {seed}: {e}", tier.number());
                            *failed.lock().unwrap_or_else(|p| p.into_inner()) += 1;
                        }
                    }
                }
            })
        })
        .collect();
    for w in workers {
        let _ = w.join();
    }
    let failed = *failed.lock().unwrap_or_else(|p| p.into_inner());
    let n = *states_written.lock().unwrap_or_else(|p| p.into_inner());
    // The binary's result, not a log line: what it wrote.
    println!(
        "{} trials, {n} states in {} ({:.0} s, {failed} failed)",
        total - failed.min(total),
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    if failed > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
