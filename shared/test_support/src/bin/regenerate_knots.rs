//! Generates every knot of `test_support::knots::KNOTS` and writes its file (two at a time:
//! this project's machines have two cores). `--only TIER:SEED` writes one.

use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

use sim::cable::CableParams;
use sim::knot_fixture;
use sim::knots::{Tier, generate};
use test_support::knots::{KNOTS, path};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut todo: Vec<(Tier, u64)> = match args.as_slice() {
        [] => KNOTS
            .iter()
            .flat_map(|(t, seeds)| seeds.iter().map(move |s| (*t, *s)))
            .collect(),
        [flag, one] if flag == "--only" => match parse(one) {
            Some(k) => vec![k],
            None => {
                eprintln!("regenerate_knots: --only TIER:SEED (TIER 1-5), not {one:?}");
                return ExitCode::from(2);
            }
        },
        _ => {
            eprintln!("usage: regenerate_knots [--only TIER:SEED]");
            return ExitCode::from(2);
        }
    };
    todo.reverse();
    let todo = Mutex::new(todo);
    let failed = Mutex::new(Vec::new());
    let params = CableParams::default();
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                while let Some((tier, seed)) = todo.lock().ok().and_then(|mut t| t.pop()) {
                    let started = Instant::now();
                    let written = generate(tier, seed, &params)
                        .map_err(|e| e.to_string())
                        .and_then(|k| {
                            let text = knot_fixture::to_text(&k, tier, seed, &params);
                            std::fs::write(path(tier, seed), text).map_err(|e| e.to_string())
                        });
                    let took = started.elapsed().as_secs_f64();
                    match written {
                        Ok(()) => println!("tier {} seed {seed}: {took:.1} s", tier.number()),
                        Err(e) => {
                            eprintln!("tier {} seed {seed}: {e}", tier.number());
                            if let Ok(mut f) = failed.lock() {
                                f.push((tier, seed));
                            }
                        }
                    }
                }
            });
        }
    });
    match failed.into_inner() {
        Ok(f) if f.is_empty() => ExitCode::SUCCESS,
        _ => ExitCode::FAILURE,
    }
}

fn parse(s: &str) -> Option<(Tier, u64)> {
    let (t, seed) = s.split_once(':')?;
    Some((Tier::from_number(t.parse().ok()?)?, seed.parse().ok()?))
}
