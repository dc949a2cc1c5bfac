//! `report RUN_DIR`: writes the episode report of a run folder (its `journal.jsonl` and the
//! frames it names) as `RUN_DIR/report.md` and `RUN_DIR/figures/`, and prints what it wrote.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

/// Writes the episode report of a run folder: RUN_DIR/report.md and RUN_DIR/figures/.
#[derive(Debug, Parser)]
#[command(name = "report")]
struct Args {
    /// A run folder holding journal.jsonl
    #[arg(value_name = "RUN_DIR")]
    run_dir: PathBuf,
}

fn main() -> ExitCode {
    platform::log::init("report");
    // A usage error: clap's message on stderr and exit code 2; --help on stdout, exit 0.
    let args = Args::parse();
    match report::write_report(&args.run_dir) {
        Ok(s) => {
            // Not a log line: what was written is the command's output, on stdout.
            println!(
                "report: {} steps, {} figures written, {}",
                s.steps,
                s.figures_written,
                s.report_path.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn one_run_folder_and_nothing_else() {
        let args = Args::try_parse_from(["report", "runs/main-1"]).unwrap();
        assert_eq!(args.run_dir, PathBuf::from("runs/main-1"));
        for bad in [
            &["report"][..],
            &["report", "a", "b"],
            &["report", "--x", "a"],
        ] {
            let e = Args::try_parse_from(bad).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{bad:?}: {e}");
        }
        let usage = Args::command().render_usage().to_string();
        assert!(usage.contains("report <RUN_DIR>"), "{usage}");
    }
}
