//! The command line every process binary shares, for its clap parser: `--config PATH` (or
//! `UNTANGLE_CONFIG`), and how a process stops on a usage or configuration error.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::{ConfigError, StackConfig};

/// Flattened into each binary's `#[derive(Parser)]` with `#[command(flatten)]`.
///
/// `UNTANGLE_CONFIG` is read by [`ConfigArgs::load`], not by clap's `env`: clap refuses a set
/// but empty variable as an empty path, where the stack has always taken it as unset.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct ConfigArgs {
    /// The stack configuration (TOML) [default: the file named by $UNTANGLE_CONFIG, else the
    /// shipped simulated stack]
    #[arg(long = "config", value_name = "PATH")]
    pub config: Option<PathBuf>,
    /// A dry run whatever the configuration says (`planner.dry_run`): perceive and plan, and
    /// journal each command; arm_proc sends no goal (`launcher --dry-run` passes it to each)
    #[arg(long)]
    pub dry_run: bool,
}

impl ConfigArgs {
    /// The file after `--config`, else the file named by `UNTANGLE_CONFIG` (when set and not
    /// empty), else the shipped defaults.
    pub fn load(&self) -> Result<StackConfig, ConfigError> {
        let mut config = match &self.config {
            Some(path) => StackConfig::load(path),
            None => StackConfig::for_process(&[]),
        }?;
        // Only ever turned on here: a dry run in the file stays one.
        config.dry_run |= self.dry_run;
        Ok(config)
    }

    /// [`Self::load`]; on an error, logs it (an error event: the binary installs its log,
    /// `platform::log::init`, before this) and gives the exit code to stop with (2, as for a
    /// usage error).
    pub fn load_or_exit(&self) -> Result<StackConfig, ExitCode> {
        self.load().map_err(|e| {
            tracing::error!("{e}");
            ExitCode::from(2)
        })
    }
}

/// The process's arguments parsed by clap. On a usage error, prints it after the process name
/// and gives exit code 2; after `--help` or `--version`, prints them and gives 0.
pub fn parse_or_exit<P: clap::Parser>(process: &str) -> Result<P, ExitCode> {
    P::try_parse().map_err(|e| {
        if e.use_stderr() {
            // Not a log line: clap's usage message, as clap formats it (it ends in a newline),
            // which must be seen whatever the log levels.
            eprint!("{process}: {e}");
            ExitCode::from(2)
        } else {
            // Help goes to stdout; nothing to do if it is closed.
            let _ = e.print();
            ExitCode::SUCCESS
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ConfigErrorKind;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Args {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long)]
        frames: Option<u64>,
    }

    // The one test that touches UNTANGLE_CONFIG: tests run in parallel threads of one process,
    // which share its environment.
    #[test]
    fn config_from_the_command_line_then_the_environment_then_the_defaults() {
        let parse = |line: &str| Args::try_parse_from(line.split_whitespace());
        // SAFETY (here and below): no other test of this crate reads or writes the environment.
        unsafe { std::env::remove_var("UNTANGLE_CONFIG") };
        let a = parse("p --frames 12").unwrap();
        assert_eq!((a.config.config, a.frames), (None, Some(12)));
        assert_eq!(a_config(&parse("p --config /x.toml").unwrap()), "/x.toml");
        assert_eq!(a_config(&parse("p --config=/x.toml").unwrap()), "/x.toml");
        assert!(parse("p --config").is_err());
        assert!(parse("p --frames x").is_err());
        assert!(parse("p --fames 3").is_err());

        let load = |line: &str| parse(line).unwrap().config.load();
        assert_eq!(load("p"), StackConfig::defaults());
        let e = load("p --config /nonexistent/stack.toml").unwrap_err();
        assert_eq!(e.kind, ConfigErrorKind::Io);
        assert!(e.value.contains("/nonexistent/stack.toml"), "{e}");

        unsafe { std::env::set_var("UNTANGLE_CONFIG", "/nonexistent/env.toml") };
        assert!(load("p").unwrap_err().value.contains("env.toml"));
        assert!(
            load("p --config /nonexistent/x.toml")
                .unwrap_err()
                .value
                .contains("x.toml")
        );
        // Set but empty, as `UNTANGLE_CONFIG= proc` leaves it: unset.
        unsafe { std::env::set_var("UNTANGLE_CONFIG", "") };
        assert_eq!(load("p"), StackConfig::defaults());
        assert!(!load("p").unwrap().dry_run);
        assert!(
            load("p --dry-run").unwrap().dry_run,
            "--dry-run turns it on"
        );
        unsafe { std::env::remove_var("UNTANGLE_CONFIG") };
    }

    fn a_config(a: &Args) -> String {
        a.config.config.as_ref().unwrap().display().to_string()
    }
}
