//! The paper's experiment in lock-step simulation: tiers x policies x trials, success by the
//! paper's definition, Table I's medians per success, failure modes A-E. Writes `trials.csv`,
//! `table.md` and `success.svg` to the output folder.
//!
//! `cargo run --release -p evaluation --bin evaluate -- [--trials 12] [--threads 2]
//!  [--out evaluation/results] [--tiers 1,2,3,4,5] [--first-seed 2001]`

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;

use clap::Parser;
use evaluation::cli::{POLICIES, parse_tier};
use evaluation::{FailureMode, TrialResult, TrialSpec, run_trial};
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
    #[arg(long, default_value_t = 2001)]
    first_seed: u64,
}

fn main() -> ExitCode {
    platform::log::init("evaluate");
    let args = Args::parse();
    let (trials, threads, out, tiers, first_seed) = (
        args.trials,
        args.threads.max(1),
        args.out,
        args.tiers,
        args.first_seed,
    );
    let config = match StackConfig::defaults() {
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
            for policy in POLICIES {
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
    let mut workers = Vec::new();
    for _ in 0..threads {
        let queue = queue.clone();
        let tx = tx.clone();
        let config = config.clone();
        workers.push(std::thread::spawn(move || {
            let mut perception = match Perception::start(&config) {
                Ok(p) => p,
                Err(e) => {
                    let _ = tx.send(Err(format!("cannot start perception: {e}")));
                    return;
                }
            };
            loop {
                let Some(spec) = queue.lock().ok().and_then(|mut q| q.pop()) else {
                    return;
                };
                let r = run_trial(&config, &mut perception, spec, None, false)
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
                    if t.success { "success" } else { "failure" },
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
    let table = table(
        &results, &tiers, trials, elapsed, threads, first_seed, errors,
    );
    let write = |name: &str, text: &str| {
        let p = out.join(name);
        if let Err(e) = std::fs::write(&p, text) {
            tracing::error!("{}: {e}", p.display());
        }
    };
    write("table.md", &table);
    match success_plot(&results, &tiers, trials) {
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
const CSV_COLUMNS: [&str; 13] = [
    "tier",
    "seed",
    "policy",
    "success",
    "end",
    "actions",
    "node_deletions",
    "recoveries",
    "failure",
    "wedge_events",
    "faults",
    "arm_s",
    "wall_s",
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

/// One trial's row of trials.csv: the failure as its letter (empty for a success), the
/// seconds to a tenth.
fn csv_row(t: &TrialResult) -> [String; 13] {
    [
        t.spec.tier.number().to_string(),
        t.spec.seed.to_string(),
        t.spec.policy.name().to_string(),
        t.success.to_string(),
        t.end.clone(),
        t.actions.to_string(),
        t.node_deletions.to_string(),
        t.recoveries.to_string(),
        t.failure
            .map(|f| f.letter().to_string())
            .unwrap_or_default(),
        t.wedge_events.to_string(),
        t.faults.to_string(),
        format!("{:.1}", t.arm_s),
        format!("{:.1}", t.wall_s),
    ]
}

fn fmt(v: Option<f64>) -> String {
    v.map(|m| format!("{m:.1}").trim_end_matches(".0").to_string())
        .unwrap_or("-".into())
}

fn table(
    results: &[TrialResult],
    tiers: &[Tier],
    trials: u64,
    elapsed_s: f64,
    threads: usize,
    first_seed: u64,
    errors: usize,
) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "# Lock-step evaluation: {} tiers x {} policies x {trials} trials\n\n",
        tiers.len(),
        POLICIES.len()
    ));
    s.push_str(&format!(
        "Command: `cargo run --release -p evaluation --bin evaluate -- --trials {trials} --threads {threads}`\n\
         (seeds {first_seed}-{}, the same knots for every policy). Took {:.1} min of wall time with {threads} worker threads on this machine; {errors} trials failed to run.\n\n",
        first_seed + trials - 1,
        elapsed_s / 60.0
    ));
    s.push_str("Success: at most one crossing and no knot at the end (the paper's definition), from the simulator's ground truth. Medians per success. Failure modes as in Sec. VI-D: A arm fault or unexecutable grasp, B jaw wedged in the cable, C premature termination (Eq. 4 said untangled), D no progress (Eq. 4) or the action cap, E cable out of the reachable workspace.\n\n");
    s.push_str("| tier | policy | success | node deletions | recoveries | total actions | A | B | C | D | E |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut by: BTreeMap<(u32, &str), Vec<&TrialResult>> = BTreeMap::new();
    for r in results {
        by.entry((r.spec.tier.number(), r.spec.policy.name()))
            .or_default()
            .push(r);
    }
    for tier in tiers {
        for p in POLICIES {
            let Some(rs) = by.get(&(tier.number(), p.name())) else {
                continue;
            };
            let ok: Vec<&&TrialResult> = rs.iter().filter(|r| r.success).collect();
            let med = |f: &dyn Fn(&TrialResult) -> u32| {
                stats::median(&stats::sorted(ok.iter().map(|r| f(r) as f64).collect()))
            };
            let count = |m: FailureMode| rs.iter().filter(|r| r.failure == Some(m)).count();
            s.push_str(&format!(
                "| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                tier.number(),
                p.name(),
                ok.len(),
                rs.len(),
                fmt(med(&|r| r.node_deletions)),
                if matches!(p, Policy::H | Policy::HL) {
                    "-".into()
                } else {
                    fmt(med(&|r| r.recoveries))
                },
                fmt(med(&|r| r.actions)),
                count(FailureMode::ArmFailure),
                count(FailureMode::Wedged),
                count(FailureMode::PrematureTermination),
                count(FailureMode::NoProgress),
                count(FailureMode::LeftWorkspace),
            ));
        }
    }
    let _ = trials;
    s
}

/// The bars' colours, by policy in [`POLICIES`] order.
const COLOURS: [RGBColor; 4] = [
    RGBColor(0x7f, 0x7f, 0x7f),
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
];

/// The fraction of `policy`'s trials of `tier` that succeeded (0 without trials).
fn success_rate(results: &[TrialResult], tier: Tier, policy: Policy) -> f64 {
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
        for (j, (policy, colour)) in POLICIES.iter().zip(COLOURS).enumerate() {
            let bars = tiers.iter().enumerate().map(|(i, tier)| {
                let x = i as f64 - 0.4 + 0.2 * j as f64;
                let rate = 100.0 * success_rate(results, *tier, *policy);
                Rectangle::new([(x, 0.0), (x + 0.18, rate)], colour.filled())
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
        TrialResult {
            spec: TrialSpec { tier, seed, policy },
            success,
            end: "perception failed: refused query 1001: status 2: \"no frame\", after 2 s".into(),
            actions,
            node_deletions: actions / 2,
            recoveries: 0,
            failure: (!success).then_some(FailureMode::NoProgress),
            wedge_events: 0,
            faults: 0,
            arm_s: 12.34,
            wall_s: 5.06,
        }
    }

    #[test]
    fn csv_rows_are_escaped_and_keep_their_columns() {
        let dir = std::env::temp_dir().join(format!("evaluate_csv_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("trials.csv");
        let mut w = trials_csv(&path).unwrap();
        write_row(&mut w, &trial(Tier::T2, 2001, Policy::HLS, false, 7)).unwrap();
        drop(w);
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(CSV_COLUMNS.join(",").as_str()));
        assert_eq!(
            lines.next(),
            Some(
                "2,2001,H+L+S,false,\"perception failed: refused query 1001: status 2: \"\"no frame\"\", after 2 s\",7,3,0,D,0,0,12.3,5.1"
            )
        );
        // Read back, the quoted end is one field again.
        let mut reader = csv::Reader::from_path(&path).unwrap();
        let row = reader.records().next().unwrap().unwrap();
        assert_eq!(row.len(), CSV_COLUMNS.len());
        assert_eq!(&row[4], trial(Tier::T2, 1, Policy::H, false, 0).end);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_plot_has_a_bar_per_tier_and_policy() {
        let tiers = [Tier::T1, Tier::T3];
        let results = [
            trial(Tier::T1, 1, Policy::H, true, 3),
            trial(Tier::T1, 2, Policy::H, false, 3),
            trial(Tier::T3, 1, Policy::HLS, true, 3),
        ];
        assert_eq!(success_rate(&results, Tier::T1, Policy::H), 0.5);
        assert_eq!(success_rate(&results, Tier::T3, Policy::HLS), 1.0);
        assert_eq!(success_rate(&results, Tier::T3, Policy::HL), 0.0);
        let svg = success_plot(&results, &tiers, 2).unwrap();
        assert!(svg.starts_with("<svg"), "{svg}");
        assert!(svg.contains("Lock-step success rate per tier (2 trials each)"));
        for label in ["tier 1", "tier 3", "H+L+S", "0%", "20%", "100%"] {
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
        let md = table(&results, &[Tier::T1], 3, 60.0, 2, 1, 0);
        // Two successes: median actions (3 + 6) / 2, node deletions (1 + 3) / 2; one D.
        assert!(
            md.contains("| 1 | H | 2/3 | 2 | - | 4.5 | 0 | 0 | 0 | 1 | 0 |"),
            "{md}"
        );
    }
}
