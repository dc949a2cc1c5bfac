//! Command-line helpers shared by the process binaries.

use std::process::ExitCode;
use std::str::FromStr;

use crate::StackConfig;

/// The process's configuration ([`StackConfig::for_process`]); on an error, prints it prefixed
/// with the process name and gives the exit code to stop with (2, a usage error).
pub fn config_or_exit(process: &str, args: &[String]) -> Result<StackConfig, ExitCode> {
    StackConfig::for_process(args).map_err(|e| {
        eprintln!("{process}: {e}");
        ExitCode::from(2)
    })
}

/// The value after `flag` parsed as T: Ok(None) when the flag is absent, an error naming the
/// flag when its value is missing or malformed.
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

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_string).collect()
    }

    #[test]
    fn present_absent_and_malformed() {
        assert_eq!(
            flag_value::<u64>(&args("p --frames 12"), "--frames"),
            Ok(Some(12))
        );
        assert_eq!(flag_value::<u64>(&args("p"), "--frames"), Ok(None));
        assert!(flag_value::<u64>(&args("p --frames"), "--frames").is_err());
        assert!(flag_value::<u64>(&args("p --frames x"), "--frames").is_err());
    }
}
