//! `report RUN_DIR`: writes the episode report of a run folder (its `journal.jsonl` and the
//! frames it names) as `RUN_DIR/report.md` and `RUN_DIR/figures/`, and prints what it wrote.

use std::path::Path;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run_dir] = args.as_slice() else {
        eprintln!("usage: report RUN_DIR   (a run folder holding journal.jsonl)");
        return ExitCode::from(2);
    };
    match report::write_report(Path::new(run_dir)) {
        Ok(s) => {
            println!(
                "report: {} steps, {} figures written, {}",
                s.steps,
                s.figures_written,
                s.report_path.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("report: {e}");
            ExitCode::FAILURE
        }
    }
}
