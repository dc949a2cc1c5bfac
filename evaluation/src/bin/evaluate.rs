//! The paper's experiment in lock-step simulation: tiers x policies x trials, success by the
//! paper's definition, Table I's medians per success, failure modes A-E. Writes `trials.csv`,
//! `table.md` and `success.svg` to the output folder.
//!
//! `cargo run --release -p evaluation --bin evaluate -- [--trials 12] [--threads 2]
//!  [--out evaluation/results] [--tiers 1,2,3,4,5] [--first-seed 2001]`

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;

use evaluation::{FailureMode, TrialResult, TrialSpec, run_trial};
use perception_proc::Perception;
use sim::knots::Tier;
use stack_config::{Policy, StackConfig};

const POLICIES: [Policy; 4] = [Policy::H, Policy::HL, Policy::HS, Policy::HLS];

fn policy_name(p: Policy) -> &'static str {
    match p {
        Policy::H => "H",
        Policy::HL => "H+L",
        Policy::HS => "H+S",
        Policy::HLS => "H+L+S",
    }
}

fn arg<T: std::str::FromStr>(args: &[String], flag: &str, default: T) -> Result<T, String> {
    stack_config::cli::flag_value(args, flag).map(|v| v.unwrap_or(default))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let parsed = (|| -> Result<_, String> {
        let trials: u64 = arg(&args, "--trials", 12)?;
        let threads: usize = arg(&args, "--threads", 2)?;
        let out: String = arg(&args, "--out", "evaluation/results".to_string())?;
        let tiers: String = arg(&args, "--tiers", "1,2,3,4,5".to_string())?;
        let first_seed: u64 = arg(&args, "--first-seed", 2001)?;
        let tiers = tiers
            .split(',')
            .map(|t| {
                t.trim()
                    .parse()
                    .ok()
                    .and_then(Tier::from_number)
                    .ok_or(format!("bad tier {t:?}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok((
            trials,
            threads.max(1),
            PathBuf::from(out),
            tiers,
            first_seed,
        ))
    })();
    let (trials, threads, out, tiers, first_seed) = match parsed {
        Ok(p) => p,
        Err(e) => {
            eprintln!("evaluate: {e}");
            return ExitCode::from(2);
        }
    };
    let config = match StackConfig::defaults() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("evaluate: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("evaluate: {}: {e}", out.display());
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
    let mut csv = match std::fs::File::create(&csv_path) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("evaluate: {}: {e}", csv_path.display());
            return ExitCode::FAILURE;
        }
    };
    let _ = writeln!(
        csv,
        "tier,seed,policy,success,end,actions,node_deletions,recoveries,failure,wedge_events,faults,arm_s,wall_s"
    );
    let mut results = Vec::new();
    let mut errors = 0;
    for r in rx {
        match r {
            Ok(t) => {
                let _ = writeln!(
                    csv,
                    "{},{},{},{},\"{}\",{},{},{},{},{},{},{:.1},{:.1}",
                    t.spec.tier.number(),
                    t.spec.seed,
                    policy_name(t.spec.policy),
                    t.success,
                    t.end,
                    t.actions,
                    t.node_deletions,
                    t.recoveries,
                    t.failure
                        .map(|f| f.letter().to_string())
                        .unwrap_or_default(),
                    t.wedge_events,
                    t.faults,
                    t.arm_s,
                    t.wall_s
                );
                let _ = csv.flush();
                eprintln!(
                    "[{}/{total}, {:.0} s] tier {} seed {} {}: {} ({}, {} actions)",
                    results.len() + 1,
                    started.elapsed().as_secs_f64(),
                    t.spec.tier.number(),
                    t.spec.seed,
                    policy_name(t.spec.policy),
                    if t.success { "success" } else { "failure" },
                    t.end,
                    t.actions
                );
                results.push(t);
            }
            Err(e) => {
                errors += 1;
                eprintln!("evaluate: trial failed to run: {e}");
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
            eprintln!("evaluate: {}: {e}", p.display());
        }
    };
    write("table.md", &table);
    write("success.svg", &svg(&results, &tiers, trials));
    println!("{table}");
    if errors > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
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
        by.entry((r.spec.tier.number(), policy_name(r.spec.policy)))
            .or_default()
            .push(r);
    }
    for tier in tiers {
        for p in POLICIES {
            let Some(rs) = by.get(&(tier.number(), policy_name(p))) else {
                continue;
            };
            let ok: Vec<&&TrialResult> = rs.iter().filter(|r| r.success).collect();
            let med =
                |f: &dyn Fn(&TrialResult) -> u32| median(ok.iter().map(|r| f(r) as f64).collect());
            let count = |m: FailureMode| rs.iter().filter(|r| r.failure == Some(m)).count();
            s.push_str(&format!(
                "| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                tier.number(),
                policy_name(p),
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

/// Success rate per tier and policy as grouped bars.
fn svg(results: &[TrialResult], tiers: &[Tier], trials: u64) -> String {
    let (w, h, left, bottom) = (720.0, 360.0, 50.0, 40.0);
    let colours = ["#7f7f7f", "#1f77b4", "#ff7f0e", "#2ca02c"];
    let group = (w - left - 20.0) / tiers.len().max(1) as f64;
    let bar = group / 5.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"16\">Lock-step success rate per tier ({trials} trials each)</text>\n"
    );
    let plot_h = h - bottom - 30.0;
    for k in 0..=4 {
        let y = h - bottom - plot_h * k as f64 / 4.0;
        s.push_str(&format!(
            "<line x1=\"{left}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/><text x=\"8\" y=\"{}\">{}%</text>\n",
            w - 20.0,
            y + 4.0,
            k * 25
        ));
    }
    for (i, tier) in tiers.iter().enumerate() {
        let x0 = left + group * i as f64 + bar / 2.0;
        for (j, p) in POLICIES.iter().enumerate() {
            let rs: Vec<&TrialResult> = results
                .iter()
                .filter(|r| r.spec.tier == *tier && r.spec.policy == *p)
                .collect();
            let rate = if rs.is_empty() {
                0.0
            } else {
                rs.iter().filter(|r| r.success).count() as f64 / rs.len() as f64
            };
            let bh = plot_h * rate;
            let x = x0 + bar * j as f64;
            s.push_str(&format!(
                "<rect x=\"{x:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{bh:.1}\" fill=\"{}\"/>\n",
                h - bottom - bh,
                bar * 0.9,
                colours[j]
            ));
        }
        s.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{}\">tier {}</text>\n",
            x0 + bar,
            h - bottom + 16.0,
            tier.number()
        ));
    }
    for (j, p) in POLICIES.iter().enumerate() {
        let x = left + 10.0 + 90.0 * j as f64;
        s.push_str(&format!(
            "<rect x=\"{x}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{}\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
            h - 16.0,
            colours[j],
            x + 16.0,
            h - 6.0,
            policy_name(*p)
        ));
    }
    s.push_str("</svg>\n");
    let _ = Path::new(".");
    s
}
