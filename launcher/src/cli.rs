//! The launcher's command line (clap): run the stack, or write the systemd units.

use std::ffi::OsString;
use std::path::PathBuf;
use std::time::Duration;

use clap::{ArgAction, Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use process_graph::{PROCESSES, Process, RESTART, STOP_TIMEOUT};

/// How long the start sequence waits for a READY=1 by default.
const DEFAULT_READY_TIMEOUT: Duration = Duration::from_secs(30);

#[derive(Parser, Debug)]
#[command(
    name = "launcher",
    args_conflicts_with_subcommands = true,
    disable_help_subcommand = true,
    // A flag given twice: the last one counts.
    args_override_self = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Subcommands>,
    #[command(flatten)]
    run: Options,
}

#[derive(Subcommand, Debug)]
enum Subcommands {
    /// Write every systemd unit of the stack (one .service per process and untangle.target),
    /// generated from the process graph, into DIR
    Units {
        /// The folder to write them into (deploy/systemd for the committed ones)
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

/// How to run the stack.
#[derive(Args, Debug, Clone, PartialEq)]
pub struct Options {
    /// The stack configuration, passed on to every process (default: $UNTANGLE_CONFIG, else
    /// the shipped defaults)
    #[arg(long, value_name = "PATH")]
    pub config: Option<PathBuf>,
    /// Start only these (comma-separated; naming world starts it whatever the camera
    /// backend)
    #[arg(long, value_name = "LIST", value_parser = parse_only)]
    pub only: Option<ProcessList>,
    /// Start record_proc too (the MCAP recording, `UNTANGLE_RECORDING` or record.dir), whatever
    /// record.enabled says
    #[arg(long)]
    pub record: bool,
    /// A dry run, whatever the configuration says: each process gets `--dry-run`. The stack
    /// perceives and plans, and journals each command; arm_proc sends no goal to the robot
    #[arg(long)]
    pub dry_run: bool,
    /// Which PC's share of the stack to start when it spans two (hosts.mode = "two"): the
    /// robot's (the arm, the camera, the planner, its gateway) or the perception PC's
    /// (perception_proc and its gateway)
    #[arg(long, value_name = "HOST", value_parser = parse_host, default_value = "robot")]
    pub host: process_graph::Host,
    /// Where the binaries are (default: the launcher's own directory)
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// How long to wait for a process's READY=1 before starting the next anyway
    #[arg(
        long,
        value_name = "SECS",
        value_parser = parse_seconds,
        default_value = "30",
        // "-1" is a bad value, not an unknown flag.
        allow_negative_numbers = true
    )]
    pub ready_timeout: Duration,
    /// Do not ask for nor enforce watchdog keep-alives (debuggers)
    #[arg(long = "no-watchdog", action = ArgAction::SetFalse)]
    pub watchdog: bool,
    /// The rest goes to the process that ends the episode (planner_proc)
    #[arg(last = true, value_name = "PLANNER_ARGS")]
    pub planner_args: Vec<String>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            config: None,
            only: None,
            record: false,
            dry_run: false,
            host: process_graph::Host::Robot,
            bin_dir: None,
            ready_timeout: DEFAULT_READY_TIMEOUT,
            watchdog: true,
            planner_args: vec![],
        }
    }
}

/// Processes named on the command line.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessList(pub Vec<&'static Process>);

impl ProcessList {
    pub fn contains(&self, process: &Process) -> bool {
        self.0.iter().any(|p| p.id == process.id)
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OnlyError {
    #[error("needs at least one process name")]
    Empty,
    #[error("unknown process {name:?} (known: {known})")]
    Unknown { name: String, known: String },
}

/// `--only`: comma-separated process names, blanks around them and empty items ignored.
fn parse_only(list: &str) -> Result<ProcessList, OnlyError> {
    let mut processes = vec![];
    for name in list.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let process = process_graph::by_binary(name).ok_or_else(|| OnlyError::Unknown {
            name: name.to_string(),
            known: process_graph::binaries().collect::<Vec<_>>().join(", "),
        })?;
        processes.push(process);
    }
    if processes.is_empty() {
        return Err(OnlyError::Empty);
    }
    Ok(ProcessList(processes))
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not a host of the stack (robot, perception)")]
pub struct HostError(String);

fn parse_host(raw: &str) -> Result<process_graph::Host, HostError> {
    [process_graph::Host::Robot, process_graph::Host::Perception]
        .into_iter()
        .find(|h| h.name() == raw.trim())
        .ok_or_else(|| HostError(raw.to_string()))
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not a number of seconds >= 0")]
pub struct SecondsError(String);

fn parse_seconds(raw: &str) -> Result<Duration, SecondsError> {
    raw.parse::<f64>()
        .ok()
        .and_then(|s| Duration::try_from_secs_f64(s).ok())
        .ok_or_else(|| SecondsError(raw.to_string()))
}

#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Run(Options),
    /// Write the systemd units into this directory.
    Units {
        out: PathBuf,
    },
}

/// What the launcher does, told from the process graph.
fn about() -> String {
    let names: Vec<String> = PROCESSES
        .iter()
        .map(|p| {
            if p.sim_only {
                format!("{} (only with camera.backend = \"sim\")", p.binary)
            } else if p.on_demand {
                format!("{} (only with record.enabled or --record)", p.binary)
            } else if p.two_hosts_only {
                format!(
                    "{} (only with hosts.mode = \"two\", on the {} PC)",
                    p.binary,
                    p.host.name()
                )
            } else {
                p.binary.to_string()
            }
        })
        .collect();
    let (last, first) = names.split_last().expect("the graph has processes");
    let episode = PROCESSES
        .iter()
        .find(|p| p.ends_episode)
        .map_or("the planner", |p| p.binary);
    format!(
        "Starts {} and {last} one after another, each once the one before reported READY=1; \
         restarts a process that fails (non-zero exit or a signal) after {} s, doubling to {} s, \
         at most {} starts in {} s; stops everything (SIGTERM in reverse order, SIGKILL after \
         {} s) when {episode} exits with status 0 (the episode is over), on SIGINT/SIGTERM, or \
         when giving up; then removes the shared memory of dead iceoryx2 nodes.",
        first.join(", "),
        RESTART.backoff_first.as_secs_f64(),
        RESTART.backoff_max.as_secs_f64(),
        RESTART.start_limit_burst,
        RESTART.start_limit_interval.as_secs_f64(),
        STOP_TIMEOUT.as_secs_f64(),
    )
}

/// Parses the command line, program name first. Help is an `Err` too, of kind
/// `DisplayHelp`; `clap::Error::exit_code` tells 0 (help) from 2 (a usage error).
pub fn parse_args<I, T>(args: I) -> Result<Command, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let mut command = Cli::command().about(about());
    let matches = command.try_get_matches_from_mut(args)?;
    let cli = Cli::from_arg_matches(&matches).map_err(|e| e.format(&mut command))?;
    Ok(match cli.command {
        Some(Subcommands::Units { out }) => Command::Units { out },
        None => Command::Run(cli.run),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::error::ErrorKind;
    use process_graph::{ARM, WORLD};

    fn parse(s: &str) -> Result<Command, clap::Error> {
        parse_args(std::iter::once("launcher").chain(s.split_whitespace()))
    }

    fn run(s: &str) -> Options {
        match parse(s) {
            Ok(Command::Run(o)) => o,
            other => panic!("{s}: {other:?}"),
        }
    }

    fn error(s: &str) -> ErrorKind {
        match parse(s) {
            Err(e) => {
                assert_eq!(e.exit_code(), 2, "{s}: a usage error exits 2");
                e.kind()
            }
            Ok(c) => panic!("{s}: {c:?}"),
        }
    }

    #[test]
    fn defaults_and_help() {
        assert_eq!(run(""), Options::default());
        assert_eq!(Options::default().ready_timeout, DEFAULT_READY_TIMEOUT);
        for help in ["--help", "-h", "--config x -h"] {
            let e = parse(help).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::DisplayHelp, "{help}");
            assert_eq!(e.exit_code(), 0);
        }
        Cli::command().debug_assert();
    }

    #[test]
    fn flags_and_planner_args() {
        let o = run(
            "--config /etc/s.toml --only world,arm_proc --bin-dir=/opt/b --no-watchdog -- --x 1",
        );
        assert_eq!(o.config, Some(PathBuf::from("/etc/s.toml")));
        assert_eq!(o.only, Some(ProcessList(vec![&WORLD, &ARM])));
        assert_eq!(o.bin_dir, Some(PathBuf::from("/opt/b")));
        assert!(!o.watchdog);
        assert!(!o.record);
        assert!(run("--record").record);
        assert!(run("--dry-run").dry_run);
        assert_eq!(o.planner_args, vec!["--x", "1"]);
        assert_eq!(
            run("--ready-timeout 0.5").ready_timeout,
            Duration::from_millis(500)
        );
        assert_eq!(run("--ready-timeout=0").ready_timeout, Duration::ZERO);
        // Everything after "--" is the planner's, flags and subcommand names included.
        assert_eq!(run("-- --only x").planner_args, vec!["--only", "x"]);
        assert_eq!(
            run("-- units --out d").planner_args,
            ["units", "--out", "d"]
        );
        // Blanks and empty items in the list are ignored; the last --only counts.
        assert_eq!(
            run("--only ,arm_proc, --only world,").only,
            Some(ProcessList(vec![&WORLD]))
        );
        assert_eq!(run("--config a --config b").config, Some("b".into()));
    }

    #[test]
    fn the_units_subcommand() {
        assert_eq!(
            parse("units --out deploy/systemd").unwrap(),
            Command::Units {
                out: PathBuf::from("deploy/systemd")
            }
        );
        assert_eq!(error("units"), ErrorKind::MissingRequiredArgument);
        // Running flags and the subcommand do not mix.
        assert_eq!(
            error("--no-watchdog units --out d"),
            ErrorKind::UnknownArgument
        );
        assert_eq!(
            error("units --out d --no-watchdog"),
            ErrorKind::UnknownArgument
        );
    }

    #[test]
    fn usage_errors() {
        assert_eq!(error("--config"), ErrorKind::InvalidValue);
        assert_eq!(error("--only camera,planner"), ErrorKind::ValueValidation);
        assert_eq!(error("--only ,"), ErrorKind::ValueValidation);
        assert_eq!(error("--ready-timeout -1"), ErrorKind::ValueValidation);
        assert_eq!(error("--ready-timeout x"), ErrorKind::ValueValidation);
        assert_eq!(error("--ready-timeout inf"), ErrorKind::ValueValidation);
        assert_eq!(error("--verbose"), ErrorKind::UnknownArgument);
        assert_eq!(error("world"), ErrorKind::UnknownArgument);
    }

    #[test]
    fn the_list_seconds_and_host_parsers() {
        assert_eq!(parse_only(" , "), Err(OnlyError::Empty));
        assert!(matches!(
            parse_only("camera_proc,planner"),
            Err(OnlyError::Unknown { name, .. }) if name == "planner"
        ));
        assert_eq!(parse_seconds("1.5"), Ok(Duration::from_millis(1500)));
        assert_eq!(parse_seconds("NaN"), Err(SecondsError("NaN".into())));
        assert_eq!(
            parse_host("perception"),
            Ok(process_graph::Host::Perception)
        );
        assert_eq!(parse_host("gpu"), Err(HostError("gpu".into())));
    }

    #[test]
    fn the_help_tells_the_graph() {
        let text = about();
        assert!(
            text.starts_with(
                "Starts world (only with camera.backend = \"sim\"), record_proc (only with \
                 record.enabled or --record), arm_proc, camera_proc, perception_proc, \
                 perception_gateway (only with hosts.mode = \"two\", on the perception PC), \
                 robot_gateway (only with hosts.mode = \"two\", on the robot PC) and \
                 planner_proc one after another"
            ),
            "{text}"
        );
        assert!(text.contains("after 0.1 s, doubling to 8 s, at most 5 starts in 60 s"));
        assert!(text.contains("SIGKILL after 5 s) when planner_proc exits with status 0"));
    }
}
