//! datagen: writes the training datasets from the simulator.
//!
//! cargo run --release -p datagen -- --out data [--preset full|smoke] [--threads N] [--config FILE]

use std::path::PathBuf;
use std::process::ExitCode;

use datagen::{Generator, Preset};
use stack_config::StackConfig;

const USAGE: &str = "usage: datagen --out DIR [--preset full|smoke] [--threads N] [--config FILE]";

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("datagen: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let mut out = None;
    let mut preset = "full".to_string();
    let mut threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let mut config_path = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value\n{USAGE}"));
        match a.as_str() {
            "--out" => out = Some(PathBuf::from(value()?)),
            "--preset" => preset = value()?,
            "--threads" => {
                threads = value()?
                    .parse()
                    .map_err(|_| format!("--threads: not a number\n{USAGE}"))?
            }
            "--config" => config_path = Some(PathBuf::from(value()?)),
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            other => return Err(format!("unknown argument {other}\n{USAGE}")),
        }
    }
    let out = out.ok_or(format!("--out is required\n{USAGE}"))?;
    let preset = Preset::named(&preset).ok_or(format!("unknown preset {preset}\n{USAGE}"))?;
    let config = match config_path {
        Some(p) => StackConfig::load(&p).map_err(|e| e.to_string())?,
        None => StackConfig::defaults().map_err(|e| e.to_string())?,
    };
    let generator = Generator::new(config, threads)?;
    let counts = generator.run(&preset, &out)?;
    for (split, c) in counts {
        println!(
            "{split}: {} states, {} HULK frames ({} with a Node Deletion), {} LOKI crops, {} density frames",
            c.states, c.hulk_frames, c.hulk_with_node_deletion, c.loki_crops, c.density_frames
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}
