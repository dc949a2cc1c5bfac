//! The launcher's command line.

use std::path::PathBuf;
use std::time::Duration;

use crate::processes::PROCESSES;

pub const USAGE: &str = "\
usage: launcher [--config PATH] [--only NAME,NAME,...] [--bin-dir DIR]
                [--ready-timeout SECS] [--no-watchdog] [-- PLANNER_ARGS...]

Starts world (only with camera.backend = \"sim\"), arm_proc, camera_proc, perception_proc and
planner_proc one after another, each once the one before reported READY=1; restarts a process
that fails (non-zero exit or a signal) after 0.5 s, doubling to 8 s, at most 5 starts in 60 s;
stops everything (SIGTERM in reverse order, SIGKILL after 5 s) when planner_proc exits with
status 0 (the episode is over), on SIGINT/SIGTERM, or when giving up; then removes the shared
memory of dead iceoryx2 nodes.

  --config PATH         the stack configuration, passed on to every process
                        (default: $UNTANGLE_CONFIG, else the shipped defaults)
  --only LIST           start only these (comma-separated; naming world starts it whatever
                        the camera backend)
  --bin-dir DIR         where the binaries are (default: the launcher's own directory)
  --ready-timeout SECS  how long to wait for a process's READY=1 before starting the next
                        anyway (default 30)
  --no-watchdog         do not ask for nor enforce watchdog keep-alives (debuggers)
  -- ARGS               the rest goes to planner_proc";

#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub config: Option<PathBuf>,
    /// None: the default set.
    pub only: Option<Vec<String>>,
    pub bin_dir: Option<PathBuf>,
    pub ready_timeout: Duration,
    pub watchdog: bool,
    pub planner_args: Vec<String>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            config: None,
            only: None,
            bin_dir: None,
            ready_timeout: Duration::from_secs(30),
            watchdog: true,
            planner_args: vec![],
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Run(Options),
    Help,
}

/// Parses the arguments after the program name. Flags take their value as the next argument or
/// after '='.
pub fn parse_args(args: &[String]) -> Result<Command, String> {
    let mut options = Options::default();
    let mut i = 0;
    while i < args.len() {
        let arg = args[i].as_str();
        i += 1;
        if arg == "--" {
            options.planner_args = args[i..].to_vec();
            break;
        }
        let (flag, inline) = match arg.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f, Some(v.to_string())),
            _ => (arg, None),
        };
        let mut value = || -> Result<String, String> {
            if let Some(v) = inline.clone() {
                return Ok(v);
            }
            let v = args
                .get(i)
                .ok_or_else(|| format!("{flag} needs a value"))?
                .clone();
            i += 1;
            Ok(v)
        };
        match flag {
            "-h" | "--help" => return Ok(Command::Help),
            "--config" => options.config = Some(PathBuf::from(value()?)),
            "--bin-dir" => options.bin_dir = Some(PathBuf::from(value()?)),
            "--only" => {
                let list = value()?;
                let names: Vec<String> = list
                    .split(',')
                    .map(str::trim)
                    .filter(|n| !n.is_empty())
                    .map(str::to_string)
                    .collect();
                if names.is_empty() {
                    return Err("--only needs at least one process name".into());
                }
                if let Some(bad) = names.iter().find(|n| !PROCESSES.contains(&n.as_str())) {
                    return Err(format!(
                        "--only: unknown process {bad:?} (known: {})",
                        PROCESSES.join(", ")
                    ));
                }
                options.only = Some(names);
            }
            "--ready-timeout" => {
                let raw = value()?;
                let secs: f64 = raw
                    .parse()
                    .ok()
                    .filter(|s: &f64| s.is_finite() && *s >= 0.0)
                    .ok_or_else(|| {
                        format!("--ready-timeout: {raw:?} is not a number of seconds >= 0")
                    })?;
                options.ready_timeout = Duration::from_secs_f64(secs);
            }
            "--no-watchdog" => options.watchdog = false,
            _ => return Err(format!("unknown argument {arg:?}")),
        }
    }
    Ok(Command::Run(options))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Command, String> {
        let args: Vec<String> = s.split_whitespace().map(str::to_string).collect();
        parse_args(&args)
    }

    fn run(s: &str) -> Options {
        match parse(s) {
            Ok(Command::Run(o)) => o,
            other => panic!("{s}: {other:?}"),
        }
    }

    #[test]
    fn defaults() {
        assert_eq!(run(""), Options::default());
        assert_eq!(parse("--help"), Ok(Command::Help));
        assert_eq!(parse("--config x -h"), Ok(Command::Help));
    }

    #[test]
    fn flags_and_planner_args() {
        let o = run(
            "--config /etc/s.toml --only world,arm_proc --bin-dir=/opt/b --no-watchdog -- --x 1",
        );
        assert_eq!(o.config, Some(PathBuf::from("/etc/s.toml")));
        assert_eq!(
            o.only,
            Some(vec!["world".to_string(), "arm_proc".to_string()])
        );
        assert_eq!(o.bin_dir, Some(PathBuf::from("/opt/b")));
        assert!(!o.watchdog);
        assert_eq!(o.planner_args, vec!["--x", "1"]);
        assert_eq!(
            run("--ready-timeout 0.5").ready_timeout,
            Duration::from_millis(500)
        );
        // Everything after "--" is the planner's, flags included.
        assert_eq!(run("-- --only x").planner_args, vec!["--only", "x"]);
    }

    #[test]
    fn errors_name_the_flag() {
        assert!(parse("--config").unwrap_err().contains("--config"));
        assert!(
            parse("--only camera,planner")
                .unwrap_err()
                .contains("planner")
        );
        assert!(parse("--only ,").is_err());
        assert!(parse("--ready-timeout -1").is_err());
        assert!(parse("--ready-timeout x").is_err());
        assert!(parse("--verbose").unwrap_err().contains("--verbose"));
        assert!(parse("world").is_err());
    }
}
