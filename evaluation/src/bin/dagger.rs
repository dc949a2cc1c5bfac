//! A DAgger round's states: the learned policy (H+L+S by default, with the models in
//! `perception.models_dir`) runs lock-step trials on training seeds, and the cable as it stood
//! at each of its queries is kept in the store of cable states (`datagen::store`), one episode
//! per tier and seed under the digest of the models that drove it. `datagen --states DIR`
//! then renders those states with the oracle's and labels them with the oracle, so the
//! policy's own mistakes become training data, and every round's states accumulate.
//!
//! `cargo run --release -p evaluation --bin dagger -- --states data/states [--seeds 1-30]
//!  [--tiers 1,2,3,4,5] [--threads 2] [--policy H+L+S]`
//!
//! A (tier, seed) the store keeps for these models is skipped: a stopped run resumes, and the
//! manifest records the round's states per minute.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use clap::Parser;
use datagen::episodes::{CableSample, Source};
use datagen::store::{self, EpisodeKey, RunRecord, StateStore};
use evaluation::cli::{parse_policy, parse_tier};
use evaluation::{KnotCache, KnotCacheError, TrialPolicy, TrialSpec, run_trial_looking};
use perception_proc::Perception;
use sim::knots::Tier;
use stack_config::StackConfig;

#[derive(Debug, Parser)]
#[command(name = "dagger")]
struct Args {
    /// The store of kept cable states (`data/states`): the round's episodes are added to it.
    #[arg(long)]
    states: PathBuf,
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
    let kept = match StateStore::open(&args.states, &store::stamp(&config)) {
        Ok(s) => s,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let models = match models_digest(&config) {
        Ok(d) => d,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let mut todo = Vec::new();
    for &tier in &args.tiers {
        for seed in args.seeds.clone() {
            let key = EpisodeKey::policy(tier.number(), seed, models);
            if !kept.has(&key) {
                todo.push((tier, seed, key));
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
    let started_unix_ns = store::unix_now_ns();
    let seeds = [*args.seeds.start(), *args.seeds.end()];
    let threads = args.threads.max(1);
    let policy_name = args.policy.name().to_string();
    // The round's record in the manifest, rewritten after every episode kept (under the
    // tally's lock): what it has kept, and how fast.
    let record = move |(episodes, states): (usize, usize), finished: bool| RunRecord {
        policy: Some(policy_name.clone()),
        ..RunRecord::measured(
            started_unix_ns,
            started,
            seeds,
            (episodes, states),
            threads,
            finished,
        )
    };
    let failed = Arc::new(Mutex::new(0usize));
    let tally = Arc::new(Mutex::new((0usize, 0usize)));
    let workers: Vec<_> = (0..threads)
        .map(|_| {
            let (queue, knots, config) = (queue.clone(), knots.clone(), config.clone());
            let (failed, tally, kept, record) =
                (failed.clone(), tally.clone(), kept.clone(), record.clone());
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
                while let Some((tier, seed, key)) = queue.lock().ok().and_then(|mut q| q.pop()) {
                    // A seed whose knot cannot be tied gives no states (and is not tried again).
                    if let Err(e @ KnotCacheError::Untieable { .. }) = knots.world(tier, seed) {
                        tracing::warn!("no states from {e}");
                        if let Err(e) = kept.write(&key, &[]) {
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
                        kept.write(&key, &states).map_err(|e| e.to_string())?;
                        let mut t = tally.lock().unwrap_or_else(|p| p.into_inner());
                        *t = (t.0 + 1, t.1 + states.len());
                        kept.write_manifest(Some(record(*t, false)))
                            .map_err(|e| e.to_string())?;
                        Ok((result, states.len()))
                    });
                    match written {
                        Ok((result, n)) => {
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
    let done = *tally.lock().unwrap_or_else(|p| p.into_inner());
    let run = record(done, failed == 0);
    if let Err(e) = kept.write_manifest(Some(run.clone())) {
        tracing::error!("{e}");
        return ExitCode::FAILURE;
    }
    // The binary's result, not a log line: what it kept.
    println!(
        "{} trials, {} states kept in {} under models {models:08x} ({:.0} s, {:.1} states a minute, {failed} failed)",
        total - failed.min(total),
        done.1,
        args.states.display(),
        run.seconds,
        run.states_per_minute
    );
    if failed > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// The digest of the model files the policy runs with (`perception.models_dir`): the round's
/// episodes are kept under it.
fn models_digest(config: &StackConfig) -> Result<u32, String> {
    let dir = std::path::Path::new(&config.perception.models_dir);
    let files = perception_proc::models::MODEL_FILES
        .iter()
        .map(|f| std::fs::read(dir.join(f)).map_err(|e| format!("{}: {e}", dir.join(f).display())))
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&[u8]> = files.iter().map(Vec::as_slice).collect();
    Ok(store::models_digest(&refs))
}
