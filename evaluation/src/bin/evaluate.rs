//! The paper's experiment in lock-step simulation: tiers x policies x trials, success by the
//! paper's definition and clean success, Table I's medians per success, endings by kind,
//! failure modes A-E, the learned-minus-oracle gap, the paper's Table I beside ours. Writes
//! `trials.csv`, `table.md` and `success.svg` to the output folder.
//!
//! `cargo run --release -p evaluation --bin evaluate -- [--trials 12] [--threads 2]
//!  [--out evaluation/results] [--tiers 1,2,3,4,5] [--first-seed 2001]
//!  [--policies H,H+L,H+S,H+L+S,O]`

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;

use clap::Parser;
use evaluation::cli::{POLICIES, parse_policy, parse_tier};
use evaluation::{
    Ending, FailureMode, GraspNoise, GraspTally, KnotCache, TrialPolicy, TrialResult, TrialSpec,
    run_trial,
};
use perception_proc::Perception;
use plotters::prelude::*;
use sim::knots::Tier;
use stack_config::{Policy, StackConfig};

/// The lock-step evaluation: every tier x policy x trial, the same knots for every policy.
#[derive(Debug, Parser)]
#[command(name = "evaluate")]
struct Args {
    /// Trials per tier and policy.
    #[arg(long, default_value_t = 12)]
    trials: u64,
    /// Worker threads, each with its own perception (at least 1).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Output folder for trials.csv, table.md and success.svg.
    #[arg(long, default_value = "evaluation/results")]
    out: PathBuf,
    /// Tiers to run, comma separated.
    #[arg(long, value_delimiter = ',', value_parser = parse_tier, default_value = "1,2,3,4,5")]
    tiers: Vec<Tier>,
    /// Seed of each tier's first trial; trial k uses first-seed + k.
    #[arg(long, default_value_t = DEFAULT_FIRST_SEED)]
    first_seed: u64,
    /// Policies to run, comma separated: H, H+L, H+S, H+L+S, O (ground-truth perception),
    /// O+3px and O+10px (O with Gaussian noise on its grasp points).
    #[arg(long, value_delimiter = ',', value_parser = parse_policy, default_value = "H,H+L,H+S,H+L+S,O,O+3px,O+10px")]
    policies: Vec<TrialPolicy>,
    /// The stack's configuration file (the planner's and the primitives' settings, the models'
    /// folder); without it, the defaults (`config/stack.toml` as built).
    #[arg(long)]
    config: Option<PathBuf>,
}

/// The held-out seeds begin here (2001-2012 for 12 trials): calibration uses others.
const DEFAULT_FIRST_SEED: u64 = 2001;

fn main() -> ExitCode {
    platform::log::init("evaluate");
    let args = Args::parse();
    let (trials, threads, out, tiers, first_seed, policies) = (
        args.trials,
        args.threads.max(1),
        args.out,
        args.tiers,
        args.first_seed,
        args.policies,
    );
    // The models load only where a learned policy runs (O needs none).
    let needs_models = policies
        .iter()
        .any(|p| matches!(p, TrialPolicy::Learned(_)));
    let config_file = args.config.clone();
    let loaded = match &config_file {
        Some(path) => StackConfig::load(path),
        None => StackConfig::defaults(),
    };
    let config = match loaded {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&out) {
        tracing::error!("{}: {e}", out.display());
        return ExitCode::FAILURE;
    }

    // The same seeds for every policy: each policy meets the same knots.
    let mut specs = Vec::new();
    for &tier in &tiers {
        for k in 0..trials {
            for &policy in &policies {
                specs.push(TrialSpec {
                    tier,
                    seed: first_seed + k,
                    policy,
                });
            }
        }
    }
    let total = specs.len();
    specs.reverse();
    let queue = Arc::new(Mutex::new(specs));
    let (tx, rx) = mpsc::channel::<Result<TrialResult, String>>();
    let started = Instant::now();
    // Every policy meets the same knots: each is generated once.
    let knots = Arc::new(KnotCache::default());
    let mut workers = Vec::new();
    for _ in 0..threads {
        let queue = queue.clone();
        let knots = knots.clone();
        let tx = tx.clone();
        let config = config.clone();
        workers.push(std::thread::spawn(move || {
            let mut perception = match needs_models.then(|| Perception::start(&config)) {
                None => None,
                Some(Ok(p)) => Some(p),
                Some(Err(e)) => {
                    let _ = tx.send(Err(format!("cannot start perception: {e}")));
                    return;
                }
            };
            loop {
                let Some(spec) = queue.lock().ok().and_then(|mut q| q.pop()) else {
                    return;
                };
                let r = run_trial(&config, perception.as_mut(), &knots, spec, None, false)
                    .map_err(|e| format!("{spec:?}: {e}"));
                if tx.send(r).is_err() {
                    return;
                }
            }
        }));
    }
    drop(tx);

    let csv_path = out.join("trials.csv");
    let mut csv = match trials_csv(&csv_path) {
        Ok(w) => w,
        Err(e) => {
            tracing::error!("{}: {e}", csv_path.display());
            return ExitCode::FAILURE;
        }
    };
    let mut results = Vec::new();
    let mut errors = 0;
    for r in rx {
        match r {
            Ok(t) => {
                // Each row as it comes (flushed), so an evaluation cut short keeps its trials.
                if let Err(e) = write_row(&mut csv, &t) {
                    tracing::warn!("{}: {e}", csv_path.display());
                }
                tracing::info!(
                    "[{}/{total}, {:.0} s] tier {} seed {} {}: {} ({}, {} actions)",
                    results.len() + 1,
                    started.elapsed().as_secs_f64(),
                    t.spec.tier.number(),
                    t.spec.seed,
                    t.spec.policy.name(),
                    if t.clean_success {
                        "clean success"
                    } else if t.success {
                        "success"
                    } else {
                        "failure"
                    },
                    t.end,
                    t.actions
                );
                results.push(t);
            }
            Err(e) => {
                errors += 1;
                tracing::error!("trial failed to run: {e}");
            }
        }
    }
    for w in workers {
        let _ = w.join();
    }
    let elapsed = started.elapsed().as_secs_f64();
    let run = Run {
        tiers: &tiers,
        policies: &policies,
        trials,
        elapsed_s: elapsed,
        threads,
        first_seed,
        errors,
        machine: machine(),
        config: config_file.as_deref(),
        models: if needs_models {
            model_digests(Path::new(&config.perception.models_dir))
        } else {
            Vec::new()
        },
    };
    let table = table(&results, &run);
    let write = |name: &str, text: &str| {
        let p = out.join(name);
        if let Err(e) = std::fs::write(&p, text) {
            tracing::error!("{}: {e}", p.display());
        }
    };
    write("table.md", &table);
    match success_plot(&results, &tiers, &policies, trials) {
        Ok(svg) => write("success.svg", &svg),
        Err(e) => tracing::error!("success.svg: {e}"),
    }
    // Not a log line: the table is the binary's result, on stdout.
    println!("{table}");
    if errors > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// trials.csv's columns, one row per trial.
const CSV_COLUMNS: [&str; 24] = [
    "tier",
    "seed",
    "policy",
    "success",
    "clean_success",
    "ending",
    "end",
    "actions",
    "node_deletions",
    "recoveries",
    "failure",
    "wedge_events",
    "wedged_at_end",
    "grasps_one_strand",
    "grasps_several_strands",
    "grasps_missed",
    "grasps_slipped",
    "carried_frames",
    "refusals",
    "faults",
    "arm_s",
    "world_s",
    "wall_s",
    "cut_short",
];

/// trials.csv, created with its header row.
fn trials_csv(path: &Path) -> Result<csv::Writer<std::fs::File>, csv::Error> {
    let mut w = csv::Writer::from_path(path)?;
    w.write_record(CSV_COLUMNS)?;
    w.flush()?;
    Ok(w)
}

/// Appends `t`'s row and flushes it to the file.
fn write_row(w: &mut csv::Writer<std::fs::File>, t: &TrialResult) -> Result<(), csv::Error> {
    w.write_record(csv_row(t))?;
    w.flush()?;
    Ok(())
}

/// One trial's row of trials.csv: the ending by its kind's name and in words, the failure as its
/// letter (empty for a success), the seconds to a tenth.
fn csv_row(t: &TrialResult) -> [String; 24] {
    [
        t.spec.tier.number().to_string(),
        t.spec.seed.to_string(),
        t.spec.policy.name().to_string(),
        t.success.to_string(),
        t.clean_success.to_string(),
        t.ending.name().to_string(),
        t.end.clone(),
        t.actions.to_string(),
        t.node_deletions.to_string(),
        t.recoveries.to_string(),
        t.failure
            .map(|f| f.letter().to_string())
            .unwrap_or_default(),
        t.wedge_events.to_string(),
        t.wedged_at_end.to_string(),
        t.grasps.one_strand.to_string(),
        t.grasps.several_strands.to_string(),
        t.grasps.missed.to_string(),
        t.grasps.slipped.to_string(),
        t.carried_frames.to_string(),
        t.refusals.to_string(),
        t.faults.to_string(),
        format!("{:.1}", t.arm_s),
        format!("{:.1}", t.world_s),
        format!("{:.1}", t.wall_s),
        t.cut_short.to_string(),
    ]
}

fn fmt(v: Option<f64>) -> String {
    v.map(|m| format!("{m:.1}").trim_end_matches(".0").to_string())
        .unwrap_or("-".into())
}

/// What was run, for the table's header.
struct Run<'a> {
    tiers: &'a [Tier],
    policies: &'a [TrialPolicy],
    trials: u64,
    elapsed_s: f64,
    threads: usize,
    first_seed: u64,
    errors: usize,
    /// The CPU the run had, in words.
    machine: String,
    /// The configuration file given, if not the defaults.
    config: Option<&'a Path>,
    /// The model files the learned policies ran with and their SHA-256 (empty for O alone).
    models: Vec<(String, String)>,
}

/// The CPU in words, from /proc/cpuinfo, and the cores this process may use: "AMD EPYC, 2
/// cores". Timings in the table are this machine's.
fn machine() -> String {
    let model = platform::sched::cpu_model().unwrap_or_else(|| "an unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model}, {cores} cores")
}

/// Each model file of `dir` with the first 16 hex digits of its SHA-256 (the model cards give
/// the whole digest), or why it could not be read.
fn model_digests(dir: &Path) -> Vec<(String, String)> {
    use sha2::{Digest, Sha256};
    perception_proc::models::MODEL_FILES
        .iter()
        .map(|file| {
            let path = dir.join(file);
            let digest = match std::fs::read(&path) {
                Ok(bytes) => {
                    let d = Sha256::digest(&bytes);
                    d.iter().take(8).map(|b| format!("{b:02x}")).collect()
                }
                Err(e) => format!("unreadable: {e}"),
            };
            (path.display().to_string(), digest)
        })
        .collect()
}

/// The command that makes this table again: the options that differ from their defaults.
fn command_line(run: &Run) -> String {
    let names: Vec<&str> = run.policies.iter().map(|p| p.name()).collect();
    let mut c = format!(
        "cargo run --release -p evaluation --bin evaluate -- --trials {} --threads {} --policies {}",
        run.trials,
        run.threads,
        names.join(",")
    );
    if run.first_seed != DEFAULT_FIRST_SEED {
        c.push_str(&format!(" --first-seed {}", run.first_seed));
    }
    if run.tiers.len() != Tier::ALL.len() {
        let tiers: Vec<String> = run.tiers.iter().map(|t| t.number().to_string()).collect();
        c.push_str(&format!(" --tiers {}", tiers.join(",")));
    }
    if let Some(path) = run.config {
        c.push_str(&format!(" --config {}", path.display()));
    }
    c
}

/// One row of the paper's Table I: success out of 12 and the failure modes A-E.
struct PaperRow {
    tier: u32,
    policy: Policy,
    successes: u32,
    failures: [u32; 5],
}

const fn paper(tier: u32, policy: Policy, successes: u32, failures: [u32; 5]) -> PaperRow {
    PaperRow {
        tier,
        policy,
        successes,
        failures,
    }
}

/// Table I of the paper ("Untangling Dense Non-Planar Knots", physical results on the dVRK,
/// 12 trials per tier and policy): success and failure modes A-E, copied as printed.
const PAPER_TABLE_I: [PaperRow; 20] = [
    paper(1, Policy::H, 6, [1, 3, 0, 2, 0]),
    paper(1, Policy::HL, 6, [2, 2, 0, 2, 0]),
    paper(1, Policy::HS, 6, [0, 0, 0, 6, 0]),
    paper(1, Policy::HLS, 8, [1, 1, 2, 0, 0]),
    paper(2, Policy::H, 4, [1, 6, 0, 1, 0]),
    paper(2, Policy::HL, 7, [0, 4, 0, 1, 0]),
    paper(2, Policy::HS, 8, [2, 0, 0, 1, 1]),
    paper(2, Policy::HLS, 9, [1, 0, 1, 0, 1]),
    paper(3, Policy::H, 0, [0, 7, 0, 3, 2]),
    paper(3, Policy::HL, 6, [1, 5, 0, 0, 0]),
    paper(3, Policy::HS, 4, [3, 0, 1, 3, 1]),
    paper(3, Policy::HLS, 8, [1, 0, 1, 2, 0]),
    paper(4, Policy::H, 1, [3, 6, 0, 1, 1]),
    paper(4, Policy::HL, 5, [3, 4, 0, 0, 0]),
    paper(4, Policy::HS, 4, [4, 0, 0, 3, 1]),
    paper(4, Policy::HLS, 10, [2, 0, 0, 0, 0]),
    paper(5, Policy::H, 0, [1, 10, 0, 1, 0]),
    paper(5, Policy::HL, 0, [1, 9, 0, 1, 1]),
    paper(5, Policy::HS, 3, [1, 0, 2, 6, 0]),
    paper(5, Policy::HLS, 6, [2, 0, 0, 4, 0]),
];

/// The paper's Table I row for `tier` and `policy` (none for O: the paper has no oracle).
fn paper_row(tier: Tier, policy: TrialPolicy) -> Option<&'static PaperRow> {
    let TrialPolicy::Learned(p) = policy else {
        return None;
    };
    PAPER_TABLE_I
        .iter()
        .find(|r| r.tier == tier.number() && r.policy == p)
}

/// The trials of each (tier, policy), in the run's order.
fn group<'r>(
    results: &'r [TrialResult],
    run: &Run,
) -> Vec<(Tier, TrialPolicy, Vec<&'r TrialResult>)> {
    let mut out = Vec::new();
    for &tier in run.tiers {
        for &policy in run.policies {
            let rs: Vec<&TrialResult> = results
                .iter()
                .filter(|r| r.spec.tier == tier && r.spec.policy == policy)
                .collect();
            if !rs.is_empty() {
                out.push((tier, policy, rs));
            }
        }
    }
    out
}

/// k of n with its Wilson 95% interval in percent: "9/12 (47-91%)".
fn fraction(k: usize, n: usize) -> String {
    match stats::wilson_95(k as u64, n as u64) {
        Some((lo, hi)) => format!("{k}/{n} ({:.0}-{:.0}%)", lo * 100.0, hi * 100.0),
        None => format!("{k}/{n}"),
    }
}

/// k of n as a percentage (0 without trials).
fn percent(k: usize, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        100.0 * k as f64 / n as f64
    }
}

fn table(results: &[TrialResult], run: &Run) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "# Lock-step evaluation: {} tiers x {} policies x {} trials\n\n",
        run.tiers.len(),
        run.policies.len(),
        run.trials
    ));
    s.push_str(&format!(
        "Command: `{}`\n\
         (seeds {}-{}, the same knots for every policy). Took {:.1} min of wall time with {} worker threads on {}; {} trials failed to run.\n\n",
        command_line(run),
        run.first_seed,
        run.first_seed + run.trials - 1,
        run.elapsed_s / 60.0,
        run.threads,
        run.machine,
        run.errors
    ));
    if !run.models.is_empty() {
        let models: Vec<String> = run
            .models
            .iter()
            .map(|(path, digest)| format!("`{path}` (SHA-256 {digest}...)"))
            .collect();
        s.push_str(&format!(
            "Models of the learned policies: {}.\n\n",
            models.join(", ")
        ));
    }
    // The physics' pace in lock-step: simulated world time over the wall time of the trials
    // (each worker thread one core).
    let world: f64 = results.iter().map(|r| r.world_s).sum();
    let wall: f64 = results.iter().map(|r| r.wall_s).sum();
    if wall > 0.0 {
        s.push_str(&format!(
            "Simulated world: {:.0} s in {:.0} s of trial wall time, {:.2} simulated seconds per wall-clock second per worker.\n\n",
            world,
            wall,
            world / wall
        ));
    }
    s.push_str("Success: at most one crossing and no knot at the end (the paper's definition), from the simulator's ground truth. Clean: the episode was ended by Eq. 4 \"untangled\" (for O, its ground-truth check) and the simulator agrees; an episode that ended any other way (out of reach, say) is never clean, whatever the cable's state. O: the same planner (H+L+S), commander, primitives and world, with the simulator's ground truth for perception. Medians per success.\n\n");
    s.push_str("Failure modes (Sec. VI-D), by what ended the episode: C Eq. 4 said untangled and the simulator disagrees; D no progress (Eq. 4) or the action cap, unless at the end a jaw is wedged (B) or the cable is off the table (E); E a grasp out of reach; A the arm failed; P (not the paper's) perception failed. Cut short: the trial used up its simulated work (`TRIAL_SUBSTEP_BUDGET`, 600 simulated seconds at the most substeps per frame): counted apart, never as a failure mode. Wedges, refusals and faults along the way are counted separately below.\n\n");
    s.push_str("| tier | policy | success | clean | node deletions | recoveries | total actions | A | B | C | D | E | P | cut short |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let groups = group(results, run);
    for (tier, policy, rs) in &groups {
        let ok: Vec<&&TrialResult> = rs.iter().filter(|r| r.success).collect();
        let clean = rs.iter().filter(|r| r.clean_success).count();
        let med = |f: &dyn Fn(&TrialResult) -> u32| {
            stats::median(&stats::sorted(ok.iter().map(|r| f(r) as f64).collect()))
        };
        let count = |m: FailureMode| rs.iter().filter(|r| r.failure == Some(m)).count();
        let uses_recoveries = policy.planner_policy().uses_spiderman();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} |",
            tier.number(),
            policy.name(),
            fraction(ok.len(), rs.len()),
            fraction(clean, rs.len()),
            fmt(med(&|r| r.node_deletions)),
            if uses_recoveries {
                fmt(med(&|r| r.recoveries))
            } else {
                "-".into()
            },
            fmt(med(&|r| r.actions)),
        ));
        for m in FailureMode::ALL {
            s.push_str(&format!(" {} |", count(m)));
        }
        s.push_str(&format!(" {} |", rs.iter().filter(|r| r.cut_short).count()));
        s.push('\n');
    }

    s.push_str("\n## Endings and events\n\nWhat ended each episode, by kind; then trials with a wedge (a jaw opened and stayed caught) at some point, trials with a jaw still wedged at the end, trials in which the cable hung from a tool that held none of it (caught on or between its open blades, lifted over 2 cm: the grip model saw no wedge), grasps refused outside the workspace, arm faults.\n\n| tier | policy |");
    for e in Ending::ALL {
        s.push_str(&format!(" {} |", e.name()));
    }
    s.push_str(" wedged trials | wedged at end | carried trials | refusals | faults |\n|---|---|");
    for _ in 0..Ending::ALL.len() + 5 {
        s.push_str("---|");
    }
    s.push('\n');
    for (tier, policy, rs) in &groups {
        s.push_str(&format!("| {} | {} |", tier.number(), policy.name()));
        for e in Ending::ALL {
            s.push_str(&format!(
                " {} |",
                rs.iter().filter(|r| r.ending == e).count()
            ));
        }
        s.push_str(&format!(
            " {} | {} | {} | {} | {} |\n",
            rs.iter().filter(|r| r.wedge_events > 0).count(),
            rs.iter().filter(|r| r.wedged_at_end).count(),
            rs.iter().filter(|r| r.carried_frames > 0).count(),
            rs.iter().map(|r| r.refusals).sum::<u32>(),
            rs.iter().map(|r| r.faults).sum::<u32>(),
        ));
    }

    s.push_str(&grasp_table(results, run));

    let learned = run
        .policies
        .iter()
        .any(|p| matches!(p, TrialPolicy::Learned(_)));
    // The gap needs both sides; the paper has rows for the learned policies only.
    if learned && run.policies.contains(&TrialPolicy::Oracle) {
        s.push_str(&oracle_gap(&groups, run));
    }
    if learned {
        s.push_str(&beside_the_paper(&groups));
    }
    s
}

/// What the jaws closed on, per policy over every tier: the share of closings that took one
/// strand, several, or nothing, and the grips the cable then pulled out of the jaws. Beside O,
/// O+3px and O+10px this is what a grasp's precision does in the physics.
fn grasp_table(results: &[TrialResult], run: &Run) -> String {
    let mut s = String::from(
        "\n## Grasps\n\nEvery closing of a jaw, per policy over every tier: on one strand, on two or more, on nothing (the jaw pressed the strand into the foam or closed beside it); then grips the cable pulled out of the jaws.\n\n| policy | closings | one strand | several | nothing | slipped out |\n|---|---|---|---|---|---|\n",
    );
    for &policy in run.policies {
        let mut tally = GraspTally::default();
        for r in results.iter().filter(|r| r.spec.policy == policy) {
            tally.add(&r.grasps);
        }
        let n = tally.closings() as usize;
        let share = |k: u32| format!("{} ({:.0}%)", k, percent(k as usize, n));
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            policy.name(),
            n,
            share(tally.one_strand),
            share(tally.several_strands),
            share(tally.missed),
            tally.slipped,
        ));
    }
    s
}

/// The learned policies' success minus O's, per tier, in percentage points (success, and clean
/// success in brackets): how much of the shortfall is perception's.
fn oracle_gap(groups: &[(Tier, TrialPolicy, Vec<&TrialResult>)], run: &Run) -> String {
    let learned: Vec<TrialPolicy> = run
        .policies
        .iter()
        .copied()
        .filter(|p| matches!(p, TrialPolicy::Learned(_)))
        .collect();
    let mut s = String::from(
        "\n## Learned minus oracle\n\nSuccess rate of each learned policy minus O's on the same knots, percentage points (clean success in brackets); negative: perception costs that much.\n\n| tier | O success | O clean |",
    );
    for p in &learned {
        s.push_str(&format!(" {} - O |", p.name()));
    }
    s.push_str("\n|---|---|---|");
    for _ in &learned {
        s.push_str("---|");
    }
    s.push('\n');
    let rate = |tier: Tier, policy: TrialPolicy| {
        groups
            .iter()
            .find(|(t, p, _)| *t == tier && *p == policy)
            .map(|(_, _, rs)| {
                let ok = rs.iter().filter(|r| r.success).count();
                let clean = rs.iter().filter(|r| r.clean_success).count();
                (
                    percent(ok, rs.len()),
                    percent(clean, rs.len()),
                    ok,
                    clean,
                    rs.len(),
                )
            })
    };
    for &tier in run.tiers {
        let Some((o, oc, ok, clean, n)) = rate(tier, TrialPolicy::Oracle) else {
            continue;
        };
        s.push_str(&format!(
            "| {} | {} | {} |",
            tier.number(),
            fraction(ok, n),
            fraction(clean, n)
        ));
        for &p in &learned {
            match rate(tier, p) {
                Some((l, lc, ..)) => s.push_str(&format!(" {:+.0} ({:+.0}) |", l - o, lc - oc)),
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s
}

/// Our success beside the paper's Table I, row for row.
fn beside_the_paper(groups: &[(Tier, TrialPolicy, Vec<&TrialResult>)]) -> String {
    let mut s = String::from(
        "\n## Beside the paper's Table I\n\nThe paper's physical results on the dVRK (Table I, 12 trials per row; failure modes A-E as printed) beside this simulation's. The paper has no oracle policy.\n\n| tier | policy | paper success | paper A/B/C/D/E | our success | our clean | our A/B/C/D/E |\n|---|---|---|---|---|---|---|\n",
    );
    for (tier, policy, rs) in groups {
        let Some(row) = paper_row(*tier, *policy) else {
            continue;
        };
        let ok = rs.iter().filter(|r| r.success).count();
        let clean = rs.iter().filter(|r| r.clean_success).count();
        let ours: Vec<String> = FailureMode::PAPER
            .iter()
            .map(|m| {
                rs.iter()
                    .filter(|r| r.failure == Some(*m))
                    .count()
                    .to_string()
            })
            .collect();
        let theirs: Vec<String> = row.failures.iter().map(|n| n.to_string()).collect();
        s.push_str(&format!(
            "| {} | {} | {}/12 | {} | {} | {} | {} |\n",
            tier.number(),
            policy.name(),
            row.successes,
            theirs.join("/"),
            fraction(ok, rs.len()),
            fraction(clean, rs.len()),
            ours.join("/"),
        ));
    }
    s
}

/// The bars' colours: the learned policies in [`POLICIES`] order, then O.
const COLOURS: [RGBColor; 7] = [
    RGBColor(0x7f, 0x7f, 0x7f),
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0xc5, 0xb0, 0xd5),
    RGBColor(0xe3, 0x77, 0xc2),
];

/// `policy`'s bar colour, the same whichever policies a run has.
fn colour(policy: TrialPolicy) -> RGBColor {
    match policy {
        TrialPolicy::Learned(p) => COLOURS[POLICIES.iter().position(|q| *q == p).unwrap_or(0)],
        TrialPolicy::Oracle => COLOURS[4],
        TrialPolicy::NoisyOracle(GraspNoise::Px3) => COLOURS[5],
        TrialPolicy::NoisyOracle(GraspNoise::Px10) => COLOURS[6],
    }
}

/// The fraction of `policy`'s trials of `tier` that succeeded (0 without trials).
fn success_rate(results: &[TrialResult], tier: Tier, policy: TrialPolicy) -> f64 {
    let (ok, n) = results
        .iter()
        .filter(|r| r.spec.tier == tier && r.spec.policy == policy)
        .fold((0, 0), |(ok, n), r| (ok + r.success as usize, n + 1));
    if n == 0 { 0.0 } else { ok as f64 / n as f64 }
}

/// The x axis' label at `x`: the tier whose group is centred there, if any.
fn tier_label(tiers: &[Tier], x: f64) -> String {
    let i = x.round();
    match tiers.get(i as usize) {
        Some(t) if (x - i).abs() < 1e-6 && i >= 0.0 => format!("tier {}", t.number()),
        _ => String::new(),
    }
}

/// Success rate per tier and policy as grouped bars: an SVG document.
fn success_plot(
    results: &[TrialResult],
    tiers: &[Tier],
    policies: &[TrialPolicy],
    trials: u64,
) -> Result<String, DrawingAreaErrorKind<std::io::Error>> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 360)).into_drawing_area();
        root.fill(&WHITE)?;
        // Tier i's group is centred on x = i, where the axis' whole-number labels name it.
        let groups = tiers.len().max(1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("Lock-step success rate per tier ({trials} trials each)"),
                ("sans-serif", 14),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(-0.5..groups - 0.5, 0.0..100.0)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .light_line_style(TRANSPARENT)
            .x_labels(tiers.len())
            .x_label_formatter(&|x| tier_label(tiers, *x))
            .y_labels(6)
            .y_label_formatter(&|y| format!("{y:.0}%"))
            .draw()?;
        // The group's 0.8 of width shared among the policies.
        let width = 0.8 / policies.len().max(1) as f64;
        for (j, policy) in policies.iter().enumerate() {
            let colour = colour(*policy);
            let bars = tiers.iter().enumerate().map(move |(i, tier)| {
                let x = i as f64 - 0.4 + width * j as f64;
                let rate = 100.0 * success_rate(results, *tier, *policy);
                Rectangle::new([(x, 0.0), (x + 0.9 * width, rate)], colour.filled())
            });
            chart
                .draw_series(bars)?
                .label(policy.name())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 12, y + 6)], colour.filled())
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(tier: Tier, seed: u64, policy: Policy, success: bool, actions: u32) -> TrialResult {
        trial_of(tier, seed, TrialPolicy::Learned(policy), success, actions)
    }

    /// A trial that ended by Eq. 4 "untangled" when it succeeded, else by no progress.
    fn trial_of(
        tier: Tier,
        seed: u64,
        policy: TrialPolicy,
        success: bool,
        actions: u32,
    ) -> TrialResult {
        TrialResult {
            spec: TrialSpec { tier, seed, policy },
            success,
            clean_success: success,
            ending: if success {
                Ending::Untangled
            } else {
                Ending::NoProgress
            },
            end: "perception failed: refused query 1001: status 2: \"no frame\", after 2 s".into(),
            actions,
            node_deletions: actions / 2,
            recoveries: 0,
            failure: (!success).then_some(FailureMode::NoProgress),
            wedge_events: 0,
            wedged_at_end: false,
            grasps: GraspTally {
                one_strand: 3,
                several_strands: 1,
                missed: 1,
                slipped: 0,
            },
            carried_frames: 0,
            refusals: 0,
            faults: 0,
            arm_s: 12.34,
            cut_short: false,
            world_s: 20.0,
            slept_frames: 0,
            wall_s: 5.06,
        }
    }

    fn run<'a>(tiers: &'a [Tier], policies: &'a [TrialPolicy], trials: u64) -> Run<'a> {
        Run {
            tiers,
            policies,
            trials,
            elapsed_s: 60.0,
            threads: 2,
            first_seed: 1,
            errors: 0,
            machine: "a test CPU, 2 cores".into(),
            config: None,
            models: vec![("models/hulk.onnx".into(), "0123456789abcdef".into())],
        }
    }

    #[test]
    fn csv_rows_are_escaped_and_keep_their_columns() {
        let dir = test_support::temp_dir("evaluate_csv");
        let path = dir.path().join("trials.csv");
        let mut w = trials_csv(&path).unwrap();
        write_row(&mut w, &trial(Tier::T2, 2001, Policy::HLS, false, 7)).unwrap();
        drop(w);
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(CSV_COLUMNS.join(",").as_str()));
        assert_eq!(
            lines.next(),
            Some(
                "2,2001,H+L+S,false,false,no_progress,\"perception failed: refused query 1001: status 2: \"\"no frame\"\", after 2 s\",7,3,0,D,0,false,3,1,1,0,0,0,0,12.3,20.0,5.1,false"
            )
        );
        // Read back, the quoted end is one field again.
        let mut reader = csv::Reader::from_path(&path).unwrap();
        let row = reader.records().next().unwrap().unwrap();
        assert_eq!(row.len(), CSV_COLUMNS.len());
        assert_eq!(&row[6], trial(Tier::T2, 1, Policy::H, false, 0).end);
    }

    #[test]
    fn the_plot_has_a_bar_per_tier_and_policy() {
        let tiers = [Tier::T1, Tier::T3];
        let policies: Vec<TrialPolicy> = POLICIES
            .into_iter()
            .map(TrialPolicy::Learned)
            .chain([TrialPolicy::Oracle])
            .collect();
        let results = [
            trial(Tier::T1, 1, Policy::H, true, 3),
            trial(Tier::T1, 2, Policy::H, false, 3),
            trial(Tier::T3, 1, Policy::HLS, true, 3),
            trial_of(Tier::T3, 1, TrialPolicy::Oracle, true, 3),
        ];
        let learned = TrialPolicy::Learned;
        assert_eq!(success_rate(&results, Tier::T1, learned(Policy::H)), 0.5);
        assert_eq!(success_rate(&results, Tier::T3, learned(Policy::HLS)), 1.0);
        assert_eq!(success_rate(&results, Tier::T3, learned(Policy::HL)), 0.0);
        assert_eq!(success_rate(&results, Tier::T3, TrialPolicy::Oracle), 1.0);
        let svg = success_plot(&results, &tiers, &policies, 2).unwrap();
        assert!(svg.starts_with("<svg"), "{svg}");
        assert!(svg.contains("Lock-step success rate per tier (2 trials each)"));
        for label in ["tier 1", "tier 3", "H+L+S", "O", "0%", "20%", "100%"] {
            assert!(
                svg.contains(&format!("\n{label}\n")),
                "{label} missing: {svg}"
            );
        }
        assert_eq!(tier_label(&tiers, 1.0), "tier 3");
        assert_eq!(tier_label(&tiers, 0.5), "");
        assert_eq!(tier_label(&tiers, -1.0), "");
        assert_eq!(tier_label(&tiers, 2.0), "");
    }

    #[test]
    fn table_medians_are_per_success() {
        let results = [
            trial(Tier::T1, 1, Policy::H, true, 3),
            trial(Tier::T1, 2, Policy::H, true, 6),
            trial(Tier::T1, 3, Policy::H, false, 30),
        ];
        let policies = [TrialPolicy::Learned(Policy::H)];
        let md = table(&results, &run(&[Tier::T1], &policies, 3));
        // Two successes: median actions (3 + 6) / 2, node deletions (1 + 3) / 2; one D.
        assert!(
            md.contains(
                "| 1 | H | 2/3 (21-94%) | 2/3 (21-94%) | 2 | - | 4.5 | 0 | 0 | 0 | 1 | 0 | 0 | 0 |"
            ),
            "{md}"
        );
        // Endings by kind: two untangled, one no progress.
        assert!(
            md.contains("| 1 | H | 2 | 1 | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 0 | 0 |"),
            "{md}"
        );
        // Beside the paper's Table I (tier 1, H: 6/12, A-E 1/3/0/2/0); no oracle, no gap.
        assert!(
            md.contains("| 1 | H | 6/12 | 1/3/0/2/0 | 2/3 (21-94%) | 2/3 (21-94%) | 0/0/0/1/0 |"),
            "{md}"
        );
        assert!(!md.contains("Learned minus oracle"), "{md}");
    }

    #[test]
    fn the_grasp_table_sums_each_policys_closings_over_its_trials() {
        let results = [
            trial(Tier::T1, 1, Policy::H, true, 3),
            trial(Tier::T2, 1, Policy::H, false, 30),
        ];
        let policies = [TrialPolicy::Learned(Policy::H)];
        let md = table(&results, &run(&[Tier::T1, Tier::T2], &policies, 1));
        // Each trial closed 3 times on one strand, once on two, once on nothing.
        assert!(
            md.contains("| H | 10 | 6 (60%) | 2 (20%) | 2 (20%) | 0 |"),
            "{md}"
        );
    }

    #[test]
    fn the_table_says_its_command_seeds_machine_and_models() {
        let results = [trial(Tier::T1, 101, Policy::H, true, 3)];
        let policies = [TrialPolicy::Learned(Policy::H)];
        let mut r = run(&[Tier::T1, Tier::T4], &policies, 4);
        r.first_seed = 101;
        let md = table(&results, &r);
        assert!(
            md.contains(
                "`cargo run --release -p evaluation --bin evaluate -- --trials 4 --threads 2 --policies H --first-seed 101 --tiers 1,4`"
            ),
            "{md}"
        );
        assert!(md.contains("(seeds 101-104,"), "{md}");
        assert!(md.contains("on a test CPU, 2 cores;"), "{md}");
        assert!(
            md.contains("`models/hulk.onnx` (SHA-256 0123456789abcdef...)"),
            "{md}"
        );
        // The held-out seeds on every tier: the defaults are left out.
        r.first_seed = DEFAULT_FIRST_SEED;
        r.tiers = &Tier::ALL;
        let md = table(&results, &r);
        assert!(md.contains("--policies H`"), "{md}");
    }

    #[test]
    fn an_oracle_only_run_has_neither_gap_nor_paper_rows() {
        let results = [trial_of(Tier::T1, 1, TrialPolicy::Oracle, true, 2)];
        let policies = [TrialPolicy::Oracle];
        let md = table(&results, &run(&[Tier::T1], &policies, 1));
        assert!(
            md.contains("| 1 | O | 1/1 (21-100%) | 1/1 (21-100%) |"),
            "{md}"
        );
        assert!(!md.contains("Learned minus oracle"), "{md}");
        assert!(!md.contains("Beside the paper"), "{md}");
    }

    #[test]
    fn a_success_out_of_reach_is_not_clean() {
        let mut lucky = trial(Tier::T1, 1, Policy::H, true, 3);
        lucky.ending = Ending::OutOfReach;
        lucky.clean_success = false;
        let policies = [TrialPolicy::Learned(Policy::H)];
        let md = table(&[lucky], &run(&[Tier::T1], &policies, 1));
        assert!(
            md.contains("| 1 | H | 1/1 (21-100%) | 0/1 (0-79%) |"),
            "{md}"
        );
    }

    #[test]
    fn the_gap_is_learned_minus_oracle_per_tier() {
        let results = [
            trial(Tier::T2, 1, Policy::HLS, true, 3),
            trial(Tier::T2, 2, Policy::HLS, false, 3),
            trial_of(Tier::T2, 1, TrialPolicy::Oracle, true, 3),
            trial_of(Tier::T2, 2, TrialPolicy::Oracle, true, 3),
        ];
        let policies = [TrialPolicy::Learned(Policy::HLS), TrialPolicy::Oracle];
        let md = table(&results, &run(&[Tier::T2], &policies, 2));
        assert!(
            md.contains("| tier | O success | O clean | H+L+S - O |"),
            "{md}"
        );
        assert!(
            md.contains("| 2 | 2/2 (34-100%) | 2/2 (34-100%) | -50 (-50) |"),
            "{md}"
        );
        // O has no row beside the paper's.
        assert!(
            md.contains("| 2 | H+L+S | 9/12 | 1/0/1/0/1 | 1/2 (9-91%) | 1/2 (9-91%) | 0/0/0/1/0 |"),
            "{md}"
        );
        let (_, paper) = md.split_once("## Beside the paper").unwrap();
        assert!(!paper.contains("| 2 | O | "), "{md}");
    }

    #[test]
    fn the_paper_table_has_every_tier_and_policy_once() {
        for tier in [Tier::T1, Tier::T2, Tier::T3, Tier::T4, Tier::T5] {
            for p in POLICIES {
                let row = paper_row(tier, TrialPolicy::Learned(p)).unwrap();
                // Twelve trials: successes plus failures.
                assert_eq!(
                    row.successes + row.failures.iter().sum::<u32>(),
                    12,
                    "{tier:?} {p:?}"
                );
            }
            assert!(paper_row(tier, TrialPolicy::Oracle).is_none());
        }
    }
}
