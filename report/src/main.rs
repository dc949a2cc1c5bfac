//! `report RUN_DIR`: writes the episode report of a run folder (its `journal.jsonl` and the
//! frames it names) as `RUN_DIR/report.md` and `RUN_DIR/figures/`, and prints what it wrote;
//! with the folder's recording (`episode.mcap`) its report too. `report FILE.mcap`: the report
//! of that recording alone.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

/// Writes the episode report of a run folder: RUN_DIR/report.md and RUN_DIR/figures/ (and,
/// when it holds episode.mcap, episode_report.md); or of a recording given as FILE.mcap.
#[derive(Debug, Parser)]
#[command(name = "report")]
struct Args {
    /// A run folder holding journal.jsonl, or a recording (.mcap)
    #[arg(value_name = "RUN_DIR")]
    run_dir: PathBuf,
}

fn main() -> ExitCode {
    platform::log::init("report");
    // A usage error: clap's message on stderr and exit code 2; --help on stdout, exit 0.
    let args = Args::parse();
    let is_recording = args
        .run_dir
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    if is_recording {
        return recording_report(&args.run_dir);
    }
    let journal = said(report::write_report(&args.run_dir), |s| {
        format!(
            "report: {} steps, {} figures written, {}",
            s.steps,
            s.figures_written,
            s.report_path.display()
        )
    });
    let recording = args.run_dir.join("episode.mcap");
    if recording.is_file() && recording_report(&recording) != ExitCode::SUCCESS {
        return ExitCode::FAILURE;
    }
    journal
}

fn recording_report(path: &std::path::Path) -> ExitCode {
    said(report::write_recording_report(path), |s| {
        format!(
            "report: recording of {} messages, {} figures written, {}",
            s.messages,
            s.figures_written,
            s.report_path.display()
        )
    })
}

/// What was written is the command's output, on stdout (not a log line); a failure is logged.
fn said<S>(written: Result<S, report::ReportError>, line: impl Fn(&S) -> String) -> ExitCode {
    match written {
        Ok(s) => {
            println!("{}", line(&s));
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
