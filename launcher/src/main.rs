//! launcher binary: the command line, then the supervisor.

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match launcher::parse_args(&args) {
        Ok(launcher::Command::Help) => {
            println!("{}", launcher::USAGE);
            ExitCode::SUCCESS
        }
        Ok(launcher::Command::Run(options)) => ExitCode::from(launcher::run(&options)),
        Err(e) => {
            eprintln!("launcher: {e}\n{}", launcher::USAGE);
            ExitCode::from(2)
        }
    }
}
