//! The gateways of a stack on two PCs (`hosts.mode = "two"`): the robot PC keeps the arm loop,
//! the camera and the planner; a PC beside it runs perception_proc. The planner's perception
//! queries cross between them on Zenoh, each with the one frame it names; every other stream
//! stays on its PC's iceoryx2 (docs/ARCHITECTURE.md, "Two hosts").
//!
//! - `gateway_wire` (a crate of its own, in the suite): what crosses the link, and the answers
//!   kept.
//! - [`link`]: the Zenoh session of each side.
//! - [`robot`], [`perception`]: the two processes' loops.
//!
//! Zenoh is a hundred crates to compile: the workspace's test command leaves this crate out
//! (`scripts/test.sh`), and `scripts/test_two_hosts.sh` lints, tests and runs it.

pub mod link;
pub mod perception;
pub mod robot;

/// Why a gateway stopped.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error("{0}")]
    Ipc(#[from] bus::ipc::IpcError),
    #[error("{0}")]
    Link(#[from] link::LinkError),
}

/// A gateway's `main`: the log, the command line (`--config`, as every process), the
/// configuration, then `run`; the exit status says how it ended.
pub fn main_of(
    name: &'static str,
    run: fn(&stack_config::StackConfig) -> Result<(), GatewayError>,
) -> std::process::ExitCode {
    /// A gateway of the stack on two PCs (hosts.mode = "two"): robot_gateway on the robot PC,
    /// perception_gateway on the perception PC, each started by its PC's launcher or unit.
    #[derive(clap::Parser)]
    struct Args {
        #[command(flatten)]
        config: stack_config::cli::ConfigArgs,
    }
    platform::log::init(name);
    let args: Args = match stack_config::cli::parse_or_exit(name) {
        Ok(a) => a,
        Err(code) => return code,
    };
    let config = match args.config.load_or_exit() {
        Ok(c) => c,
        Err(code) => return code,
    };
    match run(&config) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}
