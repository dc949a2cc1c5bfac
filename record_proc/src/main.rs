//! record_proc binary: where to record, then the recording loop.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use stack_config::cli::ConfigArgs;
use time::OffsetDateTime;
use time::macros::format_description;

/// The recorder: every bus stream into an MCAP file, and the live Foxglove view.
#[derive(Parser)]
#[command(name = "record_proc")]
struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// The file to write [default: $UNTANGLE_RECORDING, else DIR/episode-<UTC time>.mcap].
    /// An existing file is never written over: a number is added to the name
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Where a file without a given name goes [default: record.dir]
    #[arg(long, value_name = "DIR")]
    dir: Option<PathBuf>,
}

/// `episode-20261222T101500Z.mcap`.
fn timestamped_name() -> String {
    let now = OffsetDateTime::now_utc();
    let stamp = now
        .format(format_description!(
            "[year][month][day]T[hour][minute][second]Z"
        ))
        .unwrap_or_else(|_| now.unix_timestamp().to_string());
    format!("episode-{stamp}.mcap")
}

/// User and system CPU time of this process so far (getrusage), in seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given; an all-zero rusage is a valid value.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return f64::NAN;
    }
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 / 1e6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

fn main() -> ExitCode {
    platform::log::init("record_proc");
    let args: Args = match stack_config::cli::parse_or_exit("record_proc") {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    let from_env = std::env::var("UNTANGLE_RECORDING")
        .ok()
        .filter(|p| !p.is_empty())
        .map(PathBuf::from);
    let path = args.out.or(from_env).unwrap_or_else(|| {
        args.dir
            .unwrap_or_else(|| Path::new(&config.record.dir).to_path_buf())
            .join(timestamped_name())
    });
    // The recording must never cost the robot a decision: its PNG encoding and writes run
    // only on CPU time that perception, the planner and the arm leave (its threads, started
    // after this, inherit it). A recorder that falls behind loses frames and counts them.
    match platform::sched::run_in_idle_time() {
        Ok(()) => tracing::info!("recording in idle CPU time only (SCHED_IDLE)"),
        Err(e) => tracing::warn!("recording at normal priority: {e}"),
    }
    let started = std::time::Instant::now();
    match record_proc::run_recorder(&config, &path) {
        Ok(stats) => {
            // One machine-readable line: what was received, dropped, thinned and written.
            tracing::info!("recording closed: {}", stats.to_json());
            // What the recording cost this process, for benches/RESULTS.md.
            let wall_s = started.elapsed().as_secs_f64();
            tracing::info!(
                "recorder cost: {:.2} s of CPU over {wall_s:.1} s ({:.1} % of one core), {:.2} MB written ({:.2} MB/s)",
                cpu_seconds(),
                100.0 * cpu_seconds() / wall_s.max(1e-9),
                stats.bytes as f64 / 1e6,
                stats.bytes as f64 / 1e6 / wall_s.max(1e-9)
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::FAILURE
        }
    }
}
