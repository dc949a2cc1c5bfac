//! The command line every process binary shares, for its clap parser: `--config PATH` (or
//! `UNTANGLE_CONFIG`), and how a process stops on a usage or configuration error.

use std::path::PathBuf;
use std::process::ExitCode;
use std::str::FromStr;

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
}

impl ConfigArgs {
    /// The file after `--config`, else the file named by `UNTANGLE_CONFIG` (when set and not
    /// empty), else the shipped defaults.
    pub fn load(&self) -> Result<StackConfig, ConfigError> {
        match &self.config {
            Some(path) => StackConfig::load(path),
            None => StackConfig::for_process(&[]),
        }
    }

    /// [`Self::load`]; on an error, prints it after the process name and gives the exit code to
    /// stop with (2, as for a usage error).
    pub fn load_or_exit(&self, process: &str) -> Result<StackConfig, ExitCode> {
        self.load().map_err(|e| {
            eprintln!("{process}: {e}");
            ExitCode::from(2)
        })
    }
}

/// The process's arguments parsed by clap. On a usage error, prints it after the process name
/// and gives exit code 2; after `--help` or `--version`, prints them and gives 0.
pub fn parse_or_exit<P: clap::Parser>(process: &str) -> Result<P, ExitCode> {
    P::try_parse().map_err(|e| {
        if e.use_stderr() {
            eprint!("{process}: {e}");
            ExitCode::from(2)
        } else {
            // Help goes to stdout; nothing to do if it is closed.
            let _ = e.print();
            ExitCode::SUCCESS
        }
    })
}

/// The value after `flag` parsed as T: Ok(None) when the flag is absent, an error naming the
/// flag when its value is missing or malformed. Only evaluation's `evaluate` binary still reads
/// its flags this way; it goes when that binary parses with clap too.
pub fn flag_value<T: FromStr>(args: &[String], flag: &str) -> Result<Option<T>, String> {
    let Some(i) = args.iter().position(|a| a == flag) else {
        return Ok(None);
    };
    let raw = args
        .get(i + 1)
        .ok_or_else(|| format!("{flag} needs a value"))?;
    raw.parse()
        .map(Some)
        .map_err(|_| format!("{flag}: cannot read {raw:?}"))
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
        unsafe { std::env::remove_var("UNTANGLE_CONFIG") };
    }

    #[test]
    fn flag_value_present_absent_and_malformed() {
        let args = |s: &str| -> Vec<String> { s.split_whitespace().map(str::to_string).collect() };
        assert_eq!(
            flag_value::<u64>(&args("p --frames 12"), "--frames"),
            Ok(Some(12))
        );
        assert_eq!(flag_value::<u64>(&args("p"), "--frames"), Ok(None));
        assert!(flag_value::<u64>(&args("p --frames"), "--frames").is_err());
        assert!(flag_value::<u64>(&args("p --frames x"), "--frames").is_err());
    }

    fn a_config(a: &Args) -> String {
        a.config.config.as_ref().unwrap().display().to_string()
    }
}
