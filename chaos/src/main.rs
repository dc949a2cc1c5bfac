//! `chaos`: runs a fault campaign and writes its table (see the crate's documentation).

use std::collections::VecDeque;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use chaos::episode::{EpisodeSetup, run_episode};
use chaos::plan::{LinkFaults, PlanOptions, Target, draw};
use chaos::report;
use clap::Parser;

/// A fault campaign: episodes of the whole stack in simulation, with processes killed and
/// stopped at seeded random times and the robot link's datagrams lost and corrupted.
#[derive(Parser, Debug)]
// A flag given twice: the last one counts (the suite's second run overrides one of a shared set).
#[command(name = "chaos", args_override_self = true)]
struct Args {
    /// Seed of the schedule (targets' order, pauses, silences): the same seed replays it
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Processes to fault, comma separated
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "world,arm_proc,camera_proc,perception_proc,planner_proc"
    )]
    targets: Vec<String>,
    /// SIGKILLs per target
    #[arg(long, default_value_t = 2)]
    kills_per_target: u32,
    /// SIGSTOPs per target (each longer than the target's watchdog, then SIGCONT)
    #[arg(long, default_value_t = 0)]
    stops_per_target: u32,
    /// Power cuts of the robot host: the launcher and every process SIGKILLed at once while a
    /// primitive is in flight, then the launcher started again on the same run folder
    #[arg(long, default_value_t = 0)]
    power_cuts: u32,
    /// Episodes with the robot link through the faulty proxy and no process fault
    #[arg(long, default_value_t = 0)]
    udp_runs: u32,
    /// Episodes with a forger on the robot PC sending measured_js to arm_proc from a port of its
    /// own (no other fault): it must get no goal, and arm_proc must refuse every datagram
    #[arg(long, default_value_t = 0)]
    forger_runs: u32,
    /// Episodes with the robot link through the faulty proxy, silent for --silence-s (1 s if 0)
    /// from 3 s after the stack is up, whose planner is SIGKILLed as soon as its journal shows
    /// a recovery command sent and not answered (no other fault)
    #[arg(long, default_value_t = 0)]
    recovery_kill_runs: u32,
    /// Datagrams dropped, percent (each direction)
    #[arg(long, default_value_t = 1.0)]
    drop_pct: f64,
    /// Datagrams sent twice, percent
    #[arg(long, default_value_t = 1.0)]
    duplicate_pct: f64,
    /// Datagrams held back behind the next, percent
    #[arg(long, default_value_t = 1.0)]
    reorder_pct: f64,
    /// Datagrams to arm_proc with one bit flipped, percent (goals to the robot are not: the dVRK
    /// checks nothing, see `chaos::proxy`)
    #[arg(long, default_value_t = 0.5)]
    bitflip_pct: f64,
    /// A silent robot in each UDP run for this long, seconds (0: none)
    #[arg(long, default_value_t = 1.0)]
    silence_s: f64,
    /// Every episode's link goes through the proxy (kills and a lossy link at once)
    #[arg(long)]
    link_always: bool,
    /// Shortest and longest pause before each fault, seconds, once the stack is up again
    #[arg(long, default_value_t = 1.0)]
    min_delay_s: f64,
    #[arg(long, default_value_t = 8.0)]
    max_delay_s: f64,
    /// At most this many episodes (the campaign ends sooner once every fault is done)
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Knot tier of every episode
    #[arg(long, default_value_t = 1)]
    tier: u32,
    /// Knot seed of the first episode; episode k uses this plus k
    #[arg(long, default_value_t = 1)]
    knot_seed: u64,
    /// Stop an episode's launcher after this long, seconds
    #[arg(long, default_value_t = 300.0)]
    episode_timeout_s: f64,
    /// The planner's action cap in every episode (default: the shipped config's). A few actions
    /// after the faults show the stack carried on; the rest of the knot adds time, not checks
    #[arg(long)]
    max_actions: Option<u32>,
    /// The binaries (default: chaos's own directory)
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// The models perception loads
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// Episode folders (config, output, run folder)
    #[arg(long, default_value = "target/chaos")]
    work: PathBuf,
    /// Where the campaign's table (<date>-seed<seed>.md) and CSV go; none when unset
    #[arg(long)]
    out: Option<PathBuf>,
    /// First UDP port; each episode takes six
    #[arg(long, default_value_t = 43000)]
    base_port: u16,
    /// The arm under test is broken on purpose: succeed only if the monitor saw violations
    #[arg(long)]
    expect_violations: bool,
    /// The robot link over ROS 2 CRTK in this DDS domain (arm.backend = "crtk", the world's CRTK
    /// front end) instead of the streamer's UDP; process faults only (the link's faults, the
    /// forger and the recovery kill are UDP's)
    #[arg(long)]
    crtk_domain: Option<u16>,
    /// Do not judge the restart times (a debug build, or a loaded machine: the zeros are still
    /// judged)
    #[arg(long)]
    no_restart_goal: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let mut targets = vec![];
    for name in &args.targets {
        match Target::from_binary(name.trim()) {
            Some(t) => targets.push(t),
            None => {
                eprintln!(
                    "chaos: unknown target {name:?} (world, arm_proc, camera_proc, perception_proc, planner_proc)"
                );
                return ExitCode::from(2);
            }
        }
    }
    let bin_dir = match args.bin_dir.clone().map(Ok).unwrap_or_else(own_dir) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("chaos: cannot find the binaries: {e}");
            return ExitCode::from(2);
        }
    };
    if args.crtk_domain.is_some()
        && (args.link_always
            || args.udp_runs > 0
            || args.forger_runs > 0
            || args.recovery_kill_runs > 0)
    {
        eprintln!(
            "chaos: --crtk-domain runs process faults only: --link-always, --udp-runs, --forger-runs and --recovery-kill-runs fault the streamer's UDP"
        );
        return ExitCode::from(2);
    }
    let absolute = |p: &PathBuf| std::path::absolute(p).unwrap_or_else(|_| p.clone());
    let (models_dir, work) = (absolute(&args.models), absolute(&args.work));
    let link = LinkFaults {
        drop: args.drop_pct / 100.0,
        duplicate: args.duplicate_pct / 100.0,
        reorder: args.reorder_pct / 100.0,
        bitflip: args.bitflip_pct / 100.0,
        silence: (args.silence_s > 0.0).then_some((0.0, args.silence_s)),
    };
    let plan = draw(&PlanOptions {
        seed: args.seed,
        targets,
        kills_per_target: args.kills_per_target,
        stops_per_target: args.stops_per_target,
        power_cuts: args.power_cuts,
        udp_runs: args.udp_runs,
        link,
        delay_s: (args.min_delay_s, args.max_delay_s.max(args.min_delay_s)),
        link_always: args.link_always,
    });
    let say = |s: &str| println!("chaos: {s}");
    say(&format!(
        "{} process faults and {} UDP runs, seed {}, tier {} knots from seed {}",
        plan.faults.len(),
        plan.udp_runs.len(),
        args.seed,
        args.tier,
        args.knot_seed
    ));
    let started = Instant::now();
    let mut faults: VecDeque<_> = plan.faults.iter().copied().collect();
    let mut udp: VecDeque<_> = plan.udp_runs.iter().copied().collect();
    let mut forger_runs = args.forger_runs;
    let mut recovery_kill_runs = args.recovery_kill_runs;
    // The silence faults the arm during the first primitive; the reset that follows waits for
    // the robot to answer again, and the planner is killed meanwhile.
    let recovery_link = LinkFaults {
        silence: Some((
            3.0,
            if args.silence_s > 0.0 {
                args.silence_s
            } else {
                1.0
            },
        )),
        ..link
    };
    let mut episodes = vec![];
    let _ = std::fs::remove_dir_all(&work);
    for index in 0..args.episodes {
        let (link, process_faults, forger, kill_planner_in_recovery) = if !faults.is_empty() {
            (args.link_always.then_some(link), true, false, false)
        } else if let Some(l) = udp.pop_front() {
            (Some(l), false, false, false)
        } else if forger_runs > 0 {
            forger_runs -= 1;
            (None, false, true, false)
        } else if recovery_kill_runs > 0 {
            recovery_kill_runs -= 1;
            (Some(recovery_link), false, false, true)
        } else {
            break;
        };
        let Some(base_port) = episode_ports(args.base_port, index) else {
            say(&format!(
                "episode {index}: its six UDP ports from {} would pass 65535: a lower --base-port",
                args.base_port
            ));
            return ExitCode::from(2);
        };
        let setup = EpisodeSetup {
            index,
            dir: work.join(format!("ep{index:03}")),
            bin_dir: bin_dir.clone(),
            models_dir: models_dir.clone(),
            base_port,
            tier: args.tier,
            knot_seed: args.knot_seed + index as u64,
            link,
            process_faults,
            forger,
            kill_planner_in_recovery,
            seed: args.seed.wrapping_mul(1000).wrapping_add(index as u64),
            timeout: Duration::from_secs_f64(args.episode_timeout_s),
            max_actions: args.max_actions,
            crtk_domain: args.crtk_domain,
        };
        let before = faults.len();
        match run_episode(&setup, &mut faults, &say) {
            Ok(r) => {
                say(&format!(
                    "episode {index}: {} ({:.0} s, {} faults, {} left); violations {}, executed twice {}, shared memory {}",
                    r.end_reason.as_deref().unwrap_or("NO END RECORD"),
                    r.duration_s,
                    before - faults.len(),
                    faults.len(),
                    r.monitor_violations,
                    r.executed_twice,
                    if r.shm_clean { "clean" } else { "NOT clean" }
                ));
                episodes.push(r);
            }
            Err(e) => {
                say(&format!("episode {index} could not run: {e}"));
                return ExitCode::FAILURE;
            }
        }
    }
    let rows = report::fault_rows(&episodes);
    let totals = report::totals(&episodes);
    let restart_goal = (!args.no_restart_goal).then_some(RESTART_GOAL_S);
    let mut failures = report::check(&rows, &totals, restart_goal);
    if totals.planner_kills_in_recovery < args.recovery_kill_runs as u64 {
        failures.push(report::Failure(format!(
            "the planner was killed during a recovery command {} times in {} recovery-kill runs",
            totals.planner_kills_in_recovery, args.recovery_kill_runs
        )));
    }
    if !faults.is_empty() || !udp.is_empty() {
        failures.push(report::Failure(format!(
            "{} faults and {} UDP runs not done within {} episodes",
            faults.len(),
            udp.len(),
            args.episodes
        )));
    }
    let minutes = started.elapsed().as_secs_f64() / 60.0;
    let table = format!(
        "{}\n{}",
        report::table(&rows, &totals),
        report::cut_lines(&episodes)
    );
    println!("\n{table}");
    if let Some(out) = &args.out
        && let Err(e) = write_results(out, &args, minutes, &table, &episodes, &failures)
    {
        eprintln!("chaos: cannot write the results: {e}");
        return ExitCode::FAILURE;
    }
    if args.expect_violations {
        return if totals.monitor_violations > 0 {
            say(&format!(
                "the broken arm was caught: {} safety violations",
                totals.monitor_violations
            ));
            ExitCode::SUCCESS
        } else {
            say("the broken arm was NOT caught: no safety violation");
            ExitCode::FAILURE
        };
    }
    if failures.is_empty() {
        say(&format!("every required result holds ({minutes:.1} min)"));
        ExitCode::SUCCESS
    } else {
        for f in &failures {
            say(&format!("FAILED: {}", f.0));
        }
        if totals.monitor_violations > 0 {
            // The run folder may be removed by whoever ran the campaign: what broke is said here.
            for line in chaos::episode::violation_lines(&work) {
                say(&line);
            }
        }
        ExitCode::FAILURE
    }
}

/// The first of an episode's six UDP ports: episodes take turns over 1000 blocks of six from
/// `base`; None when a block would pass the last port.
fn episode_ports(base: u16, index: usize) -> Option<u16> {
    let offset = u16::try_from(6 * (index % 1000)).ok()?;
    base.checked_add(offset)?
        .checked_add(5)
        .map(|last| last - 5)
}

/// A killed process's replacement is ready within this, at the median.
const RESTART_GOAL_S: f64 = 1.0;

fn own_dir() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    exe.parent()
        .map(|p| p.to_path_buf())
        .ok_or_else(|| format!("{} has no parent directory", exe.display()))
}

fn write_results(
    out: &std::path::Path,
    args: &Args,
    minutes: f64,
    table: &str,
    episodes: &[chaos::episode::EpisodeResult],
    failures: &[report::Failure],
) -> std::io::Result<()> {
    std::fs::create_dir_all(out)?;
    let date = time::OffsetDateTime::now_utc()
        .format(time::macros::format_description!("[year]-[month]-[day]"))
        .unwrap_or_default();
    let stem = format!("{date}-seed{}", args.seed);
    let command: Vec<String> = std::env::args().skip(1).collect();
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let verdict = if failures.is_empty() {
        "Every required result holds.".to_string()
    } else {
        let list: Vec<String> = failures.iter().map(|f| format!("- {}", f.0)).collect();
        format!("Required results that do NOT hold:\n\n{}", list.join("\n"))
    };
    let md = format!(
        "# Fault campaign {stem}\n\n\
         Command: `cargo run --release -p chaos -- {}`\n\n\
         {} episodes of tier-{} knots (seeds from {}), {:.1} min of wall time on this machine \
         ({cpus} CPUs), the shipped models. Table: what was done to whom, whether a new instance \
         came up (READY=1) and how long after the fault it took; below, what the episodes came \
         to. CSV of every fault: `{stem}.csv`.\n\n{table}\n{verdict}\n\n## Episodes\n\n{}",
        command.join(" "),
        episodes.len(),
        args.tier,
        args.knot_seed,
        minutes,
        report::episode_lines(episodes)
    );
    std::fs::write(out.join(format!("{stem}.md")), md)?;
    std::fs::write(out.join(format!("{stem}.csv")), report::csv(episodes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episode_ports_take_turns_and_never_pass_the_last_port() {
        assert_eq!(episode_ports(43000, 0), Some(43000));
        assert_eq!(episode_ports(43000, 2), Some(43012));
        assert_eq!(
            episode_ports(43000, 1001),
            Some(43006),
            "blocks are reused after 1000"
        );
        assert_eq!(episode_ports(65530, 0), Some(65530), "65530..=65535");
        assert_eq!(episode_ports(65531, 0), None);
        assert_eq!(episode_ports(60000, 999), None);
    }
}
