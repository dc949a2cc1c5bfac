//! launcher binary: the command line, then the supervisor (or the units' writer).

use std::process::ExitCode;

fn main() -> ExitCode {
    platform::log::init("launcher");
    match launcher::parse_args(std::env::args_os()) {
        Ok(launcher::Command::Run(options)) => ExitCode::from(launcher::run(&options)),
        Ok(launcher::Command::Units { out }) => match launcher::units::write_all(&out) {
            Ok(written) => {
                // Not log lines: the files written are the command's output, on stdout, one
                // path a line (for the person installing the units, or a script).
                for path in written {
                    println!("{}", path.display());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                tracing::error!("{e}");
                ExitCode::FAILURE
            }
        },
        // Help (exit 0, stdout) or a usage error (exit 2, stderr), as clap formats them.
        Err(e) => {
            let _ = e.print();
            ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2))
        }
    }
}
